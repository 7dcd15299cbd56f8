//! Windows cut from a dataset's continuous recordings: what a model that labels a stream is
//! trained on. [`Dataset::windows`] makes a dataset whose clips are the windows (read from the
//! recordings' shards on demand, nothing copied), whose classes are the dataset's and its
//! background class last, and whose splits are the recordings' splits; training, evaluation
//! and reports then work on it as on any dataset.

use crate::dataset::{ClipInfo, Dataset, Store};
use crate::error::{DataError, Result};
use serde::{Deserialize, Serialize};
use std::sync::Arc;

/// Which frame's label a window takes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum WindowLabel {
    /// The window's last frame: what an online (causal) model must say at that frame.
    #[default]
    Last,
    /// The window's centre frame (offline labelling).
    Centre,
}

impl WindowLabel {
    /// The frame (within the recording) whose label a window `start..start + length` takes.
    pub fn frame(self, start: usize, length: usize) -> usize {
        match self {
            WindowLabel::Last => start + length - 1,
            WindowLabel::Centre => start + length / 2,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            WindowLabel::Last => "last",
            WindowLabel::Centre => "centre",
        }
    }
}

/// How windows are cut: `length` frames every `stride` frames, labelled by `label`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WindowSpec {
    pub length: usize,
    pub stride: usize,
    #[serde(default)]
    pub label: WindowLabel,
    /// Draw training windows so that every class (background included) is seen about equally
    /// often in an epoch.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub balanced: bool,
}

impl WindowSpec {
    /// Refuses a zero length or stride.
    pub fn check(&self) -> Result<()> {
        if self.length == 0 || self.stride == 0 {
            return Err(DataError::Selection(format!("windows: length {} and stride {} must be at least 1", self.length, self.stride)));
        }
        Ok(())
    }

    /// The first frames of the windows of a recording of `frames` frames (none where it is
    /// shorter than a window).
    pub fn starts(&self, frames: usize) -> impl Iterator<Item = usize> {
        let stride = self.stride.max(1);
        frames.checked_sub(self.length).into_iter().flat_map(move |last| (0..=last).step_by(stride))
    }
}

impl Dataset {
    /// The dataset of the windows `spec` cuts from every recording (see the module's
    /// documentation): window clips are named `<recording>@<first frame>`; a window whose label
    /// frame is background gets the background class, the last of the classes (or the class of the
    /// background's name, where the dataset has one). The
    /// normalization statistics are the dataset's own (fitted on its training clips).
    pub fn windows(&self, spec: &WindowSpec, dir: &std::path::Path) -> Result<Dataset> {
        spec.check()?;
        self.require_recordings(dir, "training on windows")?;
        let m = &self.manifest;
        // The background is the last class, or the class of its name where there is one.
        let named = m.classes.iter().position(|c| c == m.background_name());
        let background = named.unwrap_or(m.classes.len());
        let mut clips = Vec::new();
        let mut at = Vec::new();
        for (r, info) in m.recordings.iter().enumerate() {
            let labels = info.frame_labels();
            for start in spec.starts(info.frames) {
                let label = labels[spec.label.frame(start, spec.length)].unwrap_or(background);
                clips.push(ClipInfo {
                    id: format!("{}@{start}", info.id),
                    label,
                    person: info.person.clone(),
                    split: info.split.clone(),
                    frames: spec.length,
                    source: format!("{} frames {start}..{}", info.source, start + spec.length),
                    recording: Some(info.id.clone()),
                    start_frame: Some(start),
                });
                at.push((r, start));
            }
        }
        if clips.is_empty() {
            let longest = m.recordings.iter().map(|r| r.frames).max().unwrap_or(0);
            return Err(DataError::Selection(format!(
                "{}: no recording is as long as a window ({} frames; the longest has {longest})",
                dir.display(),
                spec.length
            )));
        }
        let mut manifest = m.clone();
        if named.is_none() {
            manifest.classes.push(m.background_name().to_string());
        }
        manifest.clips = clips;
        Ok(Dataset { manifest, store: Store::Windows(Arc::new(at)), recordings: self.recordings.clone() })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn starts_cover_every_whole_window() {
        let s = WindowSpec { length: 4, stride: 3, label: WindowLabel::Last, balanced: false };
        assert_eq!(s.starts(10).collect::<Vec<_>>(), vec![0, 3, 6]);
        assert_eq!(s.starts(4).collect::<Vec<_>>(), vec![0]);
        assert_eq!(s.starts(3).count(), 0);
        assert_eq!(WindowLabel::Last.frame(6, 4), 9);
        assert_eq!(WindowLabel::Centre.frame(6, 4), 8);
    }
}
