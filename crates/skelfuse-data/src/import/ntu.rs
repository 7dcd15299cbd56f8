//! NTU RGB+D `.skeleton` text files (`SsssCcccPpppRrrrAaaa.skeleton`: setup, camera, person,
//! replication, action), as read by the dataset's `read_skeleton_file.m`: the frame count, then
//! per frame a body count and per body a line of 10 values (bodyID, clippedEdges,
//! handLeftConfidence, handLeftState, handRightConfidence, handRightState, isRestricted, leanX,
//! leanY, trackingState), the joint count (25) and per joint a line of 12 values (x, y, z,
//! depthX, depthY, colorX, colorY, orientW, orientX, orientY, orientZ, trackingState).
//!
//! - Main actor only: the bodyID present in most frames (ties: the first seen). Frames without
//!   it are missing.
//! - Views: `body_3d` (camera space, m) and `body_2d` (colour image pixels, 1920x1080), layout
//!   [`LayoutId::Ntu25`]. Joint tracking state 2 (tracked) gives confidence 1, 1 (inferred)
//!   0.5, 0 (not tracked) a missing joint.
//! - Classes are the action codes `A001`.. found; persons `P001`..
//! - Splits: cross-subject (the published NTU60 + NTU120 training subjects; the rest test) or
//!   cross-view (cameras 2 and 3 train, camera 1 test).

use super::{parse_error, walk, ClipSink, Parsed, RawClip, Skipped, SplitRule};
use crate::dataset::ViewKey;
use crate::error::{DataError, Result};
use skelfuse_core::{CoordSpace, LayoutId, LengthUnit, Part, Sequence};
use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

/// Cross-subject training subjects (NTU RGB+D 60 and 120 papers).
pub const XSUB_TRAIN: [u32; 53] = [
    1, 2, 4, 5, 8, 9, 13, 14, 15, 16, 17, 18, 19, 25, 27, 28, 31, 34, 35, 38, 45, 46, 47, 49, 50, 52, 53, 54, 55, 56, 57, 58, 59, 70, 74, 78, 80, 81, 82, 83,
    84, 85, 86, 89, 91, 92, 93, 94, 95, 97, 98, 100, 103,
];

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Protocol {
    CrossSubject,
    CrossView,
}

/// `(setup, camera, person, replication, action)` from a file name.
pub fn parse_name(name: &str) -> Option<(u32, u32, u32, u32, u32)> {
    let s = name.strip_suffix(".skeleton")?;
    if s.len() != 20 || !s.is_ascii() {
        return None;
    }
    let num = |tag: char, at: usize| -> Option<u32> { (s[at..].starts_with(tag)).then(|| s[at + 1..at + 4].parse().ok()).flatten() };
    Some((num('S', 0)?, num('C', 4)?, num('P', 8)?, num('R', 12)?, num('A', 16)?))
}

struct Lines<'a> {
    path: &'a Path,
    it: std::iter::Enumerate<std::str::Lines<'a>>,
    line: usize,
}

impl<'a> Lines<'a> {
    fn values(&mut self, n: usize, what: &str) -> Result<Vec<f32>> {
        let (i, l) = self
            .it
            .next()
            .ok_or_else(|| parse_error(self.path, format!("line {}", self.line + 1), format!("file ends where {what} should be (truncated?)")))?;
        self.line = i + 1;
        let v: Vec<f32> = l
            .split_whitespace()
            .map(|t| t.parse::<f32>())
            .collect::<std::result::Result<_, _>>()
            .map_err(|_| parse_error(self.path, format!("line {}", self.line), format!("{what}: not numbers: {l:?}")))?;
        if v.len() != n {
            return Err(parse_error(self.path, format!("line {}", self.line), format!("{what}: {} values, expected {n}", v.len())));
        }
        Ok(v)
    }

    fn count(&mut self, what: &str, max: usize) -> Result<usize> {
        let v = self.values(1, what)?[0];
        if v < 0.0 || v.fract() != 0.0 || v as usize > max {
            return Err(parse_error(self.path, format!("line {}", self.line), format!("{what} {v} is not a count in 0..={max}")));
        }
        Ok(v as usize)
    }
}

/// Parses one `.skeleton` file into its 3D and 2D main-actor sequences.
pub fn parse_text(path: &Path, text: &str) -> Result<(Sequence, Sequence)> {
    let mut lines = Lines { path, it: text.lines().enumerate(), line: 0 };
    let frames = lines.count("frame count", 1_000_000)?;
    if frames == 0 {
        return Err(parse_error(path, "line 1", "no frames"));
    }
    // Per frame: bodyID -> (25 x [x, y, z, colorX, colorY, state]).
    let mut all: Vec<Vec<(u64, Vec<[f32; 6]>)>> = Vec::with_capacity(frames);
    let mut order: Vec<u64> = Vec::new();
    for t in 0..frames {
        let n = lines.count(&format!("frame {t} body count"), 16)?;
        let mut bodies = Vec::with_capacity(n);
        for _ in 0..n {
            let info = lines.values(10, &format!("frame {t} body info"))?;
            let id = info[0] as u64;
            let jn = lines.count(&format!("frame {t} joint count"), 25)?;
            if jn != 25 {
                return Err(parse_error(path, format!("line {}", lines.line), format!("frame {t}: {jn} joints, expected 25")));
            }
            let mut joints = Vec::with_capacity(25);
            for j in 0..25 {
                let v = lines.values(12, &format!("frame {t} joint {j}"))?;
                if !v.iter().all(|x| x.is_finite()) {
                    return Err(parse_error(path, format!("line {}", lines.line), format!("frame {t} joint {j}: not finite")));
                }
                joints.push([v[0], v[1], v[2], v[5], v[6], v[11]]);
            }
            if !order.contains(&id) {
                order.push(id);
            }
            bodies.push((id, joints));
        }
        all.push(bodies);
    }
    let mut count: BTreeMap<u64, usize> = BTreeMap::new();
    for f in &all {
        for (id, _) in f {
            *count.entry(*id).or_default() += 1;
        }
    }
    let main = order.iter().copied().max_by(|a, b| count[a].cmp(&count[b]).then(order.iter().position(|x| x == b).cmp(&order.iter().position(|x| x == a))));
    let Some(main) = main else {
        return Err(parse_error(path, "file", "no body in any frame"));
    };
    let (mut c3, mut c2, mut k) = (Vec::new(), Vec::new(), Vec::new());
    for f in &all {
        match f.iter().find(|(id, _)| *id == main) {
            Some((_, joints)) => {
                for j in joints {
                    let conf = match j[5] as i32 {
                        2 => 1.0,
                        1 => 0.5,
                        _ => 0.0,
                    };
                    c3.extend([j[0], j[1], j[2]]);
                    c2.extend([j[3], j[4]]);
                    k.push(conf);
                }
            }
            None => {
                c3.extend([0.0; 75]);
                c2.extend([0.0; 50]);
                k.extend([0.0; 25]);
            }
        }
    }
    let s3 = Sequence::new(LayoutId::Ntu25, CoordSpace::Camera { unit: LengthUnit::M }, frames, c3, k.clone()).map_err(|e| parse_error(path, "data", e))?;
    let s2 = Sequence::new(LayoutId::Ntu25, CoordSpace::ImagePixels { width: 1920, height: 1080 }, frames, c2, k).map_err(|e| parse_error(path, "data", e))?;
    Ok((s3, s2))
}

/// Imports every `SsssCcccPpppRrrrAaaa.skeleton` under `input`.
pub fn import(input: &Path, protocol: Protocol) -> Result<Parsed> {
    super::collect(&mut |s| import_into(input, protocol, s))
}

/// Imports every `SsssCcccPpppRrrrAaaa.skeleton` under `input`.
/// Streaming: each clip goes to `sink` as soon as it is parsed.
pub fn import_into(input: &Path, protocol: Protocol, sink: &mut dyn ClipSink) -> Result<Parsed> {
    let files = walk(input, &|p| p.file_name().and_then(|n| n.to_str()).and_then(parse_name).is_some())?;
    if files.is_empty() {
        return Err(parse_error(input, "directory", "no SsssCcccPpppRrrrAaaa.skeleton file found"));
    }
    let mut errors = Vec::new();
    let mut per_clip = BTreeMap::new();
    let mut classes = BTreeSet::new();
    let mut persons = BTreeSet::new();
    for f in files {
        let name = f.file_name().and_then(|n| n.to_str()).unwrap_or_default().to_string();
        let (_, cam, person, _, action) = parse_name(&name).expect("filtered by name");
        match std::fs::read_to_string(&f).map_err(|e| DataError::io(&f, e)).and_then(|t| parse_text(&f, &t)) {
            Ok((s3, s2)) => {
                let id = name.trim_end_matches(".skeleton").to_string();
                let label = format!("A{action:03}");
                classes.insert(label.clone());
                per_clip.insert(id.clone(), if cam == 1 { "test" } else { "train" }.to_string());
                persons.insert(format!("P{person:03}"));
                sink.push(RawClip {
                    id: id.clone(),
                    label,
                    person: Some(format!("P{person:03}")),
                    source: f.display().to_string(),
                    origin: Some(super::Origin { recording: id.clone(), start: 0 }),
                    views: BTreeMap::from([(ViewKey::new(Part::Body, 3), s3), (ViewKey::new(Part::Body, 2), s2)]),
                })?;
            }
            Err(e) => errors.push(Skipped { path: f.clone(), reason: e.to_string() }),
        }
    }
    let split = match protocol {
        Protocol::CrossView => SplitRule::PerClip(per_clip),
        Protocol::CrossSubject => SplitRule::TestPersons(persons.into_iter().filter(|p: &String| !XSUB_TRAIN.contains(&p[1..].parse().unwrap_or(0))).collect()),
    };
    Ok(Parsed {
        name: "ntu-rgbd".into(),
        description: format!("NTU RGB+D Kinect v2 25-joint main actor, 3D (m) and 2D colour pixels; {protocol:?} split"),
        fps: 30.0,
        classes: classes.into_iter().collect(),
        clips: Vec::new(),
        split,
        errors,
    })
}
