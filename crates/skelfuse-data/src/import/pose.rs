//! The output of `skelfuse pose` and `skelfuse holistic`: one `<recording>.jsonl` per recording
//! (the lines of `skelfuse_core::pose_file`, one per frame), cut into clips by per-frame labels
//! or a segments list ([`super::labelled`]; frames are the lines' positions, 0-based).
//!
//! Views: `body_2d` (MediaPipe Pose's 33 landmarks in pixels of the frames), `body_3d` (its 33
//! world landmarks, metres, origin between the hips); from holistic lines also `left_hand_2d`,
//! `right_hand_2d` (21 landmarks in pixels) and `left_hand_3d`, `right_hand_3d` (world
//! landmarks, metres, hand-centred). A frame without a pose (or hand) has that view's joints
//! missing. Every frame of a recording must have the same size.

use super::labelled::{import_labelled, Labelling};
use super::{parse_error, ClipSink, Parsed, SplitRule};
use crate::dataset::ViewKey;
use crate::error::{DataError, Result};
use skelfuse_core::hands_file::{HandSide, WorldFrame};
use skelfuse_core::pose_file::{FramePose, POSE_LANDMARKS};
use skelfuse_core::{CoordSpace, LayoutId, LengthUnit, Part, Sequence};
use std::collections::BTreeMap;
use std::path::Path;

#[derive(Debug, Clone)]
pub struct PoseFileOptions {
    pub labelling: Labelling,
    pub fps: f32,
}

/// One view being filled frame by frame: coordinates and confidences.
#[derive(Default)]
struct Track {
    coords: Vec<f32>,
    conf: Vec<f32>,
}

impl Track {
    fn push(&mut self, points: Option<&[[f32; 3]]>, joints: usize, dims: usize) {
        match points {
            Some(p) => {
                for q in p {
                    self.coords.extend_from_slice(&q[..dims]);
                }
                self.conf.extend(std::iter::repeat_n(1.0, joints));
            }
            None => {
                self.coords.extend(std::iter::repeat_n(0.0, joints * dims));
                self.conf.extend(std::iter::repeat_n(0.0, joints));
            }
        }
    }
}

/// The views of one recording's lines (`text`, from `path`).
pub fn parse_recording(path: &Path, text: &str) -> Result<BTreeMap<ViewKey, Sequence>> {
    let mut frames: Vec<FramePose> = Vec::new();
    for (k, line) in text.lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let f: FramePose = serde_json::from_str(line).map_err(|e| parse_error(path, format!("line {}", k + 1), e))?;
        let at = |msg: String| parse_error(path, format!("line {} (frame {})", k + 1, f.frame), msg);
        if let Some(first) = frames.first() {
            if (f.width, f.height) != (first.width, first.height) {
                return Err(at(format!("frame size {}x{}, the recording's first frame {}x{}", f.width, f.height, first.width, first.height)));
            }
        }
        if let Some(p) = &f.pose {
            if p.landmarks.len() != POSE_LANDMARKS || p.world.len() != POSE_LANDMARKS {
                return Err(at(format!("{} landmarks and {} world landmarks, expected {POSE_LANDMARKS} each", p.landmarks.len(), p.world.len())));
            }
            let finite = p.landmarks.iter().flatten().chain(p.world.iter().flatten()).all(|v| v.is_finite());
            if !finite {
                return Err(at("a landmark coordinate is not finite".into()));
            }
        }
        for h in f.hands.iter().flatten() {
            if h.landmarks.len() != 21 || !(h.world.is_empty() || h.world.len() == 21) {
                return Err(at(format!("a {:?} hand with {} landmarks and {} world landmarks, expected 21", h.side, h.landmarks.len(), h.world.len())));
            }
            if !h.landmarks.iter().flatten().chain(h.world.iter().flatten()).all(|v| v.is_finite()) {
                return Err(at(format!("a {:?} hand coordinate is not finite", h.side)));
            }
        }
        if f.world_frame == Some(WorldFrame::Body) {
            return Err(at("hands in the body's frame (\"world_frame\": \"body\") are not read; estimate them hand-centred".into()));
        }
        frames.push(f);
    }
    let Some(first) = frames.first() else { return Err(parse_error(path, "file", "no frames")) };
    let (width, height) = (first.width, first.height);
    let holistic = frames.iter().any(|f| f.hands.is_some());
    let (mut b2, mut b3) = (Track::default(), Track::default());
    let mut hands: BTreeMap<(HandSide, usize), Track> = BTreeMap::new();
    for f in &frames {
        let lm: Option<Vec<[f32; 3]>> = f.pose.as_ref().map(|p| p.landmarks.iter().map(|l| [l[0], l[1], l[2]]).collect());
        b2.push(lm.as_deref(), POSE_LANDMARKS, 2);
        b3.push(f.pose.as_ref().map(|p| p.world.as_slice()), POSE_LANDMARKS, 3);
        if holistic {
            for side in [HandSide::Left, HandSide::Right] {
                let h = f.hands.iter().flatten().find(|h| h.side == side);
                hands.entry((side, 2)).or_default().push(h.map(|h| h.landmarks.as_slice()), 21, 2);
                hands.entry((side, 3)).or_default().push(h.filter(|h| !h.world.is_empty()).map(|h| h.world.as_slice()), 21, 3);
            }
        }
    }
    let t = frames.len();
    let px = CoordSpace::ImagePixels { width, height };
    let mk = |layout, space, tr: Track| Sequence::new(layout, space, t, tr.coords, tr.conf).map_err(|e| parse_error(path, "data", e));
    let mut views = BTreeMap::from([
        (ViewKey::new(Part::Body, 2), mk(LayoutId::MediaPipePose33, px, b2)?),
        (ViewKey::new(Part::Body, 3), mk(LayoutId::MediaPipePose33, CoordSpace::World { unit: LengthUnit::M }, b3)?),
    ]);
    for ((side, dims), tr) in hands {
        let part = match side {
            HandSide::Left => Part::LeftHand,
            HandSide::Right => Part::RightHand,
        };
        let space = if dims == 2 { px } else { CoordSpace::HandCentred { unit: LengthUnit::M } };
        views.insert(ViewKey::new(part, dims), mk(LayoutId::MediaPipeHand21, space, tr)?);
    }
    Ok(views)
}

/// Imports every `<recording>.jsonl` under `input`, streaming each clip to `sink`.
pub fn import_into(input: &Path, opts: &PoseFileOptions, sink: &mut dyn ClipSink) -> Result<Parsed> {
    let mut read = |path: &Path| -> Result<BTreeMap<ViewKey, Sequence>> {
        let text = std::fs::read_to_string(path).map_err(|e| DataError::io(path, e))?;
        parse_recording(path, &text)
    };
    let done = import_labelled(input, &opts.labelling, &["jsonl"], &mut read, sink)?;
    Ok(Parsed {
        name: input.file_name().and_then(|n| n.to_str()).unwrap_or("pose").to_string(),
        description: format!("MediaPipe Pose / Holistic estimates (skelfuse pose or holistic), {}", done.note),
        fps: opts.fps,
        classes: done.classes,
        clips: Vec::new(),
        split: SplitRule::PersonRandom,
        errors: done.errors,
    })
}

/// [`import_into`], collecting the clips in memory.
pub fn import(input: &Path, opts: &PoseFileOptions) -> Result<Parsed> {
    super::collect(&mut |s| import_into(input, opts, s))
}
