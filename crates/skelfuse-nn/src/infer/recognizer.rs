//! Recognition of a recording's frames as they come: each frame's pose or holistic estimate
//! ([`FramePose`], what `skelfuse pose` / `holistic` write) becomes the frame of the run's
//! views, windows of `window` frames every `stride` are cut ([`Windows`]) and each is classified
//! by the run's model ([`Recognizer`]); the result is one [`WindowResult`] per window, what
//! `skelfuse recognize` prints and the Python package's `Recognizer` returns.
//!
//! [`Windows`] and [`classify`] are apart so that the cutting can run beside the estimation and
//! the model on another thread; [`Recognizer::push`] does both.

use crate::error::{NnError, Result};
use crate::infer::classifier::{Classifier, ModelRuntime};
use crate::infer::stream::{Streamer, Window};
use crate::infer::video::VideoViews;
use crate::run::config::DeviceChoice;
use crate::run::encoder::EncoderState;
use skelfuse_core::pose_file::FramePose;
use std::collections::VecDeque;
use std::path::Path;

/// Frames to due windows: the run's views, the streamer and the frames' names.
pub struct Windows {
    streamer: Streamer,
    views: VideoViews,
    window: usize,
    fps: f64,
    names: VecDeque<String>,
}

/// A window due for classification: its first and last frames' positions and names.
pub struct Due {
    pub first: usize,
    pub last: usize,
    pub names: [String; 2],
    pub window: Window,
}

impl Windows {
    /// Windows of `window` frames every `stride` of the views `enc` reads, the frames `1 / fps`
    /// seconds apart.
    pub fn new(enc: &EncoderState, window: usize, stride: usize, fps: f64) -> Result<Self> {
        if !(fps.is_finite() && fps > 0.0) {
            return Err(NnError::Config(format!("frame rate {fps}: a positive number of frames a second")));
        }
        let views = VideoViews::of(enc).map_err(|e| NnError::Config(e.to_string()))?;
        let streamer = Streamer::new(enc.clone(), window, stride)?;
        Ok(Self { streamer, views, window, fps, names: VecDeque::new() })
    }

    /// Which estimation gives the run's views (pose, or holistic where it reads hands).
    pub fn views(&self) -> &VideoViews {
        &self.views
    }

    /// Frame `t` (0-based, in order); the window it completes, if one is due.
    pub fn push(&mut self, t: usize, f: &FramePose) -> Result<Option<Due>> {
        let at = |e: String| NnError::Config(format!("frame {} ({}): {e}", t + 1, f.frame));
        let line = self.views.line(f, t as f64 / self.fps).map_err(at)?;
        self.names.push_back(f.frame.clone());
        if self.names.len() > self.window {
            self.names.pop_front();
        }
        let Some(window) = self.streamer.push_line(line).map_err(|e| at(e.to_string()))? else { return Ok(None) };
        let names = [self.names.front().cloned().unwrap_or_default(), self.names.back().cloned().unwrap_or_default()];
        Ok(Some(Due { first: t + 1 - self.names.len(), last: t, names, window }))
    }
}

/// One classified window.
#[derive(Debug, Clone, PartialEq)]
pub struct WindowResult {
    /// 0-based positions of its first and last frames.
    pub first_frame: usize,
    pub last_frame: usize,
    /// The names of its first and last frames.
    pub frames: [String; 2],
    /// Its first and last frames' times in seconds.
    pub time: [f64; 2],
    /// The class probabilities, in the run's class order.
    pub probabilities: Vec<f32>,
}

impl WindowResult {
    /// The `top` most probable of `classes` (at least one).
    pub fn top(&self, classes: &[String], top: usize) -> Vec<(String, f32)> {
        crate::infer::classifier::top_of(&self.probabilities, classes, top)
    }

    /// The window line: `{"first_frame", "last_frame", "frames", "time", "top": [{"class",
    /// "probability"}]}`.
    pub fn to_json(&self, classes: &[String], top: usize) -> serde_json::Value {
        serde_json::json!({
            "first_frame": self.first_frame,
            "last_frame": self.last_frame,
            "frames": self.frames,
            "time": self.time,
            "top": self.top(classes, top).iter().map(|(c, p)| serde_json::json!({"class": c, "probability": p})).collect::<Vec<_>>(),
        })
    }
}

/// A run's model on due windows; with [`Windows`] beside it, frames to classified windows.
pub struct Recognizer {
    enc: EncoderState,
    model: Classifier,
    windows: Windows,
    frames: usize,
}

impl Recognizer {
    /// The run in `run` on `runtime` (libtorch on the CPU; ONNX Runtime on `threads` threads,
    /// None: its default), windows as [`Windows::new`].
    pub fn load(run: &Path, runtime: ModelRuntime, threads: Option<usize>, window: usize, stride: usize, fps: f64) -> Result<Self> {
        let (enc, model) = Classifier::load(run, runtime, DeviceChoice::Cpu, threads)?;
        Self::new(enc, model, window, stride, fps)
    }

    pub fn new(enc: EncoderState, model: Classifier, window: usize, stride: usize, fps: f64) -> Result<Self> {
        let windows = Windows::new(&enc, window, stride, fps)?;
        Ok(Self { enc, model, windows, frames: 0 })
    }

    pub fn encoder(&self) -> &EncoderState {
        &self.enc
    }

    pub fn classifier(&self) -> &Classifier {
        &self.model
    }

    /// The run's views and the estimation that gives them.
    pub fn views(&self) -> &VideoViews {
        self.windows.views()
    }

    /// The frames pushed so far.
    pub fn frames(&self) -> usize {
        self.frames
    }

    /// The next frame; the window it completes, classified, if one is due.
    pub fn push(&mut self, f: &FramePose) -> Result<Option<WindowResult>> {
        let due = self.windows.push(self.frames, f)?;
        self.frames += 1;
        due.map(|d| self.classify(d)).transpose()
    }

    /// A due window's class probabilities.
    pub fn classify(&self, d: Due) -> Result<WindowResult> {
        classify(&self.enc, &self.model, d)
    }
}

/// A due window encoded by `enc` and classified by `model`.
pub fn classify(enc: &EncoderState, model: &Classifier, d: Due) -> Result<WindowResult> {
    let probabilities = model.probabilities_of(&enc.encode(&d.window.clip)?)?;
    Ok(WindowResult { first_frame: d.first, last_frame: d.last, frames: d.names, time: [d.window.first_timestamp, d.window.last_timestamp], probabilities })
}
