//! Azure Kinect Body Tracking SDK offline-processor JSON (the ATTACH path): one file per
//! recording and camera, `{"frames": [{"frame_id", "timestamp_usec", "num_bodies",
//! "bodies": [{"body_id", "joint_positions": [[x, y, z] x 32], ...}]}], ...}` with positions in
//! millimetres in the depth camera's frame, plus a clip list ([`super::clip_list`]) whose
//! `recording` is the JSON file's stem and whose frames are positions in `frames[]`.
//!
//! - Body: the `body_id` seen in most frames (ties: the smaller id); frames without it are
//!   missing.
//! - Optional 2D: with camera parameters (intrinsics of the colour camera and, where the 3D
//!   joints are in the depth camera's frame, the depth-to-colour extrinsics) the body is also
//!   projected into the colour image ([`skelfuse_core::geometry::project`]), giving `body_2d`.
//!
//! Camera file (JSON): `{"fx", "fy", "cx", "cy", "width", "height", "extrinsics":
//! {"rotation": [[r00, r01, r02], [..], [..]], "translation": [tx, ty, tz]}}`, the extrinsics
//! optional, translation in millimetres.

use super::clip_list::{classes, cut_views, read_clip_list, stream_clips, Whole};
use super::{parse_error, walk, Parsed, SplitRule};
use crate::dataset::ViewKey;
use crate::error::{DataError, Result};
use serde::Deserialize;
use skelfuse_core::geometry::{project, Extrinsics, Intrinsics};
use skelfuse_core::{CoordSpace, LayoutId, LengthUnit, Part, Sequence};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

#[derive(Debug, Clone)]
pub struct AzureOptions {
    pub clip_list: PathBuf,
    pub classes: Option<PathBuf>,
    pub camera: Option<PathBuf>,
}

/// Camera parameters for the 2D projection.
#[derive(Debug, Clone, Deserialize)]
pub struct CameraFile {
    #[serde(flatten)]
    pub intrinsics: Intrinsics,
    #[serde(default)]
    pub extrinsics: Option<Extrinsics>,
}

#[derive(Debug, Deserialize)]
struct Recording {
    frames: Vec<Frame>,
}

#[derive(Debug, Deserialize)]
struct Frame {
    #[serde(default)]
    bodies: Vec<Body>,
}

#[derive(Debug, Deserialize)]
struct Body {
    body_id: i64,
    joint_positions: Vec<Vec<f32>>,
}

/// Parses one recording into its 3D body sequence.
pub fn parse_recording(path: &Path, bytes: &[u8]) -> Result<Sequence> {
    let rec: Recording = serde_json::from_slice(bytes).map_err(|e| DataError::Json { path: path.to_path_buf(), source: e })?;
    if rec.frames.is_empty() {
        return Err(parse_error(path, "frames", "no frames"));
    }
    let mut counts: BTreeMap<i64, usize> = BTreeMap::new();
    for f in &rec.frames {
        for b in &f.bodies {
            *counts.entry(b.body_id).or_default() += 1;
        }
    }
    let main = counts.iter().max_by(|a, b| a.1.cmp(b.1).then(b.0.cmp(a.0))).map(|(id, _)| *id);
    let mut coords = Vec::with_capacity(rec.frames.len() * 96);
    let mut conf = Vec::with_capacity(rec.frames.len() * 32);
    for (t, f) in rec.frames.iter().enumerate() {
        match f.bodies.iter().find(|b| Some(b.body_id) == main) {
            Some(b) => {
                if b.joint_positions.len() != 32 {
                    return Err(parse_error(
                        path,
                        format!("frames[{t}].bodies[body_id {}]", b.body_id),
                        format!("{} joints, expected 32", b.joint_positions.len()),
                    ));
                }
                for (j, p) in b.joint_positions.iter().enumerate() {
                    if p.len() != 3 || !p.iter().all(|v| v.is_finite()) {
                        return Err(parse_error(path, format!("frames[{t}].joint_positions[{j}]"), format!("{p:?} is not 3 finite numbers")));
                    }
                    coords.extend_from_slice(p);
                    conf.push(1.0);
                }
            }
            None => {
                coords.extend([0.0; 96]);
                conf.extend([0.0; 32]);
            }
        }
    }
    Sequence::new(LayoutId::AzureKinect32, CoordSpace::Camera { unit: LengthUnit::Mm }, rec.frames.len(), coords, conf)
        .map_err(|e| parse_error(path, "data", e))
}

/// Imports every `*.json` under `input` (or one file) with a clip list.
pub fn import(input: &Path, opts: &AzureOptions) -> Result<Parsed> {
    super::collect(&mut |s| import_into(input, opts, s))
}

/// [`import`], each clip going to `sink` as it is cut (one recording in memory at a time).
pub fn import_into(input: &Path, opts: &AzureOptions, sink: &mut dyn super::ClipSink) -> Result<Parsed> {
    let specs = read_clip_list(&opts.clip_list)?;
    let class_names = classes(opts.classes.as_deref(), &opts.clip_list, &specs)?;
    let camera: Option<CameraFile> = match &opts.camera {
        Some(p) => {
            let t = std::fs::read(p).map_err(|e| DataError::io(p, e))?;
            Some(serde_json::from_slice(&t).map_err(|e| DataError::Json { path: p.clone(), source: e })?)
        }
        None => None,
    };
    let files = if input.is_file() { vec![input.to_path_buf()] } else { walk(input, &|p| p.extension().is_some_and(|e| e == "json"))? };
    let by_stem: BTreeMap<String, PathBuf> = files.into_iter().map(|p| (p.file_stem().unwrap_or_default().to_string_lossy().into_owned(), p)).collect();
    let mut errors = Vec::new();
    let not_whole = stream_clips(
        &opts.clip_list,
        &specs,
        &mut errors,
        &|s| {
            let Some(path) = by_stem.get(&s.recording) else {
                let e = parse_error(&opts.clip_list, format!("line {}", s.line), format!("no {}.json in {}", s.recording, input.display()));
                return (opts.clip_list.clone(), Err(e));
            };
            let r = std::fs::read(path).map_err(|e| DataError::io(path, e)).and_then(|b| parse_recording(path, &b)).and_then(|body| {
                let mut views = BTreeMap::new();
                if let Some(cam) = &camera {
                    let p = project(&body, &cam.intrinsics, cam.extrinsics.as_ref()).map_err(|e| parse_error(path, "projection", e))?;
                    views.insert(ViewKey::new(Part::Body, 2), p);
                }
                views.insert(ViewKey::new(Part::Body, 3), body);
                Ok(views)
            });
            (path.clone(), r)
        },
        &|s, views| cut_views(&opts.clip_list, s, views),
        Some(&|views: &BTreeMap<ViewKey, Sequence>| Ok(Whole::from_zero(views.clone()))),
        sink,
    )?;
    Ok(Parsed {
        name: "azure-kinect".into(),
        description: match not_whole.first() {
            None => "Azure Kinect Body Tracking 32-joint 3D bodies (mm) with a clip list; each recording also kept whole, its frames no clip covers as the background".into(),
            Some(why) => format!("Azure Kinect Body Tracking 32-joint 3D bodies (mm) with a clip list; {} recording(s) not kept whole (one label per frame needed; {why})", not_whole.len()),
        },
        fps: 30.0,
        classes: class_names,
        clips: Vec::new(),
        split: SplitRule::PersonRandom,
        errors,
    })
}
