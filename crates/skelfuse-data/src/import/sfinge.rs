//! SFINGE3D V1 dictionary: `Dictionary/<gesture 1..13>/<n>.txt`, one row per frame (20 fps) of
//! 140 `;`-separated floats: 20 Leap Motion joints x (x, y, z position, then a quaternion
//! x, y, z, w), joints in [`LayoutId::LeapMotion20`] order. Positions are taken as metres (the
//! recordings' palm-to-fingertip distances are about 0.1), quaternions are not imported.
//!
//! The dataset is hands only: the hand is stored as the `body_3d` view, so the `body` fusion
//! encodes it. It has no person ids, so the split is a seeded per-class split.

use super::{natural_key, parse_error, walk, ClipSink, Parsed, RawClip, Skipped, SplitRule};
use crate::dataset::ViewKey;
use crate::error::Result;
use skelfuse_core::{CoordSpace, LayoutId, LengthUnit, Part, Sequence};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

pub const GESTURES: [&str; 13] = ["one", "two", "three", "four", "OK", "pinch", "grab", "expand", "tap", "swipe left", "swipe right", "swipe V", "swipe O"];

const JOINTS: usize = 20;
const FIELDS: usize = JOINTS * 7;

/// Parses one dictionary file from its text.
pub fn parse_text(path: &Path, text: &str) -> Result<Sequence> {
    let mut coords = Vec::new();
    let mut frames = 0;
    for (n, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() {
            continue;
        }
        let fields: Vec<&str> = line.trim_end_matches(';').split(';').collect();
        if fields.len() != FIELDS {
            return Err(parse_error(path, format!("line {}", n + 1), format!("{} values, expected {FIELDS} (20 joints x 7)", fields.len())));
        }
        for j in 0..JOINTS {
            for k in 0..3 {
                let f = fields[j * 7 + k].trim();
                let v: f32 = f.parse().map_err(|_| parse_error(path, format!("line {}, field {}", n + 1, j * 7 + k + 1), format!("not a number: {f:?}")))?;
                if !v.is_finite() {
                    return Err(parse_error(path, format!("line {}, field {}", n + 1, j * 7 + k + 1), format!("{v} is not finite")));
                }
                coords.push(v);
            }
        }
        frames += 1;
    }
    if frames == 0 {
        return Err(parse_error(path, "file", "no frames"));
    }
    Sequence::from_coords(LayoutId::LeapMotion20, CoordSpace::World { unit: LengthUnit::M }, frames, coords).map_err(|e| parse_error(path, "data", e))
}

/// Imports `input/Dictionary/<class>/<n>.txt` (or `input/<class>/<n>.txt`).
pub fn import(input: &Path) -> Result<Parsed> {
    super::collect(&mut |s| import_into(input, s))
}

/// Imports `input/Dictionary/<class>/<n>.txt` (or `input/<class>/<n>.txt`).
/// Streaming: each clip goes to `sink` as soon as it is parsed.
pub fn import_into(input: &Path, sink: &mut dyn ClipSink) -> Result<Parsed> {
    let dict = if input.join("Dictionary").is_dir() { input.join("Dictionary") } else { input.to_path_buf() };
    let mut errors = Vec::new();
    let mut found = 0;
    for (gi, name) in GESTURES.iter().enumerate() {
        let dir = dict.join((gi + 1).to_string());
        if !dir.is_dir() {
            continue;
        }
        let mut files: Vec<PathBuf> = walk(&dir, &|p| p.extension().is_some_and(|e| e == "txt"))?;
        files.sort_by_key(|p| natural_key(&p.file_name().unwrap_or_default().to_string_lossy()));
        for f in files {
            found += 1;
            let stem = f.file_stem().unwrap_or_default().to_string_lossy().into_owned();
            match std::fs::read_to_string(&f).map_err(|e| crate::DataError::io(&f, e)).and_then(|t| parse_text(&f, &t)) {
                Ok(seq) => sink.push(RawClip {
                    id: format!("g{:02}_{stem}", gi + 1),
                    label: name.to_string(),
                    person: None,
                    source: f.display().to_string(),
                    origin: None,
                    views: BTreeMap::from([(ViewKey::new(Part::Body, 3), seq)]),
                })?,
                Err(err) => errors.push(Skipped { path: f.clone(), reason: err.to_string() }),
            }
        }
    }
    if found == 0 {
        return Err(parse_error(input, "directory", "no Dictionary/<1..13>/<n>.txt file found"));
    }
    Ok(Parsed {
        name: "sfinge3d".into(),
        description: "SFINGE3D V1 dictionary, Leap Motion 20-joint hands (positions, m), stored as the body view".into(),
        fps: 20.0,
        classes: GESTURES.iter().map(|s| s.to_string()).collect(),
        clips: Vec::new(),
        split: SplitRule::PerClassRandom,
        errors,
    })
}
