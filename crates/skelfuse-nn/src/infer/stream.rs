//! Live skeleton streams: frames as JSON lines, a ring buffer of the last N frames, and
//! windows encoded exactly as at training time.
//!
//! A frame line:
//! ```text
//! {"timestamp": 12.033,
//!  "body": [[x, y, z], ...],            joints of the run's body layout, in its units
//!  "body_conf": [c, ...],               optional, default 1 (0 = missing joint)
//!  "left_hand": [[x, y, z], ...] | null, optional; null or absent = hand not seen
//!  "left_hand_conf": [...],             optional
//!  "right_hand": ..., "right_hand_conf": ...}
//! ```
//! in the views the run was trained on (`normalization.json` lists them; `skelfuse replay`
//! writes this format). Once `window` frames are buffered, and from then on every `stride`
//! accepted frames, the last `window` frames become a clip (the windows of a stream start at
//! its frames 0, `stride`, 2 `stride`, ..., as offline sliding windows do): hands go through the same placement as training
//! ([`skelfuse_data::dataset::assemble`]) and missing frames are filled by the encoder as in
//! training.
//!
//! A line that does not parse, has a wrong joint count or dims, holds NaN or infinity, or has
//! a timestamp not after the previous one is rejected with a message and changes nothing.

use crate::run::encoder::EncoderState;
use serde::Deserialize;
use skelfuse_core::{Clip, Part, Sequence};
use skelfuse_data::dataset::{assemble, ViewKey};
use std::collections::VecDeque;

/// Why a stream could not start, or why a frame line was rejected (the stream goes on).
#[derive(Debug, thiserror::Error)]
pub enum StreamError {
    #[error("the window and the stride must be at least 1 frame")]
    ZeroWindow,
    #[error("the run records no view layouts (normalization.json has no `views`); retrain it with this version")]
    NoViews,
    /// A rejected frame line: what is wrong with it.
    #[error("{0}")]
    Frame(String),
}

/// A frame line, parsed: per part, joints x coordinates in the run's view and optional
/// confidences (None: 1 for every joint); a hand of None was not seen.
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FrameLine {
    pub timestamp: f64,
    pub body: Vec<Vec<f32>>,
    #[serde(default)]
    pub body_conf: Option<Vec<f32>>,
    #[serde(default)]
    pub left_hand: Option<Vec<Vec<f32>>>,
    #[serde(default)]
    pub left_hand_conf: Option<Vec<f32>>,
    #[serde(default)]
    pub right_hand: Option<Vec<Vec<f32>>>,
    #[serde(default)]
    pub right_hand_conf: Option<Vec<f32>>,
}

/// One accepted frame: per part, flat coordinates and confidences (None: the part is not in
/// the run's views).
#[derive(Debug, Clone)]
struct Frame {
    timestamp: f64,
    parts: [Option<(Vec<f32>, Vec<f32>)>; 3],
}

/// A window due for prediction.
#[derive(Debug, Clone)]
pub struct Window {
    pub first_timestamp: f64,
    pub last_timestamp: f64,
    /// The window's last frame: its 0-based number among the frames the streamer accepted.
    pub last_frame: usize,
    pub clip: Clip,
}

/// The ring buffer and window schedule of one stream.
#[derive(Debug)]
pub struct Streamer {
    enc: EncoderState,
    window: usize,
    stride: usize,
    ring: VecDeque<Frame>,
    last_timestamp: Option<f64>,
    /// Frames accepted since the last window; it starts at `stride`, so that the first window
    /// comes as soon as `window` frames are buffered.
    since_window: usize,
    /// Frames accepted so far.
    frames: usize,
}

const PARTS: [Part; 3] = [Part::Body, Part::LeftHand, Part::RightHand];

impl Streamer {
    pub fn new(enc: EncoderState, window: usize, stride: usize) -> Result<Self, StreamError> {
        if window == 0 || stride == 0 {
            return Err(StreamError::ZeroWindow);
        }
        if !enc.views.keys().any(|k| k.part == Part::Body) {
            return Err(StreamError::NoViews);
        }
        Ok(Self { enc, window, stride, ring: VecDeque::with_capacity(window), last_timestamp: None, since_window: stride, frames: 0 })
    }

    fn view(&self, part: Part) -> Option<(ViewKey, skelfuse_data::ViewInfo)> {
        self.enc.views.iter().find(|(k, _)| k.part == part).map(|(k, v)| (*k, *v))
    }

    /// One part's coordinates and confidences, flattened (None where the run has no view of it).
    #[allow(clippy::type_complexity)]
    fn part(&self, part: Part, coords: Option<&Vec<Vec<f32>>>, conf: Option<&Vec<f32>>) -> Result<Option<(Vec<f32>, Vec<f32>)>, String> {
        let Some((key, info)) = self.view(part) else { return Ok(None) };
        let (j, d) = (info.layout.num_joints(), key.dims);
        let name = part.as_str();
        let Some(coords) = coords else {
            if part == Part::Body {
                return Err("no body".into());
            }
            return Ok(Some((vec![0.0; j * d], vec![0.0; j])));
        };
        if coords.len() != j {
            return Err(format!("{name}: {} joints, the run's {} layout has {j}", coords.len(), info.layout));
        }
        let mut flat = Vec::with_capacity(j * d);
        for (n, p) in coords.iter().enumerate() {
            if p.len() != d {
                return Err(format!("{name} joint {n}: {} values, expected {d}", p.len()));
            }
            if let Some(v) = p.iter().find(|v| !v.is_finite()) {
                return Err(format!("{name} joint {n}: {v} is not finite"));
            }
            flat.extend_from_slice(p);
        }
        let conf = match conf {
            Some(c) if c.len() != j => return Err(format!("{name}_conf: {} values for {j} joints", c.len())),
            Some(c) => {
                if let Some(v) = c.iter().find(|v| !(v.is_finite() && (0.0..=1.0).contains(*v))) {
                    return Err(format!("{name}_conf: {v} is not in [0, 1]"));
                }
                c.clone()
            }
            None => vec![1.0; j],
        };
        Ok(Some((flat, conf)))
    }

    /// Takes one JSON line; returns a window when one is due.
    pub fn push(&mut self, line: &str) -> Result<Option<Window>, StreamError> {
        self.push_frame(line).map_err(StreamError::Frame)
    }

    /// Takes one frame already parsed (the same checks as [`Self::push`]).
    pub fn push_line(&mut self, frame: FrameLine) -> Result<Option<Window>, StreamError> {
        self.push_parsed(frame).map_err(StreamError::Frame)
    }

    fn push_frame(&mut self, line: &str) -> Result<Option<Window>, String> {
        let f: FrameLine = serde_json::from_str(line).map_err(|e| format!("malformed frame: {e}"))?;
        self.push_parsed(f)
    }

    fn push_parsed(&mut self, f: FrameLine) -> Result<Option<Window>, String> {
        if !f.timestamp.is_finite() {
            return Err(format!("timestamp {} is not finite", f.timestamp));
        }
        if let Some(last) = self.last_timestamp {
            if f.timestamp <= last {
                return Err(format!("timestamp {} is not after the previous {last}", f.timestamp));
            }
        }
        let parts = [
            self.part(Part::Body, Some(&f.body), f.body_conf.as_ref())?,
            self.part(Part::LeftHand, f.left_hand.as_ref(), f.left_hand_conf.as_ref())?,
            self.part(Part::RightHand, f.right_hand.as_ref(), f.right_hand_conf.as_ref())?,
        ];
        self.last_timestamp = Some(f.timestamp);
        if self.ring.len() == self.window {
            self.ring.pop_front();
        }
        self.ring.push_back(Frame { timestamp: f.timestamp, parts });
        self.frames += 1;
        self.since_window += 1;
        if self.ring.len() < self.window || self.since_window < self.stride {
            return Ok(None);
        }
        self.since_window = 0;
        self.current().map(Some)
    }

    /// The buffered frames as a clip under the run's selection.
    fn current(&self) -> Result<Window, String> {
        let t = self.ring.len();
        let mut seqs: [Option<Sequence>; 3] = [None, None, None];
        for (k, part) in PARTS.iter().enumerate() {
            let Some((_, info)) = self.view(*part) else { continue };
            let mut c = Vec::new();
            let mut w = Vec::new();
            for fr in &self.ring {
                let (pc, pw) = fr.parts[k].as_ref().expect("parts follow the views");
                c.extend_from_slice(pc);
                w.extend_from_slice(pw);
            }
            seqs[k] = Some(Sequence::new(info.layout, info.space, t, c, w).map_err(|e| e.to_string())?);
        }
        let [body, left, right] = seqs;
        let clip = Clip {
            id: "stream".into(),
            label: 0,
            person: String::new(),
            source: "stream".into(),
            body: body.expect("a body view"),
            left_hand: left,
            right_hand: right,
        };
        let clip = assemble(clip, self.enc.selection).map_err(|e| e.to_string())?;
        Ok(Window {
            first_timestamp: self.ring.front().map(|f| f.timestamp).unwrap_or(0.0),
            last_timestamp: self.ring.back().map(|f| f.timestamp).unwrap_or(0.0),
            last_frame: self.frames - 1,
            clip,
        })
    }

    /// Frames accepted so far (a rejected line is not one).
    pub fn frames(&self) -> usize {
        self.frames
    }

    pub fn encoder(&self) -> &EncoderState {
        &self.enc
    }
}

/// One frame of a stored clip as a JSON line (the format [`Streamer::push`] reads), with the
/// views of `keys`.
pub fn frame_line(views: &[(ViewKey, &Sequence)], t: usize, timestamp: f64) -> String {
    let mut obj = serde_json::Map::new();
    obj.insert("timestamp".into(), serde_json::json!(timestamp));
    for (key, seq) in views {
        let name = key.part.as_str();
        let present = (0..seq.joints()).any(|j| seq.is_present(t, j));
        if key.part != Part::Body && !present {
            obj.insert(name.into(), serde_json::Value::Null);
            continue;
        }
        let coords: Vec<&[f32]> = (0..seq.joints()).map(|j| seq.joint(t, j)).collect();
        let conf = &seq.conf()[t * seq.joints()..(t + 1) * seq.joints()];
        obj.insert(name.into(), serde_json::json!(coords));
        obj.insert(format!("{name}_conf"), serde_json::json!(conf));
    }
    serde_json::Value::Object(obj).to_string()
}
