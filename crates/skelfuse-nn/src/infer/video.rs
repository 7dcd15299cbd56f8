//! Recognition from camera frames: the skeletons that pose or holistic estimation gives a frame
//! ([`FramePose`], the lines of `skelfuse pose` / `skelfuse holistic`) as the frame line of a
//! run's views ([`FrameLine`], what [`crate::infer::stream::Streamer`] reads), in the spaces and units
//! the run's importer produced.
//!
//! What a video can give: MediaPipe Pose's 33 body landmarks and MediaPipe's 21 landmarks per
//! hand. A run's view is served when it has one of these layouts and one of these spaces:
//!
//! | view | space of the run | from the estimate |
//! |---|---|---|
//! | `body_2d`, `*_hand_2d` | image pixels (W x H) | landmarks in pixels, rescaled from the frame's size to W x H |
//! | `body_2d`, `*_hand_2d` | normalized image coordinates | landmarks in pixels / the frame's size (MediaPipe's own) |
//! | `body_3d` | world (any unit) | world landmarks (metres, origin between the hips) |
//! | `*_hand_3d` | hand-centred (any unit) | the hands' world landmarks |
//!
//! `import pose` (pixels, world metres, hand-centred metres) and `import mediapipe-npy`
//! (normalized coordinates, the BISINDO7 layout) produce these; other views (the Azure Kinect's
//! 32 joints, camera space, OpenPose's BODY_25...) cannot be had from a video and are refused by
//! [`VideoViews::of`], naming the view. A frame without a pose gives a body with every joint
//! missing; a hand not found gives no hand, as in training.

use crate::infer::stream::FrameLine;
use crate::run::encoder::EncoderState;
use skelfuse_core::hands_file::HandSide;
use skelfuse_core::pose_file::{FramePose, POSE_LANDMARKS};
use skelfuse_core::{CoordSpace, LayoutId, Part};
use skelfuse_data::dataset::ViewKey;
use skelfuse_data::ViewInfo;
use std::collections::BTreeMap;

/// Landmarks per MediaPipe hand.
const HAND_LANDMARKS: usize = 21;

/// Which estimation a run needs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Estimation {
    /// MediaPipe Pose: the run reads the body alone.
    Pose,
    /// MediaPipe Holistic: the run reads hands too.
    Holistic,
}

/// Why a run cannot recognize from video.
#[derive(Debug, thiserror::Error)]
pub enum VideoViewsError {
    #[error("the run records no view layouts (normalization.json has no `views`); retrain it with this version")]
    NoViews,
    #[error(
        "the run's {view} view is {layout} in {space}, which a video cannot give: from frames skelfuse estimates MediaPipe Pose's 33 landmarks \
         (body_2d in pixels or normalized image coordinates, body_3d in world coordinates) and MediaPipe's 21 per hand (2D, or 3D hand-centred); \
         train on `skelfuse pose`/`holistic` output or MediaPipe keypoints (import pose, import mediapipe-npy), \
         or stream this run the skeletons of the sensor it was trained on (`skelfuse stream`)"
    )]
    Unsupported { view: String, layout: String, space: String },
}

/// How one view's coordinates come from an estimate.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Target {
    /// Pixels of a `width` x `height` image.
    Pixels { width: u32, height: u32 },
    /// Normalized image coordinates.
    Normalized,
    /// World (or hand-centred) landmarks times `per_metre`.
    Metric { per_metre: f32 },
}

/// The run's views and how each comes from a frame's estimate.
#[derive(Debug, Clone)]
pub struct VideoViews {
    body: Target,
    /// Per hand (left, right): the view's target, None where the run reads no hands.
    hands: Option<Target>,
}

fn space_name(s: &CoordSpace) -> String {
    match s {
        CoordSpace::Camera { unit } => format!("camera space ({unit:?})"),
        CoordSpace::HandCentred { unit } => format!("hand-centred space ({unit:?})"),
        CoordSpace::ImagePixels { width, height } => format!("image pixels ({width} x {height})"),
        CoordSpace::ImageNormalized => "normalized image coordinates".into(),
        CoordSpace::World { unit } => format!("world space ({unit:?})"),
    }
    .to_lowercase()
}

impl VideoViews {
    /// The targets of `enc`'s views, or which view a video cannot give.
    pub fn of(enc: &EncoderState) -> Result<Self, VideoViewsError> {
        Self::from_views(&enc.views)
    }

    /// The targets of `views` (a run's), or which view a video cannot give.
    pub fn from_views(views: &BTreeMap<ViewKey, ViewInfo>) -> Result<Self, VideoViewsError> {
        if views.is_empty() {
            return Err(VideoViewsError::NoViews);
        }
        let mut body = None;
        let mut hands: Option<Target> = None;
        for (key, info) in views {
            let unsupported =
                || VideoViewsError::Unsupported { view: key.to_string(), layout: info.layout.as_str().to_string(), space: space_name(&info.space) };
            let hand = key.part != Part::Body;
            let layout = if hand { LayoutId::MediaPipeHand21 } else { LayoutId::MediaPipePose33 };
            if info.layout != layout {
                return Err(unsupported());
            }
            let target = match (info.space, key.dims) {
                (CoordSpace::ImagePixels { width, height }, 2) => Target::Pixels { width, height },
                (CoordSpace::ImageNormalized, 2) => Target::Normalized,
                (CoordSpace::World { unit }, 3) if !hand => Target::Metric { per_metre: 1.0 / unit.to_metres() },
                (CoordSpace::HandCentred { unit }, 3) if hand => Target::Metric { per_metre: 1.0 / unit.to_metres() },
                _ => return Err(unsupported()),
            };
            if hand {
                hands = Some(target);
            } else {
                body = Some(target);
            }
        }
        let body = body.ok_or(VideoViewsError::NoViews)?;
        Ok(Self { body, hands })
    }

    /// The estimation that gives every view.
    pub fn estimation(&self) -> Estimation {
        if self.hands.is_some() {
            Estimation::Holistic
        } else {
            Estimation::Pose
        }
    }

    /// Frame `f`'s line, stamped `timestamp` (seconds). An error says what the frame lacks or
    /// holds wrong (landmark counts, non-finite values, hands where the line has none).
    pub fn line(&self, f: &FramePose, timestamp: f64) -> Result<FrameLine, String> {
        let scale = |p: &[f32], target: Target, dims: usize| -> Vec<f32> {
            match target {
                Target::Pixels { width, height } => {
                    vec![p[0] * width as f32 / f.width.max(1) as f32, p[1] * height as f32 / f.height.max(1) as f32]
                }
                Target::Normalized => vec![p[0] / f.width.max(1) as f32, p[1] / f.height.max(1) as f32],
                Target::Metric { per_metre } => p[..dims].iter().map(|v| v * per_metre).collect(),
            }
        };
        let dims = |t: Target| if matches!(t, Target::Metric { .. }) { 3 } else { 2 };
        let finite = |v: &[f32]| v.iter().all(|x| x.is_finite());
        let (body, body_conf) = match &f.pose {
            Some(p) => {
                if p.landmarks.len() != POSE_LANDMARKS || p.world.len() != POSE_LANDMARKS {
                    return Err(format!("frame {}: {} landmarks and {} world landmarks, expected {POSE_LANDMARKS}", f.frame, p.landmarks.len(), p.world.len()));
                }
                let pts: Vec<Vec<f32>> = match self.body {
                    Target::Metric { .. } => p.world.iter().map(|w| scale(w, self.body, 3)).collect(),
                    t => p.landmarks.iter().map(|l| scale(l, t, 2)).collect(),
                };
                if !pts.iter().all(|q| finite(q)) {
                    return Err(format!("frame {}: a pose landmark is not finite", f.frame));
                }
                (pts, vec![1.0; POSE_LANDMARKS])
            }
            None => (vec![vec![0.0; dims(self.body)]; POSE_LANDMARKS], vec![0.0; POSE_LANDMARKS]),
        };
        let mut line = FrameLine { timestamp, body, body_conf: Some(body_conf), ..Default::default() };
        if let Some(target) = self.hands {
            let Some(hands) = &f.hands else {
                return Err(format!(
                    "frame {}: the run reads hands and the line has none (lines of `skelfuse pose`; estimate with `skelfuse holistic`)",
                    f.frame
                ));
            };
            for side in [HandSide::Left, HandSide::Right] {
                let Some(h) = hands.iter().find(|h| h.side == side) else { continue };
                let src = if matches!(target, Target::Metric { .. }) { &h.world } else { &h.landmarks };
                if matches!(target, Target::Metric { .. }) && src.is_empty() {
                    continue;
                }
                if src.len() != HAND_LANDMARKS {
                    return Err(format!("frame {}: a {side:?} hand with {} landmarks, expected {HAND_LANDMARKS}", f.frame, src.len()));
                }
                let pts: Vec<Vec<f32>> = src.iter().map(|l| scale(l, target, 3)).collect();
                if !pts.iter().all(|q| finite(q)) {
                    return Err(format!("frame {}: a {side:?} hand landmark is not finite", f.frame));
                }
                match side {
                    HandSide::Left => line.left_hand = Some(pts),
                    HandSide::Right => line.right_hand = Some(pts),
                }
            }
        }
        Ok(line)
    }
}

/// The view keys a run reads, as `body_2d, left_hand_2d, ...` (for messages).
pub fn view_names(enc: &EncoderState) -> String {
    enc.views.keys().map(ViewKey::to_string).collect::<Vec<_>>().join(", ")
}

#[cfg(test)]
mod tests {
    use super::*;
    use skelfuse_core::hands_file::Hand;
    use skelfuse_core::pose_file::PoseRecord;
    use skelfuse_core::LengthUnit;

    fn views(v: &[(Part, usize, LayoutId, CoordSpace)]) -> Result<VideoViews, VideoViewsError> {
        VideoViews::from_views(&v.iter().map(|&(p, d, l, s)| (ViewKey::new(p, d), ViewInfo { layout: l, space: s })).collect())
    }

    fn frame(hands: Option<Vec<Hand>>) -> FramePose {
        FramePose {
            frame: "frame_000001.png".into(),
            width: 640,
            height: 480,
            pose: Some(PoseRecord {
                score: 0.9,
                landmarks: (0..33).map(|j| [10.0 * j as f32, 5.0 * j as f32, 1.0, 0.9, 0.9]).collect(),
                world: (0..33).map(|j| [0.01 * j as f32, -0.02 * j as f32, 0.5]).collect(),
            }),
            hands,
            world_frame: None,
        }
    }

    #[test]
    fn pixels_normalized_and_world_views_are_filled_in_the_runs_units() {
        let v = views(&[(Part::Body, 2, LayoutId::MediaPipePose33, CoordSpace::ImagePixels { width: 320, height: 960 })]).unwrap();
        assert_eq!(v.estimation(), Estimation::Pose);
        let l = v.line(&frame(None), 0.5).unwrap();
        // Landmark 4 at (40, 20) px of a 640 x 480 frame: (20, 40) px of a 320 x 960 one.
        assert_eq!(l.body[4], vec![20.0, 40.0]);
        assert_eq!(l.body_conf.as_deref(), Some(&[1.0; 33][..]));

        let l = views(&[(Part::Body, 2, LayoutId::MediaPipePose33, CoordSpace::ImageNormalized)]).unwrap().line(&frame(None), 0.5).unwrap();
        assert_eq!(l.body[4], vec![40.0 / 640.0, 20.0 / 480.0]);

        let l = views(&[(Part::Body, 3, LayoutId::MediaPipePose33, CoordSpace::World { unit: LengthUnit::Mm })]).unwrap().line(&frame(None), 0.5).unwrap();
        assert!((l.body[10][0] - 100.0).abs() < 1e-4 && (l.body[10][1] + 200.0).abs() < 1e-4 && (l.body[10][2] - 500.0).abs() < 1e-3);
    }

    #[test]
    fn hands_come_from_holistic_lines_and_a_lost_pose_is_a_missing_body() {
        let v = views(&[
            (Part::Body, 3, LayoutId::MediaPipePose33, CoordSpace::World { unit: LengthUnit::M }),
            (Part::LeftHand, 2, LayoutId::MediaPipeHand21, CoordSpace::ImageNormalized),
            (Part::RightHand, 2, LayoutId::MediaPipeHand21, CoordSpace::ImageNormalized),
        ])
        .unwrap();
        assert_eq!(v.estimation(), Estimation::Holistic);
        let hand = Hand { side: HandSide::Right, score: 0.9, landmarks: vec![[64.0, 48.0, 0.0]; 21], world: vec![], filled: false };
        let l = v.line(&frame(Some(vec![hand])), 1.0).unwrap();
        assert!(l.left_hand.is_none());
        assert_eq!(l.right_hand.as_ref().unwrap()[0], vec![0.1, 0.1]);
        let err = v.line(&frame(None), 1.0).unwrap_err();
        assert!(err.contains("holistic"), "{err}");
        let mut lost = frame(Some(vec![]));
        lost.pose = None;
        let l = v.line(&lost, 1.0).unwrap();
        assert_eq!(l.body.len(), 33);
        assert!(l.body_conf.unwrap().iter().all(|&c| c == 0.0));
    }

    #[test]
    fn a_run_on_kinect_joints_is_refused_naming_the_view() {
        let err = views(&[(Part::Body, 3, LayoutId::AzureKinect32, CoordSpace::Camera { unit: LengthUnit::Mm })]).unwrap_err().to_string();
        assert!(err.contains("body_3d") && err.contains("azure_kinect_32") && err.contains("camera space"), "{err}");
    }
}
