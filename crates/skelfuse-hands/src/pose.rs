//! MediaPipe Pose as legacy `mp.solutions.pose` runs it (model_complexity 1: the full landmark
//! model; mediapipe 0.10.21's graphs `PoseLandmarkCpu` and its subgraphs):
//!
//! - detection (only where no pose is tracked): the frame letterboxed into 224 x 224 (zero
//!   borders, values in [-1, 1]), the SSD decoded on 2254 anchors with 4 keypoints, score 0.5,
//!   weighted NMS at IoU 0.3, the best detection kept; its region centred on keypoint 0 (the
//!   hips), twice as wide as the distance to keypoint 1, rotated so that 0 -> 1 points up,
//!   scaled by 1.25;
//! - landmarks: the region warped to 256 x 256 (edge pixels replicated, values in [0, 1]); the
//!   model's pose flag at least 0.5, else no pose; 39 landmarks (33 and two auxiliary ones that
//!   give the next region), each x, y refined by the weighted mean of its heatmap around it
//!   (9 x 9 cells, where the heatmap's largest sigmoid there is at least 0.5), visibility and
//!   presence through a sigmoid, projected back through the region; 33 world landmarks rotated
//!   by the region's rotation;
//! - video mode ([`PosePipeline::track`]): the next frame's region comes from this frame's
//!   auxiliary landmarks (smoothed by a one-euro filter, always), and detection runs only where
//!   the pose was lost. With smoothing, landmarks (one-euro, min cutoff 0.05, beta 80, speed
//!   relative to the body's size), world landmarks (one-euro, min cutoff 0.1, beta 40) and
//!   visibilities (low-pass, alpha 0.1) are filtered at MediaPipe's Python timestamps (33.333 ms
//!   apart); a frame without a pose restarts the coordinate filters of the landmarks (see
//!   [`PoseTracking`] for which filters keep their state).

use crate::estimator::{load_on, RuntimeChoice};
use crate::palm::{anchors, decode, sigmoid, weighted_nms, Anchor, AnchorOptions, Letterbox, PoseDetection};
use crate::roi::{normalize_angle, Rect};
use crate::runtime::{load, Models, Plan, Runtime};
use crate::smoothing::{LandmarkSmoother, OneEuroSettings};
use crate::warp::{crop, letterbox_rect, Border};
use crate::{HandsError, Result};
use image::RgbImage;
use skelfuse_core::pose_file::{PoseRecord, POSE_LANDMARKS};
use std::f32::consts::PI;
use std::path::Path;

/// The landmark model's landmarks: the 33 of the pose and two auxiliary ones (the hips' centre
/// and a point giving the body's size and rotation).
const ALL_LANDMARKS: usize = 39;
const DETECTOR_SIDE: usize = 224;
const LANDMARK_SIDE: usize = 256;
/// The heatmap's cells per side (64 x 64 x 39, channels last).
const HEATMAP_SIDE: usize = 64;
/// MediaPipe's Python solutions stamp frame k (from 1) at k x 33333 microseconds.
const FRAME_NS: i64 = 33_333_000;
/// The pose detector's anchors ([`AnchorOptions::pose`]).
const POSE_ANCHORS: usize = 2254;

/// The two ONNX models of MediaPipe Pose (`pose_detection.onnx`, `pose_landmark_full.onnx`).
pub struct PoseModels {
    detector: Plan,
    landmark: Plan,
    /// Output positions of the landmark model: landmarks, pose flag, heatmap, world.
    outputs: [usize; 4],
    /// The inference library in use: "ort" or "tract".
    pub runtime: &'static str,
}

/// The landmark model's outputs for one region.
struct RawLandmarks {
    flag: f32,
    landmarks: Vec<f32>,
    heatmap: Vec<f32>,
    world: Vec<f32>,
}

impl PoseModels {
    /// Loads both models from `dir` on `runtime` (`sessions` ONNX Runtime sessions each, for
    /// calls from that many threads at once).
    pub fn load(dir: &Path, runtime: RuntimeChoice, sessions: usize) -> Result<Self> {
        let (mut m, name) = load_on(runtime, sessions, |rt, s| Self::load_with(dir, rt, s))?;
        m.runtime = name;
        Ok(m)
    }

    fn load_with(dir: &Path, runtime: Runtime, sessions: usize) -> Result<Self> {
        let detector = load(&dir.join("pose_detection.onnx"), [1, DETECTOR_SIDE, DETECTOR_SIDE, 3], runtime, sessions)?;
        let lm_path = dir.join("pose_landmark_full.onnx");
        let landmark = load(&lm_path, [1, LANDMARK_SIDE, LANDMARK_SIDE, 3], runtime, sessions)?;
        let out = Models::run(&landmark, &vec![0.5; LANDMARK_SIDE * LANDMARK_SIDE * 3], LANDMARK_SIDE)
            .map_err(|msg| HandsError::Model { path: lm_path.clone(), msg })?;
        // Outputs by size: landmarks 39 x 5, flag 1, heatmap 64 x 64 x 39, world 39 x 3 (the
        // segmentation mask, 256 x 256, is not used; scripts/hand-models.sh removes it).
        let find = |n: usize| out.iter().position(|t| t.len() == n);
        let sizes: Vec<usize> = out.iter().map(|t| t.len()).collect();
        let outputs = match (find(ALL_LANDMARKS * 5), find(1), find(HEATMAP_SIDE * HEATMAP_SIDE * ALL_LANDMARKS), find(ALL_LANDMARKS * 3)) {
            (Some(l), Some(f), Some(h), Some(w)) => [l, f, h, w],
            _ => return Err(HandsError::Model { path: lm_path, msg: format!("outputs of {sizes:?} values, expected 195, 1, 159744 and 117") }),
        };
        let runtime = match runtime {
            Runtime::Ort => "ort",
            Runtime::Tract => "tract",
        };
        Ok(Self { detector, landmark, outputs, runtime })
    }

    /// The detector's `[2254 x 12]` regressors and `[2254]` score logits for a 224 x 224 input.
    fn detect(&self, input: &[f32]) -> Result<(Vec<f32>, Vec<f32>)> {
        let out = Models::run(&self.detector, input, DETECTOR_SIDE).map_err(|e| HandsError::Inference(format!("pose detector: {e}")))?;
        let n = POSE_ANCHORS;
        let reg = out.iter().find(|t| t.len() == n * 12).cloned();
        let scores = out.iter().find(|t| t.len() == n).cloned();
        match (reg, scores) {
            (Some(r), Some(s)) => Ok((r, s)),
            _ => Err(HandsError::Inference("pose detector: no [1, 2254, 12] and [1, 2254, 1] outputs".into())),
        }
    }

    fn landmarks(&self, input: &[f32]) -> Result<RawLandmarks> {
        let mut out = Models::run(&self.landmark, input, LANDMARK_SIDE).map_err(|e| HandsError::Inference(format!("pose landmark model: {e}")))?;
        let [l, f, h, w] = self.outputs;
        let take = |out: &mut Vec<Vec<f32>>, i: usize| std::mem::take(&mut out[i]);
        Ok(RawLandmarks { flag: out[f][0], landmarks: take(&mut out, l), heatmap: take(&mut out, h), world: take(&mut out, w) })
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseOptions {
    /// Detection score threshold (MediaPipe's min_detection_confidence, default 0.5).
    pub min_detection: f32,
    /// Pose flag threshold of the landmark model (min_tracking_confidence, default 0.5).
    pub min_presence: f32,
    /// Filter landmarks over time in video mode (MediaPipe's smooth_landmarks, default on).
    pub smoothing: bool,
}

impl Default for PoseOptions {
    fn default() -> Self {
        Self { min_detection: 0.5, min_presence: 0.5, smoothing: true }
    }
}

/// A pose: landmarks in pixels of the frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Pose {
    /// The landmark model's pose flag.
    pub score: f32,
    /// 33 x (x, y, z, visibility, presence); z in pixels (MediaPipe's z times the frame width).
    pub landmarks: Vec<[f32; 5]>,
    /// 33 x (x, y, z) in metres.
    pub world: Vec<[f32; 3]>,
    /// The two auxiliary landmarks (x, y, z in pixels), which give the next frame's region.
    pub auxiliary: [[f32; 3]; 2],
    /// The auxiliary landmarks' visibility.
    auxiliary_visibility: [f32; 2],
    /// The region the landmarks were found in.
    pub region: Rect,
}

impl Pose {
    pub fn record(&self) -> PoseRecord {
        PoseRecord { score: self.score, landmarks: self.landmarks.clone(), world: self.world.clone() }
    }
}

/// The region MediaPipe's `AlignmentPointsRectsCalculator` gives for a centre and a scale point
/// (pixels): centred on `centre`, a square twice their distance across, rotated so that the
/// direction from `centre` to `scale` points up.
pub fn alignment_rect(centre: [f32; 2], scale: [f32; 2]) -> Rect {
    let (dx, dy) = (scale[0] - centre[0], scale[1] - centre[1]);
    let side = (dx * dx + dy * dy).sqrt() * 2.0;
    let rotation = normalize_angle(PI / 2.0 - (-dy).atan2(dx));
    Rect { cx: centre[0], cy: centre[1], w: side, h: side, rotation }
}

/// MediaPipe's `RefineLandmarksFromHeatmapCalculator` (min confidence 0.5) on `landmarks` (x, y
/// in [0, 1] of the region; stride 5) with a `side` x `side` x `n` heatmap of logits, channels
/// last: each landmark moved to the sigmoid-weighted mean cell of the KERNEL x KERNEL cells
/// around the one it lies in.
///
/// KERNEL is 9, the calculator options' default: mediapipe 0.10.21's Pose graph names 7, but its
/// binary refines over 9 x 9 cells (its landmarks equal these to 0.01 px on the parity test's
/// photos, where 7 x 7 cells are up to 4 px off).
fn refine_from_heatmap(landmarks: &mut [f32], heatmap: &[f32], side: usize, n: usize) {
    const KERNEL: i32 = 9;
    let s = side as i32;
    for (k, lm) in landmarks.chunks_exact_mut(5).enumerate().take(n) {
        // C++'s float -> int conversion: towards zero.
        let (col, row) = ((lm[0] * side as f32) as i32, (lm[1] * side as f32) as i32);
        if col < 0 || col >= s || row < 0 || row >= s {
            continue;
        }
        let off = (KERNEL - 1) / 2;
        let (c0, c1) = ((col - off).max(0), (col + off + 1).min(s));
        let (r0, r1) = ((row - off).max(0), (row + off + 1).min(s));
        let (mut sum, mut wc, mut wr, mut max) = (0f32, 0f32, 0f32, 0f32);
        for r in r0..r1 {
            for c in c0..c1 {
                let conf = sigmoid(heatmap[(r as usize * side + c as usize) * n + k]);
                sum += conf;
                max = max.max(conf);
                wc += c as f32 * conf;
                wr += r as f32 * conf;
            }
        }
        if max >= 0.5 && sum > 0.0 {
            lm[0] = wc / side as f32 / sum;
            lm[1] = wr / side as f32 / sum;
        }
    }
}

/// Video-mode state: the region for the next frame and the filters.
#[derive(Debug, Clone)]
pub struct PoseTracking {
    /// The region the next frame's landmarks are looked for in (none: detect).
    pub region: Option<Rect>,
    /// Frames seen, for the filters' timestamps.
    frames: i64,
    landmarks: LandmarkSmoother,
    world: LandmarkSmoother,
    auxiliary: LandmarkSmoother,
}

impl Default for PoseTracking {
    fn default() -> Self {
        let euro = |min_cutoff, beta| OneEuroSettings { frequency: 30.0, min_cutoff, beta, derivate_cutoff: 1.0 };
        Self {
            region: None,
            frames: 0,
            landmarks: LandmarkSmoother::new(euro(0.05, 80.0), true),
            world: LandmarkSmoother::new(euro(0.1, 40.0), false),
            auxiliary: LandmarkSmoother::new(euro(0.01, 10.0), true),
        }
    }
}

impl PoseTracking {
    /// A frame without a pose, as MediaPipe's graph sees it: the landmarks' and auxiliary
    /// landmarks' coordinate filters start again (their smoothing calculators also take the image
    /// size, so they run and reset); the visibility filters and the world landmarks' filters run
    /// on landmarks alone, so they are not called and keep their state for the next pose.
    fn lost(&mut self) {
        self.region = None;
        self.landmarks.reset_coordinates();
        self.auxiliary.reset_coordinates();
    }
}

/// The pose pipeline: models, anchors and options.
pub struct PosePipeline {
    pub models: PoseModels,
    anchors: Vec<Anchor>,
    pub options: PoseOptions,
}

impl PosePipeline {
    pub fn new(models: PoseModels, options: PoseOptions) -> Self {
        Self { models, anchors: anchors(&AnchorOptions::pose()), options }
    }

    /// The region of the best pose the detector finds in `img`, if any.
    pub fn detect(&self, img: &RgbImage) -> Result<Option<Rect>> {
        let (w, h) = (img.width() as usize, img.height() as usize);
        let mut input = crop(img, &letterbox_rect(w, h), DETECTOR_SIDE, Border::Zero);
        // [0, 1] -> [-1, 1].
        for v in &mut input {
            *v = *v * 2.0 - 1.0;
        }
        let (raw, logits) = self.models.detect(&input)?;
        let found: Vec<PoseDetection> = decode::<4>(&raw, &logits, &self.anchors, DETECTOR_SIDE as f32, self.options.min_detection);
        let Some(best) = weighted_nms(found, 0.3).into_iter().next() else { return Ok(None) };
        let d = Letterbox::new(w, h).remove_palm(&best);
        let px = |k: usize| [d.keypoints[k][0] * w as f32, d.keypoints[k][1] * h as f32];
        Ok(Some(alignment_rect(px(0), px(1)).transformed(0.0, 0.0, 1.25, 1.25, true)))
    }

    /// The pose in `region` of `img`, where the landmark model finds one (unsmoothed).
    pub fn landmarks_in(&self, img: &RgbImage, region: &Rect) -> Result<Option<Pose>> {
        let input = crop(img, region, LANDMARK_SIDE, Border::Replicate);
        let mut raw = self.models.landmarks(&input)?;
        if raw.flag < self.options.min_presence {
            return Ok(None);
        }
        let side = LANDMARK_SIDE as f32;
        for lm in raw.landmarks.chunks_exact_mut(5) {
            lm[0] /= side;
            lm[1] /= side;
            lm[2] /= side;
            lm[3] = sigmoid(lm[3]);
            lm[4] = sigmoid(lm[4]);
        }
        refine_from_heatmap(&mut raw.landmarks, &raw.heatmap, HEATMAP_SIDE, ALL_LANDMARKS);
        let project = |lm: &[f32]| -> [f32; 5] {
            let (x, y) = region.to_image(lm[0], lm[1]);
            [x, y, lm[2] * region.w, lm[3], lm[4]]
        };
        let all: Vec<[f32; 5]> = raw.landmarks.chunks_exact(5).map(project).collect();
        let (s, c) = region.rotation.sin_cos();
        let world = raw.world.chunks_exact(3).take(POSE_LANDMARKS).map(|p| [c * p[0] - s * p[1], s * p[0] + c * p[1], p[2]]).collect();
        let aux = |k: usize| [all[k][0], all[k][1], all[k][2]];
        Ok(Some(Pose {
            score: raw.flag,
            landmarks: all[..POSE_LANDMARKS].to_vec(),
            world,
            auxiliary: [aux(POSE_LANDMARKS), aux(POSE_LANDMARKS + 1)],
            auxiliary_visibility: [all[POSE_LANDMARKS][3], all[POSE_LANDMARKS + 1][3]],
            region: *region,
        }))
    }

    /// The pose in one image on its own (MediaPipe's static image mode).
    pub fn estimate(&self, img: &RgbImage) -> Result<Option<Pose>> {
        match self.detect(img)? {
            Some(r) => self.landmarks_in(img, &r),
            None => Ok(None),
        }
    }

    /// The pose in the next frame of a video (MediaPipe's video mode): looked for in the region
    /// the previous frame's auxiliary landmarks give, detected where there is none; smoothed
    /// where [`PoseOptions::smoothing`] is on. `state` carries the region and filters from
    /// frame to frame (start with `PoseTracking::default()` for each video).
    pub fn track(&self, img: &RgbImage, state: &mut PoseTracking) -> Result<Option<Pose>> {
        self.track_in(img, state, None)
    }

    /// [`Self::track`] with the frame's region given where `region` is (the one MediaPipe used
    /// there, in a parity test, so that each frame is compared from the same start), else the
    /// tracked or detected one.
    pub fn track_in(&self, img: &RgbImage, state: &mut PoseTracking, region: Option<Rect>) -> Result<Option<Pose>> {
        state.frames += 1;
        let ns = state.frames * FRAME_NS;
        let tracked = state.region.take();
        let region = match region.or(tracked) {
            Some(r) => Some(r),
            None => self.detect(img)?,
        };
        let pose = match region {
            Some(r) => self.landmarks_in(img, &r)?,
            None => None,
        };
        let Some(mut pose) = pose else {
            state.lost();
            return Ok(None);
        };
        // The body's size in pixels: the side of the unfiltered auxiliary landmarks' region.
        let [a0, a1] = pose.auxiliary;
        let scale = alignment_rect([a0[0], a0[1]], [a1[0], a1[1]]).w;
        if self.options.smoothing {
            let mut points: Vec<[f32; 3]> = pose.landmarks.iter().map(|l| [l[0], l[1], l[2]]).collect();
            let mut vis: Vec<f32> = pose.landmarks.iter().map(|l| l[3]).collect();
            state.landmarks.apply(ns, scale, &mut points, Some(&mut vis));
            for ((l, p), v) in pose.landmarks.iter_mut().zip(&points).zip(&vis) {
                *l = [p[0], p[1], p[2], *v, l[4]];
            }
            state.world.apply(ns, scale, &mut pose.world, None);
        }
        let mut aux = pose.auxiliary;
        let mut aux_vis = pose.auxiliary_visibility;
        state.auxiliary.apply(ns, scale, &mut aux, Some(&mut aux_vis));
        state.region = Some(alignment_rect([aux[0][0], aux[0][1]], [aux[1][0], aux[1][1]]).transformed(0.0, 0.0, 1.25, 1.25, true));

        Ok(Some(pose))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_upright_body_gives_an_upright_square_twice_its_half_size() {
        // Scale point straight above the hips: no rotation, side twice the distance.
        let r = alignment_rect([100.0, 200.0], [100.0, 150.0]);
        assert!((r.rotation).abs() < 1e-6 && r.w == 100.0 && r.h == 100.0 && r.cx == 100.0 && r.cy == 200.0);
        // Pointing right: a quarter turn.
        let r = alignment_rect([0.0, 0.0], [10.0, 0.0]);
        assert!((r.rotation - PI / 2.0).abs() < 1e-6);
    }

    #[test]
    fn heatmap_refinement_moves_a_landmark_to_its_heatmap_peak() {
        // A 8 x 8 x 1 heatmap with one hot cell at (col 5, row 2); landmark near it.
        let side = 8;
        let mut hm = vec![-20.0f32; side * side];
        hm[2 * side + 5] = 20.0;
        let mut lm = [4.2 / 8.0, 2.9 / 8.0, 0.0, 0.0, 0.0];
        refine_from_heatmap(&mut lm, &hm, side, 1);
        assert!((lm[0] - 5.0 / 8.0).abs() < 1e-4 && (lm[1] - 2.0 / 8.0).abs() < 1e-4, "{lm:?}");
        // Below the confidence threshold nothing moves; outside the map neither.
        let cold = vec![-20.0f32; side * side];
        let mut lm2 = [0.3, 0.3, 0.0, 0.0, 0.0];
        refine_from_heatmap(&mut lm2, &cold, side, 1);
        assert_eq!(lm2[..2], [0.3, 0.3]);
        let mut out = [1.2, 0.5, 0.0, 0.0, 0.0];
        refine_from_heatmap(&mut out, &hm, side, 1);
        assert_eq!(out[0], 1.2);
    }
}
