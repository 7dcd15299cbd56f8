//! The hands JSON-lines format: one object per frame, written by hand estimation
//! (`skelfuse hands`) and read by the importers' hand attachment. One definition for both.
//!
//! ```text
//! {"frame": NAME, "width": W, "height": H, "world_frame": "hand"|"body",
//!  "hands": [{"side": "left"|"right", "score": P, "landmarks": [[x, y, z] x 21],
//!             "world": [[x, y, z] x 21], "filled": BOOL}]}
//! ```

use serde::{Deserialize, Serialize};

/// Which of the person's hands (anatomical side).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, PartialOrd, Ord)]
#[serde(rename_all = "lowercase")]
pub enum HandSide {
    Left,
    Right,
}

/// The frame of a line's world landmarks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum WorldFrame {
    /// MediaPipe's hand-centred world landmarks (metres, origin near the hand's centre).
    #[default]
    Hand,
    /// Moved into the 3D body's frame (metres; the hand's wrist on the body's wrist).
    Body,
}

/// One hand of one frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Hand {
    pub side: HandSide,
    /// Detection score: the landmark model's hand presence (0-1).
    pub score: f32,
    /// 21 x (x, y, z): x, y in pixels of the input frame, z as MediaPipe scales it (in pixels,
    /// relative to the wrist's depth).
    pub landmarks: Vec<[f32; 3]>,
    /// 21 x (x, y, z) in metres, in the line's [`WorldFrame`]; empty where not estimated.
    #[serde(default)]
    pub world: Vec<[f32; 3]>,
    /// Copied from an earlier frame because no hand was found for this side here.
    #[serde(default)]
    pub filled: bool,
}

/// A frame: one JSON line.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FrameHands {
    /// The frame's file name (or `frame_000123.png` for video frames).
    pub frame: String,
    /// Frame size in pixels (0 where unknown).
    #[serde(default)]
    pub width: u32,
    #[serde(default)]
    pub height: u32,
    #[serde(default)]
    pub world_frame: WorldFrame,
    pub hands: Vec<Hand>,
}
