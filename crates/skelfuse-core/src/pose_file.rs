//! The pose JSON-lines format: one object per frame, written by pose and holistic estimation
//! (`skelfuse pose`, `skelfuse holistic`). One definition for the writer and the readers.
//!
//! ```text
//! {"frame": NAME, "width": W, "height": H,
//!  "pose": null | {"score": P, "landmarks": [[x, y, z, visibility, presence] x 33],
//!                  "world": [[x, y, z] x 33]},
//!  "hands": [...]}            (holistic only: the hands in the form of the hands format)
//! ```
//!
//! Landmarks are MediaPipe Pose's 33 (BlazePose topology: 0 nose, 11/12 shoulders, 15/16 wrists,
//! 23/24 hips, ...): x, y in pixels of the frame, z in pixels too (MediaPipe's depth, scaled like
//! x, relative to the hips' depth), visibility and presence in [0, 1]. World landmarks are in
//! metres, origin between the hips, y down.

use crate::hands_file::{Hand, WorldFrame};
use serde::{Deserialize, Serialize};

/// MediaPipe Pose's landmark count.
pub const POSE_LANDMARKS: usize = 33;

/// The pose of one frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PoseRecord {
    /// The landmark model's pose presence (0-1).
    pub score: f32,
    /// 33 x (x px, y px, z px, visibility, presence).
    pub landmarks: Vec<[f32; 5]>,
    /// 33 x (x, y, z) in metres.
    pub world: Vec<[f32; 3]>,
}

/// A frame: one JSON line.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FramePose {
    /// The frame's file name (or `frame_000123.png` for video frames).
    pub frame: String,
    pub width: u32,
    pub height: u32,
    /// None where no person was found.
    pub pose: Option<PoseRecord>,
    /// Holistic's hands (the person's own sides), absent in pose-only lines.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub hands: Option<Vec<Hand>>,
    /// The frame of the hands' world landmarks (holistic only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub world_frame: Option<WorldFrame>,
}
