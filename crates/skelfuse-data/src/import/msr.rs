//! MSR Action3D skeletons: `aXX_sYY_eZZ_skeleton3D.txt` (action, subject, repetition), 20 rows
//! of `x y z c` per frame in Kinect v1 world coordinates (metres), joints in MSR's order
//! ([`LayoutId::KinectV1_20`]).
//!
//! - A joint whose x, y, z are all 0 is missing; otherwise it is present with confidence
//!   `clamp(c, 0.05, 1)` (MSR's fourth value is a tracking quality, often 0 for tracked joints,
//!   so it does not decide presence).
//! - Frames with every joint at 0 are dropped (as VA-CNN does); a file with no other frame is
//!   bad (`a13_s09_e02` is all zeros in the public copy).
//! - Split: the usual cross-subject protocol, subjects 1, 3, 5, 7, 9 train and 2, 4, 6, 8, 10
//!   test; validation is carved from the training subjects.

use super::{parse_error, walk, ClipSink, Parsed, RawClip, Skipped, SplitRule};
use crate::dataset::ViewKey;
use crate::error::Result;
use skelfuse_core::{CoordSpace, LayoutId, LengthUnit, Part, Sequence};
use std::collections::BTreeMap;
use std::path::Path;

pub const ACTIONS: [&str; 20] = [
    "high arm wave",
    "horizontal arm wave",
    "hammer",
    "hand catch",
    "forward punch",
    "high throw",
    "draw x",
    "draw tick",
    "draw circle",
    "hand clap",
    "two hand wave",
    "side boxing",
    "bend",
    "forward kick",
    "side kick",
    "jogging",
    "tennis swing",
    "tennis serve",
    "golf swing",
    "pick up and throw",
];

/// `(action 1..=20, subject, repetition)` from a file name.
pub fn parse_name(name: &str) -> Option<(usize, usize, usize)> {
    let stem = name.strip_suffix("_skeleton3D.txt")?;
    let mut it = stem.split('_');
    let a = it.next()?.strip_prefix('a')?.parse().ok()?;
    let s = it.next()?.strip_prefix('s')?.parse().ok()?;
    let e = it.next()?.strip_prefix('e')?.parse().ok()?;
    (it.next().is_none() && (1..=20).contains(&a)).then_some((a, s, e))
}

/// Parses one skeleton file from its text.
pub fn parse_text(path: &Path, text: &str) -> Result<Sequence> {
    let j_n = 20;
    let mut coords = Vec::new();
    let mut conf = Vec::new();
    let mut rows = 0usize;
    for (n, line) in text.lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let vals: Vec<f32> = line
            .split_whitespace()
            .map(|v| v.parse::<f32>())
            .collect::<std::result::Result<_, _>>()
            .map_err(|e| parse_error(path, format!("line {}", n + 1), format!("not a number ({e}): {line:?}")))?;
        if vals.len() != 4 {
            return Err(parse_error(path, format!("line {}", n + 1), format!("{} values, expected 4 (x y z c)", vals.len())));
        }
        if let Some(v) = vals.iter().find(|v| !v.is_finite()) {
            return Err(parse_error(path, format!("line {}", n + 1), format!("value {v} is not finite")));
        }
        rows += 1;
        let present = vals[..3].iter().any(|&v| v != 0.0);
        coords.extend_from_slice(&vals[..3]);
        conf.push(if present { vals[3].clamp(0.05, 1.0) } else { 0.0 });
    }
    if rows == 0 {
        return Err(parse_error(path, "file", "empty"));
    }
    if !rows.is_multiple_of(j_n) {
        return Err(parse_error(path, format!("line {rows}"), format!("{rows} rows is not a multiple of {j_n} joints (truncated?)")));
    }
    // Drop frames in which no joint is present.
    let frames = rows / j_n;
    let keep: Vec<usize> = (0..frames).filter(|&t| conf[t * j_n..(t + 1) * j_n].iter().any(|&c| c > 0.0)).collect();
    if keep.is_empty() {
        return Err(parse_error(path, "file", format!("all {frames} frames are zero")));
    }
    let c: Vec<f32> = keep.iter().flat_map(|&t| coords[t * j_n * 3..(t + 1) * j_n * 3].iter().copied()).collect();
    let k: Vec<f32> = keep.iter().flat_map(|&t| conf[t * j_n..(t + 1) * j_n].iter().copied()).collect();
    Sequence::new(LayoutId::KinectV1_20, CoordSpace::World { unit: LengthUnit::M }, keep.len(), c, k).map_err(|e| parse_error(path, "data", e))
}

/// Imports every `aXX_sYY_eZZ_skeleton3D.txt` under `input`.
pub fn import(input: &Path) -> Result<Parsed> {
    super::collect(&mut |s| import_into(input, s))
}

/// Imports every `aXX_sYY_eZZ_skeleton3D.txt` under `input`.
/// Streaming: each clip goes to `sink` as soon as it is parsed.
pub fn import_into(input: &Path, sink: &mut dyn ClipSink) -> Result<Parsed> {
    let files = walk(input, &|p| p.file_name().and_then(|n| n.to_str()).and_then(parse_name).is_some())?;
    if files.is_empty() {
        return Err(parse_error(input, "directory", "no aXX_sYY_eZZ_skeleton3D.txt file found"));
    }
    let mut errors = Vec::new();
    for f in files {
        let name = f.file_name().and_then(|n| n.to_str()).unwrap_or_default().to_string();
        let (a, s, e) = parse_name(&name).expect("filtered by name");
        let seq = std::fs::read_to_string(&f).map_err(|e| crate::DataError::io(&f, e)).and_then(|t| parse_text(&f, &t));
        match seq {
            Ok(seq) => sink.push(RawClip {
                id: format!("a{a:02}_s{s:02}_e{e:02}"),
                label: ACTIONS[a - 1].to_string(),
                person: Some(format!("s{s:02}")),
                source: f.display().to_string(),
                origin: None,
                views: BTreeMap::from([(ViewKey::new(Part::Body, 3), seq)]),
            })?,
            Err(err) => errors.push(Skipped { path: f.clone(), reason: err.to_string() }),
        }
    }
    let test = [2, 4, 6, 8, 10].iter().map(|s| format!("s{s:02}")).collect();
    Ok(Parsed {
        name: "msr-action3d".into(),
        description: "MSR Action3D, Kinect v1 20-joint 3D skeletons (world coordinates, m); cross-subject split".into(),
        fps: 15.0,
        classes: ACTIONS.iter().map(|s| s.to_string()).collect(),
        clips: Vec::new(),
        split: SplitRule::TestPersons(test),
        errors,
    })
}
