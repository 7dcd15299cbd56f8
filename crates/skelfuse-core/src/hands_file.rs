//! The hands JSON-lines format: one object per frame, written by hand estimation
//! (`skelfuse hands`) and read by the importers' hand attachment. One definition for both.
//!
//! ```text
//! {"frame": NAME, "number": N, "width": W, "height": H, "world_frame": "hand"|"body",
//!  "hands": [{"side": "left"|"right", "score": P, "landmarks": [[x, y, z] x 21],
//!             "world": [[x, y, z] x 21], "filled": BOOL}]}
//! ```

use serde::{Deserialize, Serialize};
use std::path::Path;

/// The frame numbers in the names of frame files (listed in name order): the last run of
/// digits in each file stem (`frame_000300.png` 300, `cam2_0300.jpg` 300,
/// `video_000000000300_rendered.png` 300), where every name has one and they increase; else
/// `None` (the files are numbered by position).
pub fn numbers_in_names<P: AsRef<Path>>(files: &[P]) -> Option<Vec<u64>> {
    let mut out: Vec<u64> = Vec::with_capacity(files.len());
    for f in files {
        let stem = f.as_ref().file_stem()?.to_string_lossy().into_owned();
        let end = stem.rfind(|c: char| c.is_ascii_digit())? + 1;
        let start = stem[..end].rfind(|c: char| !c.is_ascii_digit()).map_or(0, |i| i + 1);
        let n: u64 = stem[start..end].parse().ok()?;
        if out.last().is_some_and(|&last| n <= last) {
            return None;
        }
        out.push(n);
    }
    Some(out)
}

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
    /// The frame's number as its recording's tools number it: a video's frame index from 0,
    /// the number in a frame file's name ([`numbers_in_names`]), else the file's position.
    /// Importers attach hands by it (by line position in files without it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub number: Option<u64>,
    /// Frame size in pixels (0 where unknown).
    #[serde(default)]
    pub width: u32,
    #[serde(default)]
    pub height: u32,
    #[serde(default)]
    pub world_frame: WorldFrame,
    pub hands: Vec<Hand>,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frame_numbers_come_from_the_last_digits_of_the_names() {
        assert_eq!(numbers_in_names(&["a/frame_000300.png", "a/frame_000302.png"]), Some(vec![300, 302]));
        assert_eq!(numbers_in_names(&["cam2_0007.jpg", "cam2_0010.jpg"]), Some(vec![7, 10]));
        assert_eq!(numbers_in_names(&["video_000000000300_rendered.png"]), Some(vec![300]));
        // A name without a number, or numbers that do not increase in name order: positions.
        assert_eq!(numbers_in_names(&["frame_1.png", "last.png"]), None);
        assert_eq!(numbers_in_names(&["b_9.png", "c_2.png"]), None);
        assert_eq!(numbers_in_names(&["x_5.png", "y_5.png"]), None);
    }
}
