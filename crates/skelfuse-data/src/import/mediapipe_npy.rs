//! The "MP_Data" layout of MediaPipe Holistic tutorials: `<label>/<sequence>/<frame>.npy`, one
//! NumPy vector per frame (float64 or float32), in either of the two common layouts, detected
//! by length:
//!
//! - 258: pose 33 x (x, y, z, visibility), left hand 21 x (x, y, z), right hand 21 x (x, y, z);
//! - 1662: pose 33 x 4, face 468 x 3 (not imported), left hand 21 x 3, right hand 21 x 3.
//!
//! x, y are normalized image coordinates; MediaPipe's z is a relative depth, not metric, so the
//! views are 2D: `body_2d` ([`LayoutId::MediaPipePose33`]), `left_hand_2d`, `right_hand_2d`
//! ([`LayoutId::MediaPipeHand21`]). An all-zero pose or hand is missing in that frame.
//! Frame files must be numbered 0..N-1. There are no person ids, so the split is a seeded
//! per-class split; the frame rate is taken as 30 fps (webcam tutorials).

use super::{natural_key, parse_error, ClipSink, Parsed, RawClip, Skipped, SplitRule};
use crate::dataset::ViewKey;
use crate::error::{DataError, Result};
use skelfuse_core::{CoordSpace, LayoutId, Part, Sequence};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Offsets of pose, left hand and right hand in a vector of `len` values.
fn layout_offsets(len: usize) -> Option<(usize, usize, usize)> {
    match len {
        258 => Some((0, 132, 195)),
        1662 => Some((0, 132 + 1404, 132 + 1404 + 63)),
        _ => None,
    }
}

/// Reads one `.npy` frame vector from its bytes.
pub fn parse_npy(path: &Path, bytes: &[u8]) -> Result<Vec<f64>> {
    let npy = npyz::NpyFile::new(bytes).map_err(|e| parse_error(path, "header", format!("not a .npy file: {e}")))?;
    let shape = npy.shape().to_vec();
    let n: u64 = shape.iter().product();
    if shape.len() != 1 || layout_offsets(n as usize).is_none() {
        return Err(parse_error(path, "shape", format!("{shape:?}; expected (258,) or (1662,)")));
    }
    let descr = npy.dtype().descr();
    let values: Vec<f64> = match descr.as_str() {
        "'<f8'" | "<f8" => npy.into_vec::<f64>(),
        "'<f4'" | "<f4" => npy.into_vec::<f32>().map(|v| v.into_iter().map(f64::from).collect()),
        other => return Err(parse_error(path, "dtype", format!("{other}; expected float64 or float32"))),
    }
    .map_err(|e| parse_error(path, "data", format!("truncated or unreadable: {e}")))?;
    if values.len() != n as usize {
        return Err(parse_error(path, "data", format!("{} values for shape {shape:?}", values.len())));
    }
    if let Some(i) = values.iter().position(|v| !v.is_finite()) {
        return Err(parse_error(path, format!("value {i}"), format!("{} is not finite", values[i])));
    }
    Ok(values)
}

/// Builds a clip's three views from its frame vectors.
pub fn sequence_views(path: &Path, frames: &[Vec<f64>]) -> Result<BTreeMap<ViewKey, Sequence>> {
    let len = frames[0].len();
    let (po, lo, ro) = layout_offsets(len).ok_or_else(|| parse_error(path, "frame 0", format!("{len} values")))?;
    let mut body = (Vec::new(), Vec::new());
    let mut left = (Vec::new(), Vec::new());
    let mut right = (Vec::new(), Vec::new());
    for (t, v) in frames.iter().enumerate() {
        if v.len() != len {
            return Err(parse_error(path, format!("frame {t}"), format!("{} values, frame 0 has {len}", v.len())));
        }
        let take = |off: usize, joints: usize, stride: usize, out: &mut (Vec<f32>, Vec<f32>)| {
            let block = &v[off..off + joints * stride];
            let present = block.iter().any(|&x| x != 0.0);
            for j in 0..joints {
                out.0.extend([block[j * stride] as f32, block[j * stride + 1] as f32]);
                out.1.push(if present { 1.0 } else { 0.0 });
            }
        };
        take(po, 33, 4, &mut body);
        take(lo, 21, 3, &mut left);
        take(ro, 21, 3, &mut right);
    }
    let t = frames.len();
    let s = CoordSpace::ImageNormalized;
    let mk = |layout, (c, k): (Vec<f32>, Vec<f32>)| Sequence::new(layout, s, t, c, k).map_err(|e| parse_error(path, "data", e));
    Ok(BTreeMap::from([
        (ViewKey::new(Part::Body, 2), mk(LayoutId::MediaPipePose33, body)?),
        (ViewKey::new(Part::LeftHand, 2), mk(LayoutId::MediaPipeHand21, left)?),
        (ViewKey::new(Part::RightHand, 2), mk(LayoutId::MediaPipeHand21, right)?),
    ]))
}

fn sorted_dirs(dir: &Path) -> Result<Vec<PathBuf>> {
    let mut out: Vec<PathBuf> =
        std::fs::read_dir(dir).map_err(|e| DataError::io(dir, e))?.filter_map(|e| e.ok().map(|e| e.path())).filter(|p| p.is_dir()).collect();
    out.sort_by_key(|p| natural_key(&p.file_name().unwrap_or_default().to_string_lossy()));
    Ok(out)
}

fn read_sequence(dir: &Path) -> Result<Vec<Vec<f64>>> {
    let mut files: Vec<(u64, PathBuf)> = Vec::new();
    for e in std::fs::read_dir(dir).map_err(|e| DataError::io(dir, e))? {
        let p = e.map_err(|e| DataError::io(dir, e))?.path();
        if p.extension().is_some_and(|x| x == "npy") {
            let stem = p.file_stem().unwrap_or_default().to_string_lossy().into_owned();
            let n: u64 = stem.parse().map_err(|_| parse_error(&p, "file name", "expected <frame number>.npy"))?;
            files.push((n, p));
        }
    }
    files.sort();
    if files.is_empty() {
        return Err(parse_error(dir, "directory", "no <frame>.npy file (empty clip)"));
    }
    for (i, (n, p)) in files.iter().enumerate() {
        if *n != i as u64 {
            return Err(parse_error(p, "file name", format!("frame {i} is missing (frames must be numbered 0..N-1)")));
        }
    }
    files.iter().map(|(_, p)| std::fs::read(p).map_err(|e| DataError::io(p, e)).and_then(|b| parse_npy(p, &b))).collect()
}

/// Imports `input/<label>/<sequence>/<frame>.npy`; classes are the label folders in name order.
pub fn import(input: &Path) -> Result<Parsed> {
    super::collect(&mut |s| import_into(input, s))
}

/// Imports `input/<label>/<sequence>/<frame>.npy`; classes are the label folders in name order.
/// Streaming: each clip goes to `sink` as soon as it is parsed.
pub fn import_into(input: &Path, sink: &mut dyn ClipSink) -> Result<Parsed> {
    let labels = sorted_dirs(input)?;
    if labels.is_empty() {
        return Err(parse_error(input, "directory", "no <label>/<sequence>/<frame>.npy folders"));
    }
    let mut classes = Vec::new();
    let mut errors = Vec::new();
    for ldir in labels {
        let label = ldir.file_name().unwrap_or_default().to_string_lossy().into_owned();
        classes.push(label.clone());
        for sdir in sorted_dirs(&ldir)? {
            let seq = sdir.file_name().unwrap_or_default().to_string_lossy().into_owned();
            match read_sequence(&sdir).and_then(|frames| sequence_views(&sdir, &frames)) {
                Ok(views) => sink.push(RawClip {
                    id: format!("{label}/{seq}"),
                    label: label.clone(),
                    person: None,
                    source: sdir.display().to_string(),
                    origin: None,
                    views,
                })?,
                Err(err) => errors.push(Skipped { path: sdir.clone(), reason: err.to_string() }),
            }
        }
    }
    Ok(Parsed {
        name: input.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_else(|| "mediapipe".into()),
        description: "MediaPipe Holistic MP_Data: Pose 33 body and two Hand 21 hands, 2D normalized image coordinates".into(),
        fps: 30.0,
        classes,
        clips: Vec::new(),
        split: SplitRule::PerClassRandom,
        errors,
    })
}
