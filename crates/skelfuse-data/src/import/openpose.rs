//! OpenPose per-frame JSON: one directory per recording holding `<name>_<frame>_keypoints.json`
//! files, each `{"people": [{"pose_keypoints_2d": [...], "hand_left_keypoints_2d": [...],
//! "hand_right_keypoints_2d": [...]}]}` with flat `x, y, score` triples, plus a clip list
//! ([`super::clip_list`]).
//!
//! - Frames are the numbers OpenPose writes into the file names (the last number before
//!   `_keypoints.json`: `video_000000000300_keypoints.json` is frame 300), and a clip list's
//!   `start_frame`/`end_frame` are those numbers: a folder holding frames 300-749 (OpenPose run
//!   on part of a video) takes the clip list of the whole video. A recording spans its first to
//!   its last numbered file; a clip reaching outside it is an error, and a number inside it
//!   with no file is a missing frame (nobody in it), unless the clip has no file at all.
//! - Body layout by length: 75 values = BODY_25, 54 = COCO-18. Hands: 21 keypoints, which
//!   OpenPose orders as MediaPipe does, so they use [`LayoutId::MediaPipeHand21`].
//! - Person: each clip follows one person ([`super::tracking`]): chosen in the clip's first
//!   frame by `person_rule` (default: the largest sum of pose keypoint scores), then matched
//!   frame to frame by keypoint distance; a frame where nobody matches is missing.
//! - Each recording is also kept whole (its first to its last numbered file, labelled per frame
//!   by its clips, the frames no clip covers as the background), one person followed through
//!   all of it by the same rule, chosen in its first frame with anyone in it; so where several
//!   people take turns, a clip's person and the whole recording's person at the same frames can
//!   differ.
//! - A keypoint with score 0 is missing; others keep their score as confidence (clamped to 1).
//! - Coordinates are pixels of an image whose size is given (`--image-size`, default 1920x1080).
//!   Where recordings differ in size, `image_sizes` (a CSV `recording,WIDTHxHEIGHT`; recordings
//!   not listed have `image_size`) gives each its own, and every view is then stored in
//!   normalized image coordinates (x / width, y / height), one space for all recordings.

use super::clip_list::{classes, read_clip_list, stream_clips, ClipSpec};
use super::tracking::{follow, Candidate, PersonRule};
use super::{parse_error, walk, Parsed, SplitRule};
use crate::dataset::ViewKey;
use crate::error::{DataError, Result};
use serde::Deserialize;
use skelfuse_core::{CoordSpace, LayoutId, Part, Sequence};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

#[derive(Debug, Clone)]
pub struct OpenPoseOptions {
    pub clip_list: PathBuf,
    pub classes: Option<PathBuf>,
    pub image_size: (u32, u32),
    /// CSV `recording,WIDTHxHEIGHT` for recordings of another size (views then normalized).
    pub image_sizes: Option<PathBuf>,
    pub person_rule: PersonRule,
}

/// Reads a `recording,WIDTHxHEIGHT` CSV.
pub fn read_image_sizes(path: &Path) -> Result<BTreeMap<String, (u32, u32)>> {
    let text = std::fs::read_to_string(path).map_err(|e| DataError::io(path, e))?;
    let mut out = BTreeMap::new();
    for (n, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') || (n == 0 && line.to_ascii_lowercase().starts_with("recording,")) {
            continue;
        }
        let at = format!("line {}", n + 1);
        let (r, size) = line.split_once(',').ok_or_else(|| parse_error(path, &at, "expected `recording,WIDTHxHEIGHT`"))?;
        let wh = size.trim().split_once('x').and_then(|(w, h)| Some((w.trim().parse::<u32>().ok()?, h.trim().parse::<u32>().ok()?)));
        match wh {
            Some((w, h)) if w > 0 && h > 0 => {
                out.insert(r.trim().to_string(), (w, h));
            }
            _ => return Err(parse_error(path, &at, format!("{:?} is not WIDTHxHEIGHT in pixels", size.trim()))),
        }
    }
    Ok(out)
}

#[derive(Debug, Deserialize)]
struct FrameJson {
    #[serde(default)]
    people: Vec<PersonJson>,
}

#[derive(Debug, Deserialize)]
struct PersonJson {
    #[serde(default)]
    pose_keypoints_2d: Vec<f32>,
    #[serde(default)]
    hand_left_keypoints_2d: Vec<f32>,
    #[serde(default)]
    hand_right_keypoints_2d: Vec<f32>,
}

/// One person in a frame: pose, left hand and right hand triples (empty where absent).
#[derive(Debug, Clone, Default)]
pub struct FramePose {
    pub pose: Vec<f32>,
    pub left: Vec<f32>,
    pub right: Vec<f32>,
}

/// Parses one frame file: every person in it.
pub fn parse_people(path: &Path, bytes: &[u8]) -> Result<Vec<FramePose>> {
    let f: FrameJson = serde_json::from_slice(bytes).map_err(|e| DataError::Json { path: path.to_path_buf(), source: e })?;
    Ok(f.people.into_iter().map(|p| FramePose { pose: p.pose_keypoints_2d, left: p.hand_left_keypoints_2d, right: p.hand_right_keypoints_2d }).collect())
}

/// A recording: every frame's people by frame number (from the file names), with the file each
/// came from, and the body layout.
#[derive(Debug, Clone)]
pub struct Recording {
    /// The recording's directory and name (the clip list's `recording`).
    pub dir: PathBuf,
    pub name: String,
    pub frames: BTreeMap<u64, (PathBuf, Vec<FramePose>)>,
    pub layout: LayoutId,
}

impl Recording {
    /// The first and last frame numbers.
    pub fn span(&self) -> (u64, u64) {
        (self.frames.keys().next().copied().unwrap_or(0), self.frames.keys().next_back().copied().unwrap_or(0))
    }
}

/// The frame number in an OpenPose file name (`<name>_<frame>_keypoints.json`).
pub fn frame_number(path: &Path) -> Result<u64> {
    let name = path.file_name().unwrap_or_default().to_string_lossy().trim_end_matches("_keypoints.json").to_string();
    let last = name.rsplit('_').next().unwrap_or("");
    match last.parse::<u64>() {
        Ok(n) if !last.is_empty() && last.bytes().all(|b| b.is_ascii_digit()) => Ok(n),
        _ => Err(parse_error(path, "file name", "no frame number before _keypoints.json (OpenPose names frames <video>_<frame>_keypoints.json)")),
    }
}

/// Triples -> (coords, conf) for `joints` joints; an empty triple list is an absent part.
pub fn triples(path: &Path, frame: usize, field: &str, v: &[f32], joints: usize, coords: &mut Vec<f32>, conf: &mut Vec<f32>) -> Result<()> {
    if v.is_empty() {
        coords.extend(std::iter::repeat_n(0.0, joints * 2));
        conf.extend(std::iter::repeat_n(0.0, joints));
        return Ok(());
    }
    if v.len() != joints * 3 {
        return Err(parse_error(path, format!("frame {frame}, {field}"), format!("{} values, expected {} ({joints} x 3)", v.len(), joints * 3)));
    }
    for (j, t) in v.chunks_exact(3).enumerate() {
        if !t.iter().all(|x| x.is_finite()) {
            return Err(parse_error(path, format!("frame {frame}, {field}, keypoint {j}"), "not finite"));
        }
        let present = t[2] > 0.0;
        coords.extend(if present { [t[0], t[1]] } else { [0.0, 0.0] });
        conf.push(if present { t[2].min(1.0) } else { 0.0 });
    }
    Ok(())
}

/// Reads one recording directory: every frame's people, their arrays checked.
pub fn read_recording(dir: &Path) -> Result<Recording> {
    let files = walk(dir, &|p| p.file_name().is_some_and(|n| n.to_string_lossy().ends_with("_keypoints.json")))?;
    if files.is_empty() {
        return Err(parse_error(dir, "directory", "no *_keypoints.json frames (empty recording)"));
    }
    let mut frames: BTreeMap<u64, (PathBuf, Vec<FramePose>)> = BTreeMap::new();
    for f in files {
        let n = frame_number(&f)?;
        let people = std::fs::read(&f).map_err(|e| DataError::io(&f, e)).and_then(|b| parse_people(&f, &b))?;
        if let Some((other, _)) = frames.insert(n, (f.clone(), people)) {
            return Err(parse_error(&f, "file name", format!("frame {n} again (also {})", other.display())));
        }
    }
    let body_len = frames.values().flat_map(|(_, p)| p.iter()).map(|p| p.pose.len()).find(|&n| n > 0).unwrap_or(75);
    let layout = match body_len {
        75 => LayoutId::OpenPoseBody25,
        54 => LayoutId::OpenPoseCoco18,
        n => return Err(parse_error(dir, "pose_keypoints_2d", format!("{n} values: neither BODY_25 (75) nor COCO-18 (54)"))),
    };
    // Check every person's arrays once, naming the file, frame and person.
    let (mut c, mut k) = (Vec::new(), Vec::new());
    for (&t, (path, people)) in &frames {
        let t = t as usize;
        for (i, p) in people.iter().enumerate() {
            for (field, v, n) in
                [("pose_keypoints_2d", &p.pose, layout.num_joints()), ("hand_left_keypoints_2d", &p.left, 21), ("hand_right_keypoints_2d", &p.right, 21)]
            {
                c.clear();
                k.clear();
                triples(path, t, &format!("person {i}, {field}"), v, n, &mut c, &mut k)?;
            }
        }
    }
    Ok(Recording { dir: dir.to_path_buf(), name: dir.file_name().unwrap_or_default().to_string_lossy().into_owned(), frames, layout })
}

/// Clip `s`'s views: the person [`follow`]ed through its frames, body and hands, in pixels of
/// an image of `size`, or normalized by it.
pub fn clip_views(list: &Path, s: &ClipSpec, rec: &Recording, rule: PersonRule, size: (u32, u32), normalize: bool) -> Result<BTreeMap<ViewKey, Sequence>> {
    let (first, last) = rec.span();
    let at = || format!("line {}", s.line);
    if (s.start as u64) < first || s.end as u64 > last {
        return Err(parse_error(
            list,
            at(),
            format!("frames {}..={} lie outside recording {} (its files hold frames {first}..={last})", s.start, s.end, s.recording),
        ));
    }
    if rec.frames.range(s.start as u64..=s.end as u64).next().is_none() {
        return Err(parse_error(list, at(), format!("no frame file of recording {} in frames {}..={}", s.recording, s.start, s.end)));
    }
    views_of(rec, s.start as u64, s.end as u64, rule, size, normalize).map_err(|e| parse_error(list, at(), e))
}

/// The whole recording's views: its frames from its first to its last numbered file, one person
/// [`follow`]ed through all of them (chosen in the first frame with anyone in it).
pub fn whole_views(dir: &Path, rec: &Recording, rule: PersonRule, size: (u32, u32), normalize: bool) -> Result<super::clip_list::Whole> {
    let (first, last) = rec.span();
    let views = views_of(rec, first, last, rule, size, normalize).map_err(|e| parse_error(dir, "recording", e))?;
    Ok(super::clip_list::Whole { views, first: first as usize })
}

/// Frames `start..=end` (file numbers) of `rec` as views of the person followed through them;
/// an error is a message for the caller to place.
fn views_of(
    rec: &Recording,
    start: u64,
    end: u64,
    rule: PersonRule,
    size: (u32, u32),
    normalize: bool,
) -> std::result::Result<BTreeMap<ViewKey, Sequence>, String> {
    // Every frame number: its file's people, or nobody where it has no file.
    let empty: (PathBuf, Vec<FramePose>) = (PathBuf::new(), Vec::new());
    let frames: Vec<&(PathBuf, Vec<FramePose>)> = (start..=end).map(|n| rec.frames.get(&n).unwrap_or(&empty)).collect();
    let cands: Vec<Vec<Candidate>> = frames.iter().map(|(_, people)| people.iter().map(|p| Candidate { triples: &p.pose, bbox: None }).collect()).collect();
    let chosen = follow(&cands, rule, size);
    let layout = rec.layout;
    let mut parts: [(Vec<f32>, Vec<f32>); 3] = Default::default();
    let none = FramePose::default();
    for (t, ((path, people), who)) in frames.iter().zip(&chosen).enumerate() {
        let p = who.map(|i| &people[i]).unwrap_or(&none);
        let t = start as usize + t;
        let msg = |e: DataError| e.to_string();
        triples(path, t, "pose_keypoints_2d", &p.pose, layout.num_joints(), &mut parts[0].0, &mut parts[0].1).map_err(msg)?;
        triples(path, t, "hand_left_keypoints_2d", &p.left, 21, &mut parts[1].0, &mut parts[1].1).map_err(msg)?;
        triples(path, t, "hand_right_keypoints_2d", &p.right, 21, &mut parts[2].0, &mut parts[2].1).map_err(msg)?;
    }
    let space = if normalize {
        for (c, _) in parts.iter_mut() {
            for xy in c.chunks_exact_mut(2) {
                xy[0] /= size.0 as f32;
                xy[1] /= size.1 as f32;
            }
        }
        CoordSpace::ImageNormalized
    } else {
        CoordSpace::ImagePixels { width: size.0, height: size.1 }
    };
    let t = frames.len();
    let [(bc, bk), (lc, lk), (rc, rk)] = parts;
    let mk = |l, c, k| Sequence::new(l, space, t, c, k).map_err(|e| e.to_string());
    Ok(BTreeMap::from([
        (ViewKey::new(Part::Body, 2), mk(layout, bc, bk)?),
        (ViewKey::new(Part::LeftHand, 2), mk(LayoutId::MediaPipeHand21, lc, lk)?),
        (ViewKey::new(Part::RightHand, 2), mk(LayoutId::MediaPipeHand21, rc, rk)?),
    ]))
}

/// Imports `input/<recording>/*_keypoints.json` with a clip list.
pub fn import(input: &Path, opts: &OpenPoseOptions) -> Result<Parsed> {
    super::collect(&mut |s| import_into(input, opts, s))
}

/// [`import`], each clip going to `sink` as it is cut (one recording in memory at a time).
pub fn import_into(input: &Path, opts: &OpenPoseOptions, sink: &mut dyn super::ClipSink) -> Result<Parsed> {
    let specs = read_clip_list(&opts.clip_list)?;
    let class_names = classes(opts.classes.as_deref(), &opts.clip_list, &specs)?;
    let sizes = opts.image_sizes.as_deref().map(read_image_sizes).transpose()?;
    let size_of = |rec: &str| sizes.as_ref().and_then(|m| m.get(rec).copied()).unwrap_or(opts.image_size);
    let mut errors = Vec::new();
    let not_whole = stream_clips(
        &opts.clip_list,
        &specs,
        &mut errors,
        &|s| {
            let dir = input.join(&s.recording);
            let r = if dir.is_dir() {
                read_recording(&dir).map(|r| Recording { name: s.recording.clone(), ..r })
            } else {
                Err(parse_error(&dir, "directory", "recording directory not found"))
            };
            (dir, r)
        },
        &|s, rec| clip_views(&opts.clip_list, s, rec, opts.person_rule, size_of(&s.recording), sizes.is_some()),
        Some(&|rec: &Recording| whole_views(&rec.dir, rec, opts.person_rule, size_of(&rec.name), sizes.is_some())),
        sink,
    )?;
    Ok(Parsed {
        name: "openpose".into(),
        description: match not_whole.first() {
            None => "OpenPose 2D body (BODY_25 or COCO-18) and hands, per-frame JSON with a clip list; each recording also kept whole (one person followed through it), its frames no clip covers as the background".into(),
            Some(why) => format!("OpenPose 2D body (BODY_25 or COCO-18) and hands, per-frame JSON with a clip list; {} recording(s) not kept whole (one label per frame needed; {why})", not_whole.len()),
        },
        fps: 30.0,
        classes: class_names,
        clips: Vec::new(),
        split: SplitRule::PersonRandom,
        errors,
    })
}
