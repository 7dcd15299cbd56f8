//! IKEA ASM 2D poses: `<scan>/<camera>/predictions/pose2d/<method>/scan_video_<frame:012>_keypoints.json`
//! per frame (`{"format": "ikea", "people": [{"person_id", "pose_keypoints_2d", "boxes",
//! "score", ...}]}`), trimmed into clips by `gt_segments.json` (ActivityNet style:
//! `database.<scan>.subset` is `training` or `testing`, `annotation[].segment` is
//! `[start, end]` in frames, end inclusive).
//!
//! - Methods `keypoint_rcnn` and `keypoint_rcnn_ft` give COCO-17 (51 values); `openpose` gives
//!   IKEA ASM's 19 joints (57 values: BODY_25 without the feet, [`LayoutId::OpenPoseBody19`]),
//!   BODY_25 (75) or COCO-18 (54).
//! - Scores: Keypoint R-CNN writes heatmap logits (about 5 to 23 in the published files), which
//!   become confidences by the logistic function `1 / (1 + e^-s)`; a keypoint whose confidence
//!   is below 0.5 (a negative logit) or whose `keypoint_visibility` is 0 is missing. OpenPose's
//!   scores are confidences already (0 = missing).
//! - Person: each clip follows one person ([`super::tracking`]), chosen in the clip's first
//!   frame by `person_rule`; the default is the dataset's own rule (of the people whose box area
//!   exceeds 20000 px², the one whose box centre is nearest the image centre (960, 540); the box
//!   is the keypoints' bounding box where a method writes none), then matched frame to frame by
//!   keypoint distance. Frames where nobody matches are missing.
//! - Each scan is also kept whole as a recording: all its frames, labelled per frame by its
//!   segments (the frames none covers as the background), one person followed through all of
//!   it by the same rule (chosen in its first frame with anyone in it), in its scan's split. A
//!   scan whose segments overlap is not kept whole (the dataset's description says which).
//! - Split: the `subset` of each scan, which is the cross-environment split (environments 4, 5
//!   and 8 are test); validation is a seeded share of the training clips (IKEA ASM's person
//!   ids are not in these files).
//! - Classes: a class-list file (`atomic_action_list.txt`, one name per line, label order)
//!   where given, else the sorted distinct labels.

use super::openpose::triples;
use super::tracking::{follow, Candidate, PersonRule};
use super::{natural_key, parse_error, walk, ClipSink, Parsed, RawClip, RawRecording, Skipped, SplitRule};
use crate::dataset::ViewKey;
use crate::error::{DataError, Result};
use serde::Deserialize;
use skelfuse_core::{CoordSpace, LayoutId, Part, Sequence};
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

#[derive(Debug, Clone)]
pub struct IkeaOptions {
    pub segments: Option<PathBuf>,
    pub classes: Option<PathBuf>,
    pub camera: String,
    pub method: String,
    pub person_rule: PersonRule,
}

impl Default for IkeaOptions {
    fn default() -> Self {
        Self { segments: None, classes: None, camera: "dev3".into(), method: "keypoint_rcnn".into(), person_rule: PersonRule::Central }
    }
}

#[derive(Debug, Deserialize)]
struct Segments {
    database: BTreeMap<String, Scan>,
}

#[derive(Debug, Deserialize)]
struct Scan {
    subset: String,
    #[serde(default)]
    annotation: Vec<Annotation>,
}

#[derive(Debug, Deserialize)]
struct Annotation {
    label: String,
    segment: [f64; 2],
}

#[derive(Debug, Deserialize)]
struct FrameJson {
    #[serde(default)]
    people: Vec<Person>,
}

#[derive(Debug, Deserialize)]
struct Person {
    #[serde(default)]
    pose_keypoints_2d: Vec<f32>,
    #[serde(default)]
    boxes: Vec<f32>,
    #[serde(default)]
    keypoint_visibility: Vec<f32>,
}

/// Whether `method` writes Keypoint R-CNN's logits as keypoint scores.
pub fn scores_are_logits(method: &str) -> bool {
    method.starts_with("keypoint_rcnn")
}

/// Keypoint R-CNN triples with logits -> triples with confidences (0 where missing).
fn logits_to_confidences(v: &mut [f32], visibility: &[f32]) {
    for (j, t) in v.chunks_exact_mut(3).enumerate() {
        let c = 1.0 / (1.0 + (-t[2]).exp());
        let visible = visibility.get(j).is_none_or(|&v| v != 0.0);
        t[2] = if c >= 0.5 && visible { c } else { 0.0 };
    }
}

/// A person in a frame: keypoint triples (scores as confidences) and its box, if written.
#[derive(Debug, Clone)]
pub struct IkeaPerson {
    pub triples: Vec<f32>,
    pub bbox: Option<[f32; 4]>,
}

/// The people of one frame file (all-zero poses left out); with `logits`, the scores are
/// Keypoint R-CNN's logits and come back as confidences.
pub fn parse_people(path: &Path, bytes: &[u8], logits: bool) -> Result<Vec<IkeaPerson>> {
    let f: FrameJson = serde_json::from_slice(bytes).map_err(|e| DataError::Json { path: path.to_path_buf(), source: e })?;
    let mut out = Vec::new();
    for p in f.people {
        if p.pose_keypoints_2d.iter().all(|&v| v == 0.0) {
            continue;
        }
        let bbox = (p.boxes.len() == 4 && p.boxes.iter().all(|v| v.is_finite())).then(|| [p.boxes[0], p.boxes[1], p.boxes[2], p.boxes[3]]);
        let mut triples = p.pose_keypoints_2d;
        if logits {
            logits_to_confidences(&mut triples, &p.keypoint_visibility);
        }
        out.push(IkeaPerson { triples, bbox });
    }
    Ok(out)
}

/// One scan's frames: the people of frame `t` at index `t` (none where its file is missing),
/// with the file, and the body layout.
#[derive(Debug, Clone)]
pub struct ScanFrames {
    pub frames: Vec<(Option<PathBuf>, Vec<IkeaPerson>)>,
    pub layout: LayoutId,
}

/// Reads one scan's frames, every person's keypoints checked.
pub fn read_scan(dir: &Path, logits: bool) -> Result<ScanFrames> {
    let files = walk(dir, &|p| p.file_name().is_some_and(|n| n.to_string_lossy().ends_with("_keypoints.json")))?;
    let mut by_frame: BTreeMap<u64, PathBuf> = BTreeMap::new();
    for f in files {
        let name = f.file_name().unwrap_or_default().to_string_lossy().trim_end_matches("_keypoints.json").to_string();
        let (n, _) = natural_key(name.rsplit('_').next().unwrap_or(""));
        if n == u64::MAX {
            return Err(parse_error(&f, "file name", "no frame number before _keypoints.json"));
        }
        by_frame.insert(n, f);
    }
    let Some(&last) = by_frame.keys().next_back() else {
        return Err(parse_error(dir, "directory", "no *_keypoints.json frames"));
    };
    if last > 1_000_000 {
        return Err(parse_error(dir, "file names", format!("frame number {last} is implausible")));
    }
    let mut frames: Vec<(Option<PathBuf>, Vec<IkeaPerson>)> = (0..=last).map(|_| (None, Vec::new())).collect();
    for (n, p) in by_frame {
        let people = std::fs::read(&p).map_err(|e| DataError::io(&p, e)).and_then(|b| parse_people(&p, &b, logits))?;
        frames[n as usize] = (Some(p), people);
    }
    let len = frames.iter().flat_map(|(_, p)| p.iter()).map(|p| p.triples.len()).find(|&n| n > 0).unwrap_or(51);
    let layout = match len {
        51 => LayoutId::Coco17,
        57 => LayoutId::OpenPoseBody19,
        75 => LayoutId::OpenPoseBody25,
        54 => LayoutId::OpenPoseCoco18,
        n => {
            return Err(parse_error(
                dir,
                "pose_keypoints_2d",
                format!("{n} values: not COCO-17 (51), IKEA ASM's OpenPose 19 joints (57), BODY_25 (75) or COCO-18 (54)"),
            ))
        }
    };
    let (mut c, mut k) = (Vec::new(), Vec::new());
    for (t, (path, people)) in frames.iter().enumerate() {
        for (i, p) in people.iter().enumerate() {
            c.clear();
            k.clear();
            triples(path.as_deref().unwrap_or(dir), t, &format!("person {i}, pose_keypoints_2d"), &p.triples, layout.num_joints(), &mut c, &mut k)?;
        }
    }
    Ok(ScanFrames { frames, layout })
}

/// Frames `start..=end` of a scan as the body of the person followed through them.
pub fn clip_body(dir: &Path, scan: &ScanFrames, start: usize, end: usize, rule: PersonRule) -> Result<Sequence> {
    let frames = &scan.frames[start..=end];
    let cands: Vec<Vec<Candidate>> =
        frames.iter().map(|(_, people)| people.iter().map(|p| Candidate { triples: &p.triples, bbox: p.bbox }).collect()).collect();
    let chosen = follow(&cands, rule, (1920, 1080));
    let (mut coords, mut conf) = (Vec::new(), Vec::new());
    for (t, ((path, people), who)) in frames.iter().zip(&chosen).enumerate() {
        let v: &[f32] = who.map(|i| people[i].triples.as_slice()).unwrap_or(&[]);
        triples(path.as_deref().unwrap_or(dir), start + t, "pose_keypoints_2d", v, scan.layout.num_joints(), &mut coords, &mut conf)?;
    }
    Sequence::new(scan.layout, CoordSpace::ImagePixels { width: 1920, height: 1080 }, frames.len(), coords, conf).map_err(|e| parse_error(dir, "data", e))
}

/// Imports IKEA ASM poses of one camera and method, trimmed by `gt_segments.json`.
pub fn import(input: &Path, opts: &IkeaOptions) -> Result<Parsed> {
    super::collect(&mut |s| import_into(input, opts, s))
}

/// Imports IKEA ASM poses of one camera and method, trimmed by `gt_segments.json`.
/// Streaming: each clip goes to `sink` as soon as it is parsed.
pub fn import_into(input: &Path, opts: &IkeaOptions, sink: &mut dyn ClipSink) -> Result<Parsed> {
    let seg_path = opts.segments.clone().unwrap_or_else(|| input.join("gt_segments.json"));
    let text = std::fs::read(&seg_path).map_err(|e| DataError::io(&seg_path, e))?;
    let segs: Segments = serde_json::from_slice(&text).map_err(|e| DataError::Json { path: seg_path.clone(), source: e })?;
    let listed = opts.classes.as_deref().map(super::clip_list::read_class_list).transpose()?;
    let mut errors = Vec::new();
    let mut not_whole: Vec<String> = Vec::new();
    let mut per_clip = BTreeMap::new();
    let mut labels = BTreeSet::new();
    for (scan, info) in &segs.database {
        let split = match info.subset.as_str() {
            "training" => "train",
            "testing" => "test",
            other => {
                errors.push(Skipped {
                    path: seg_path.clone(),
                    reason: parse_error(&seg_path, format!("database.{scan}.subset"), format!("{other:?} is not training or testing")).to_string(),
                });
                continue;
            }
        };
        let dir = input.join(scan).join(&opts.camera).join("predictions/pose2d").join(&opts.method);
        let seq = match read_scan(&dir, scores_are_logits(&opts.method)) {
            Ok(s) => s,
            Err(e) => {
                errors.push(Skipped { path: dir.clone(), reason: e.to_string() });
                continue;
            }
        };
        // The scan's label per frame (None: no segment covers it); None once segments overlap.
        let mut frame_labels: Option<Vec<Option<String>>> = Some(vec![None; seq.frames.len()]);
        let mut not_whole_why = None;
        for (k, a) in info.annotation.iter().enumerate() {
            let place = format!("database.{scan}.annotation[{k}]");
            let bad = |msg: String| Skipped { path: seg_path.clone(), reason: parse_error(&seg_path, &place, msg).to_string() };
            let [s, e] = a.segment;
            if !(s.is_finite() && e.is_finite()) || s < 0.0 || e < s {
                errors.push(bad(format!("segment {:?} is not a frame range", a.segment)));
                continue;
            }
            if listed.as_ref().is_some_and(|l| !l.contains(&a.label)) {
                errors.push(bad(format!("label {:?} is not in the class list", a.label)));
                continue;
            }
            let (s, e) = (s as usize, e as usize);
            if e >= seq.frames.len() {
                errors.push(bad(format!("segment {s}..={e} lies outside the scan's {} frames", seq.frames.len())));
                continue;
            }
            if let Some(fl) = frame_labels.as_mut() {
                if fl[s..=e].iter().any(Option::is_some) {
                    not_whole_why = Some(format!("{scan}: {place} overlaps an earlier segment"));
                    frame_labels = None;
                } else {
                    fl[s..=e].iter_mut().for_each(|l| *l = Some(a.label.clone()));
                }
            }
            let id = format!("{scan}_{s}-{e}");
            labels.insert(a.label.clone());
            per_clip.insert(id.clone(), split.to_string());
            sink.push(RawClip {
                id,
                label: a.label.clone(),
                person: None,
                source: format!("{}:{s}..={e}", dir.display()),
                origin: Some(super::Origin { recording: scan.clone(), start: s }),
                views: BTreeMap::from([(ViewKey::new(Part::Body, 2), clip_body(&dir, &seq, s, e, opts.person_rule)?)]),
            })?;
        }
        match frame_labels {
            Some(labels) => sink.push_recording(RawRecording {
                id: scan.clone(),
                person: None,
                source: dir.display().to_string(),
                labels,
                background: None,
                split: Some(split.to_string()),
                views: BTreeMap::from([(ViewKey::new(Part::Body, 2), clip_body(&dir, &seq, 0, seq.frames.len() - 1, opts.person_rule)?)]),
            })?,
            None => not_whole.extend(not_whole_why),
        }
    }
    Ok(Parsed {
        name: "ikea-asm".into(),
        description: match not_whole.first() {
            None => format!(
                "IKEA ASM 2D poses ({}, camera {}), trimmed by gt_segments.json; cross-environment split; each scan also kept whole (one person followed through it), its frames no segment covers as the background",
                opts.method, opts.camera
            ),
            Some(why) => format!(
                "IKEA ASM 2D poses ({}, camera {}), trimmed by gt_segments.json; cross-environment split; {} scan(s) not kept whole (one label per frame needed; {why})",
                opts.method,
                opts.camera,
                not_whole.len()
            ),
        },
        fps: 25.0,
        classes: listed.unwrap_or_else(|| labels.into_iter().collect()),
        clips: Vec::new(),
        split: SplitRule::PerClip(per_clip),
        errors,
    })
}
