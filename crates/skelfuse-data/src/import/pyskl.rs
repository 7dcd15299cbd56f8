//! PYSKL / MMAction2 skeleton annotation pickles, both ways.
//!
//! The file is a dict `{"split": {name: [frame_dir, ...]}, "annotations": [{"frame_dir",
//! "label", "total_frames", "img_shape", "original_shape", "keypoint" (M x T x V x C float32),
//! "keypoint_score" (M x T x V, 2D data)}, ...]}`.
//!
//! Import:
//! - Person 0 of `keypoint` is the clip's skeleton (the main actor in PYSKL's own files).
//! - Layout from V unless given: 17 `coco_17`, 18 `openpose_coco_18`, 20 `kinect_v1_20`,
//!   21 `mediapipe_hand_21`, 25 `ntu_25`, 32 `azure_kinect_32`, 33 `mediapipe_pose_33`.
//! - C = 2: image pixels (the largest `img_shape` of the file; PYSKL stores (h, w)); C = 3:
//!   metric 3D in metres, world frame.
//! - Confidence: `keypoint_score` clamped to [0, 1] (0 = missing); without scores, joints with
//!   coordinates are present and all-zero joints are missing.
//! - Classes: the label indices `0..K-1` as names, or the names of a class-list file.
//! - Split: the split names with the chosen prefix (`xsub`, `xview`, ...; default the first of
//!   `xsub`, `xset`, `xview`, or none): `*train` -> train, `*val` -> val, `*test` -> test; where
//!   the file has `val` but no `test` (PYSKL's NTU files), `val` is the test set and validation
//!   is carved from train. Clips in no split are skipped and reported.
//! - Persons from a `person` key (skelfuse's exports write one), else from NTU-style frame
//!   dirs (`...P001...`), else none.
//!
//! Export writes the body view of a selection with every split, label and frame count, in
//! the same layout (keypoint `1 x T x V x C`, keypoint_score `1 x T x V`, plus `person`), split
//! names `train`, `val`, `test`.

use super::pickle::{self, NdArray, Value};
use super::{parse_error, ClipSink, Parsed, RawClip, Skipped, SplitRule};
use crate::dataset::{Dataset, Selection, ViewKey};
use crate::error::{DataError, Result};
use skelfuse_core::{CoordSpace, LayoutId, LengthUnit, Part, Sequence};
use std::collections::BTreeMap;
use std::path::Path;

#[derive(Debug, Clone, Default)]
pub struct PysklOptions {
    pub layout: Option<LayoutId>,
    pub split_prefix: Option<String>,
    pub classes: Option<std::path::PathBuf>,
}

fn layout_for(v: usize) -> Option<LayoutId> {
    Some(match v {
        17 => LayoutId::Coco17,
        18 => LayoutId::OpenPoseCoco18,
        19 => LayoutId::OpenPoseBody19,
        20 => LayoutId::KinectV1_20,
        21 => LayoutId::MediaPipeHand21,
        25 => LayoutId::Ntu25,
        32 => LayoutId::AzureKinect32,
        33 => LayoutId::MediaPipePose33,
        _ => return None,
    })
}

fn person_of(frame_dir: &str) -> Option<String> {
    let i = frame_dir.find('P')?;
    let digits = frame_dir.get(i + 1..i + 4)?;
    digits.chars().all(|c| c.is_ascii_digit()).then(|| format!("P{digits}"))
}

/// Imports an annotation pickle.
pub fn import(path: &Path, opts: &PysklOptions) -> Result<Parsed> {
    super::collect(&mut |s| import_into(path, opts, s))
}

/// Imports an annotation pickle.
/// Streaming: each clip goes to `sink` as soon as it is parsed.
pub fn import_into(path: &Path, opts: &PysklOptions, sink: &mut dyn ClipSink) -> Result<Parsed> {
    let bytes = std::fs::read(path).map_err(|e| DataError::io(path, e))?;
    let root = pickle::load(&bytes).map_err(|e| parse_error(path, "pickle", e))?;
    let anns = root.get("annotations").and_then(|a| a.items()).ok_or_else(|| parse_error(path, "annotations", "missing, or not a list"))?;
    let split = root.get("split");
    // Frame dir -> split name.
    let mut membership: BTreeMap<String, String> = BTreeMap::new();
    let mut note_val_as_test = false;
    if let Some(Value::Dict(d)) = &split {
        let names: Vec<String> = d.borrow().iter().filter_map(|(k, _)| k.as_str().map(String::from)).collect();
        let prefix = match &opts.split_prefix {
            Some(p) => p.clone(),
            None => ["xsub", "xset", "xview"].iter().find(|p| names.iter().any(|n| n.starts_with(*p))).map(|s| s.to_string()).unwrap_or_default(),
        };
        let mine: Vec<&String> = names.iter().filter(|n| n.starts_with(&prefix)).collect();
        if mine.is_empty() {
            return Err(parse_error(path, "split", format!("no split named {prefix}*; the file has {}", names.join(", "))));
        }
        let has_test = mine.iter().any(|n| n.ends_with("test"));
        for name in mine {
            let target = if name.ends_with("train") {
                "train"
            } else if name.ends_with("test") || (name.ends_with("val") && !has_test) {
                note_val_as_test |= name.ends_with("val");
                "test"
            } else if name.ends_with("val") {
                "val"
            } else {
                continue;
            };
            let members = split.as_ref().and_then(|s| s.get(name)).and_then(|v| v.items()).unwrap_or_default();
            for m in members {
                if let Some(s) = m.as_str() {
                    membership.insert(s.to_string(), target.to_string());
                }
            }
        }
    }
    let mut max_label = 0usize;
    let mut shape: (u32, u32) = (0, 0);
    for a in &anns {
        if let Some(l) = a.get("label").and_then(|l| l.as_int()) {
            max_label = max_label.max(l.max(0) as usize);
        }
        if let Some(s) = a.get("img_shape").and_then(|s| s.items()) {
            if let [h, w] = s.as_slice() {
                shape.0 = shape.0.max(w.as_int().unwrap_or(0).max(0) as u32);
                shape.1 = shape.1.max(h.as_int().unwrap_or(0).max(0) as u32);
            }
        }
    }
    let classes: Vec<String> = match &opts.classes {
        Some(p) => super::clip_list::read_class_list(p)?,
        None => (0..=max_label).map(|i| i.to_string()).collect(),
    };
    let mut errors = Vec::new();
    let mut per_clip = BTreeMap::new();
    for (i, a) in anns.iter().enumerate() {
        let at = format!("annotations[{i}]");
        match annotation(path, &at, a, opts, shape, &classes) {
            Ok(clip) => {
                match (split.is_some(), membership.get(&clip.id)) {
                    (true, None) => {
                        errors.push(Skipped {
                            path: path.to_path_buf(),
                            reason: parse_error(path, &at, format!("{} is in no {} split", clip.id, opts.split_prefix.as_deref().unwrap_or("chosen")))
                                .to_string(),
                        });
                        continue;
                    }
                    (_, Some(s)) => {
                        per_clip.insert(clip.id.clone(), s.clone());
                    }
                    (false, None) => {}
                }
                sink.push(clip)?;
            }
            Err(e) => errors.push(Skipped { path: path.to_path_buf(), reason: e.to_string() }),
        }
    }
    let split_rule = if split.is_some() { SplitRule::PerClip(per_clip) } else { SplitRule::PersonRandom };
    Ok(Parsed {
        name: path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "pyskl".into()),
        description: format!("PYSKL/MMAction2 annotations from {}{}", path.display(), if note_val_as_test { " (its val split is the test set)" } else { "" }),
        fps: 30.0,
        classes,
        clips: Vec::new(),
        split: split_rule,
        errors,
    })
}

fn annotation(path: &Path, at: &str, a: &Value, opts: &PysklOptions, shape: (u32, u32), classes: &[String]) -> Result<RawClip> {
    let bad = |field: &str, msg: String| parse_error(path, format!("{at}.{field}"), msg);
    let frame_dir = a.get("frame_dir").and_then(|v| v.as_str().map(String::from)).ok_or_else(|| bad("frame_dir", "missing or not a string".into()))?;
    let label = a.get("label").and_then(|v| v.as_int()).ok_or_else(|| bad("label", "missing or not an integer".into()))?;
    let label = usize::try_from(label)
        .ok()
        .filter(|&l| l < classes.len())
        .ok_or_else(|| bad("label", format!("{label} is not a class index (0..{})", classes.len())))?;
    let kp = match a.get("keypoint") {
        Some(Value::Array(k)) => k,
        _ => return Err(bad("keypoint", "missing or not an array".into())),
    };
    let [m, t, v, c] = kp.shape[..] else {
        return Err(bad("keypoint", format!("shape {:?} is not M x T x V x C", kp.shape)));
    };
    if m == 0 || t == 0 || !(2..=3).contains(&c) {
        return Err(bad("keypoint", format!("shape {:?}: needs a person, a frame and C of 2 or 3", kp.shape)));
    }
    let layout = opts.layout.or_else(|| layout_for(v)).ok_or_else(|| DataError::UnnamedLayout {
        path: path.to_path_buf(),
        place: format!("{at}.keypoint"),
        joints: v,
    })?;
    if layout.layout().kind != skelfuse_core::LayoutKind::Body {
        return Err(bad("keypoint", format!("layout {layout} is a hand layout; the keypoints are a body's")));
    }
    if layout.num_joints() != v {
        return Err(bad("keypoint", format!("{v} joints, layout {layout} has {}", layout.num_joints())));
    }
    let values = kp.to_f32().map_err(|e| bad("keypoint", e.to_string()))?;
    let scores = match a.get("keypoint_score") {
        Some(Value::Array(s)) => {
            if s.shape != [m, t, v] {
                return Err(bad("keypoint_score", format!("shape {:?}, keypoint is {:?}", s.shape, kp.shape)));
            }
            Some(s.to_f32().map_err(|e| bad("keypoint_score", e.to_string()))?)
        }
        Some(Value::None) | None => None,
        Some(other) => return Err(bad("keypoint_score", format!("a {}, expected an array", other.kind()))),
    };
    let mut coords = Vec::with_capacity(t * v * c);
    let mut conf = Vec::with_capacity(t * v);
    for i in 0..t * v {
        let xyz = &values[i * c..(i + 1) * c];
        if let Some(bad_v) = xyz.iter().find(|x| !x.is_finite()) {
            return Err(bad("keypoint", format!("frame {}, joint {}: {bad_v} is not finite", i / v, i % v)));
        }
        let score = match &scores {
            Some(s) if s[i].is_finite() => s[i].clamp(0.0, 1.0),
            Some(_) => 0.0,
            None => (xyz.iter().any(|&x| x != 0.0)) as u8 as f32,
        };
        coords.extend_from_slice(xyz);
        conf.push(score);
    }
    let space = if c == 2 { CoordSpace::ImagePixels { width: shape.0.max(1), height: shape.1.max(1) } } else { CoordSpace::World { unit: LengthUnit::M } };
    let seq = Sequence::new(layout, space, t, coords, conf).map_err(|e| bad("keypoint", e.to_string()))?;
    Ok(RawClip {
        id: frame_dir.clone(),
        label: classes[label].clone(),
        person: a.get("person").and_then(|p| p.as_str().map(String::from)).or_else(|| person_of(&frame_dir)),
        source: format!("{}:{at}", path.display()),
        origin: None,
        views: BTreeMap::from([(ViewKey::new(Part::Body, c), seq)]),
    })
}

/// Writes the body view of `sel` as a PYSKL annotation pickle (through a temporary file).
pub fn export(ds: &Dataset, sel: Selection, out: &Path) -> Result<usize> {
    let key = ViewKey::new(Part::Body, sel.body_dims);
    let mut splits: BTreeMap<String, Vec<Value>> = BTreeMap::new();
    let mut anns = Vec::with_capacity(ds.len());
    if !ds.manifest.views.contains_key(&key) {
        return Err(DataError::Selection(format!("no {key} view to export")));
    }
    for (i, info) in ds.manifest.clips.iter().enumerate() {
        let seq = ds.view(i, key)?;
        let (t, v, c) = (seq.frames(), seq.joints(), seq.dims());
        let mut fields = vec![
            (Value::str("frame_dir"), Value::str(&info.id)),
            (Value::str("label"), Value::Int(info.label as i64)),
            (Value::str("person"), Value::str(&info.person)),
            (Value::str("total_frames"), Value::Int(t as i64)),
            (Value::str("keypoint"), Value::Array(NdArray::from_f32(vec![1, t, v, c], seq.coords()))),
            (Value::str("keypoint_score"), Value::Array(NdArray::from_f32(vec![1, t, v], seq.conf()))),
        ];
        if let CoordSpace::ImagePixels { width, height } = seq.space {
            let hw = Value::Tuple(vec![Value::Int(height as i64), Value::Int(width as i64)]);
            fields.push((Value::str("img_shape"), hw.clone()));
            fields.push((Value::str("original_shape"), hw));
        }
        anns.push(Value::dict(fields));
        splits.entry(info.split.clone()).or_default().push(Value::str(&info.id));
    }
    let split = Value::dict(splits.into_iter().map(|(k, v)| (Value::Str(k), Value::list(v))).collect());
    let root = Value::dict(vec![(Value::str("split"), split), (Value::str("annotations"), Value::list(anns))]);
    crate::dataset::write_atomic(out, &pickle::dump(&root))?;
    Ok(ds.len())
}
