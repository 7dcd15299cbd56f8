//! The manifest's schema (`manifest.json`): views, selections, clips, shards and the
//! normalization, and the rule that a clip's data matches the declared views. Depends on no
//! other module of this crate, so the error type, the clip store and the dataset can all use it.

use serde::{Deserialize, Serialize};
use skelfuse_core::geometry::Intrinsics;
use skelfuse_core::normalize::{NormMode, NormStats};
use skelfuse_core::{CoordSpace, LayoutId, Part, Sequence};
use std::collections::BTreeMap;
use std::fmt;
use std::str::FromStr;

/// A view or selection name that does not parse (the message lists the valid spellings).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct ParseNameError(pub String);

pub const FORMAT: &str = "skelfuse-dataset";
/// The version this build writes; it reads every version from 1 (version 3 added recordings).
pub const VERSION: u32 = 3;
/// The background class's name where a dataset's recordings do not name it.
pub const DEFAULT_BACKGROUND: &str = "background";
pub const MANIFEST: &str = "manifest.json";

/// Serializes a type as its `Display` string and deserializes it through `FromStr`, so that it
/// can key a JSON object.
macro_rules! serde_via_str {
    ($t:ty) => {
        impl Serialize for $t {
            fn serialize<S: serde::Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
                s.collect_str(self)
            }
        }

        impl<'de> Deserialize<'de> for $t {
            fn deserialize<D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
                let s = String::deserialize(d)?;
                s.parse().map_err(serde::de::Error::custom)
            }
        }
    };
}

/// A stored view of a clip: one part in 2D or 3D.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct ViewKey {
    pub part: Part,
    pub dims: usize,
}

impl ViewKey {
    pub fn new(part: Part, dims: usize) -> Self {
        Self { part, dims }
    }
}

impl fmt::Display for ViewKey {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}_{}d", self.part.as_str(), self.dims)
    }
}

impl FromStr for ViewKey {
    type Err = ParseNameError;
    fn from_str(s: &str) -> Result<Self, ParseNameError> {
        Self::parse(s).map_err(ParseNameError)
    }
}

impl ViewKey {
    fn parse(s: &str) -> std::result::Result<Self, String> {
        let (part, dims) = s.rsplit_once('_').ok_or_else(|| format!("bad view name {s:?}"))?;
        let part = match part {
            "body" => Part::Body,
            "left_hand" => Part::LeftHand,
            "right_hand" => Part::RightHand,
            _ => return Err(format!("bad view name {s:?}: unknown part {part:?}")),
        };
        let dims = match dims {
            "2d" => 2,
            "3d" => 3,
            _ => return Err(format!("bad view name {s:?}: dims must be 2d or 3d")),
        };
        Ok(Self { part, dims })
    }
}

serde_via_str!(ViewKey);

/// The layout and coordinate space of a view, the same for every clip.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ViewInfo {
    pub layout: LayoutId,
    pub space: CoordSpace,
}

/// Which stored views feed the encoding: the body in 2D or 3D, and optionally the hands.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Selection {
    pub body_dims: usize,
    pub hand_dims: Option<usize>,
}

impl fmt::Display for Selection {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "body{}d", self.body_dims)?;
        if let Some(h) = self.hand_dims {
            write!(f, "+hands{h}d")?;
        }
        Ok(())
    }
}

impl Selection {
    /// Every selection's spelling (what `--help` and a parse error list).
    pub const NAMES: &'static [&'static str] = &["body3d", "body2d", "body3d+hands3d", "body3d+hands2d", "body2d+hands2d", "body2d+hands3d"];

    /// The body part alone (what a fusion without hands reads).
    pub fn body_only(self) -> Self {
        Self { body_dims: self.body_dims, hand_dims: None }
    }

    /// Whether this selection reads the stored view `key` (the body view of its dims, the hand
    /// views of its hand dims).
    pub fn reads(&self, key: &ViewKey) -> bool {
        if key.part == Part::Body {
            key.dims == self.body_dims
        } else {
            Some(key.dims) == self.hand_dims
        }
    }
}

impl FromStr for Selection {
    type Err = ParseNameError;
    /// Parses `body3d`, `body2d`, `body3d+hands2d`, ... ([`Selection::NAMES`]).
    fn from_str(s: &str) -> Result<Self, ParseNameError> {
        Self::parse(s).map_err(ParseNameError)
    }
}

impl Selection {
    fn parse(s: &str) -> std::result::Result<Self, String> {
        let bad = || format!("unknown selection {s:?}; valid: {}", Selection::NAMES.join(", "));
        let dims = |t: &str| match t {
            "2d" => Ok(2),
            "3d" => Ok(3),
            _ => Err(bad()),
        };
        let (body, hands) = match s.split_once('+') {
            Some((b, h)) => (b, Some(h)),
            None => (s, None),
        };
        let body_dims = dims(body.strip_prefix("body").ok_or_else(bad)?)?;
        let hand_dims = match hands {
            Some(h) => Some(dims(h.strip_prefix("hands").ok_or_else(bad)?)?),
            None => None,
        };
        Ok(Self { body_dims, hand_dims })
    }
}

serde_via_str!(Selection);

/// Per-clip entry of the manifest.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ClipInfo {
    pub id: String,
    /// Index into `classes`.
    pub label: usize,
    pub person: String,
    /// `train`, `val` or `test` (or any name a custom split file uses).
    pub split: String,
    pub frames: usize,
    pub source: String,
    /// The recording the clip was cut from and the recording frame of its first frame, where
    /// known (hand attachment matches hands to clips by these).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub recording: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub start_frame: Option<usize>,
}

/// Consecutive frames of a recording with one label: a class index, or `None` for the
/// background (frames no labelled action covers).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct LabelRun {
    pub label: Option<usize>,
    pub frames: usize,
}

/// Per-recording entry of the manifest (version 3): a continuous recording kept whole, its
/// frames in order with one label each.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RecordingInfo {
    pub id: String,
    pub person: String,
    pub split: String,
    pub frames: usize,
    pub source: String,
    /// The frame labels in frame order, run-length coded (the runs' lengths sum to `frames`).
    pub labels: Vec<LabelRun>,
}

impl RecordingInfo {
    /// One label per frame.
    pub fn frame_labels(&self) -> Vec<Option<usize>> {
        self.labels.iter().flat_map(|r| std::iter::repeat_n(r.label, r.frames)).collect()
    }

    /// The runs of `labels` (one per frame).
    pub fn runs_of(labels: &[Option<usize>]) -> Vec<LabelRun> {
        let mut out: Vec<LabelRun> = Vec::new();
        for &l in labels {
            match out.last_mut() {
                Some(r) if r.label == l => r.frames += 1,
                _ => out.push(LabelRun { label: l, frames: 1 }),
            }
        }
        out
    }
}

/// What the clip store needs of an entry it holds (a clip or a recording): its id for errors and
/// its frame count for the tensors' shapes.
pub trait StoredEntry {
    /// `clip` or `recording`, for messages.
    fn entry_kind(&self) -> &'static str;
    fn entry_id(&self) -> &str;
    fn entry_frames(&self) -> usize;
}

impl StoredEntry for ClipInfo {
    fn entry_kind(&self) -> &'static str {
        "clip"
    }
    fn entry_id(&self) -> &str {
        &self.id
    }
    fn entry_frames(&self) -> usize {
        self.frames
    }
}

impl StoredEntry for RecordingInfo {
    fn entry_kind(&self) -> &'static str {
        "recording"
    }
    fn entry_id(&self) -> &str {
        &self.id
    }
    fn entry_frames(&self) -> usize {
        self.frames
    }
}

/// Normalization statistics fitted on the training split, per selection.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Normalization {
    pub mode: NormMode,
    /// The split the statistics were fitted on.
    pub fitted_on: String,
    pub stats: BTreeMap<Selection, NormStats>,
    /// Selections that could not be fitted, and why (hands with no present joint in the split
    /// fitted on): an encoding with them is refused with this reason.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub unfitted: BTreeMap<Selection, String>,
}

/// The manifest, `manifest.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    pub format: String,
    pub version: u32,
    pub name: String,
    pub description: String,
    pub fps: f32,
    pub classes: Vec<String>,
    pub persons: Vec<String>,
    pub views: BTreeMap<ViewKey, ViewInfo>,
    /// Colour camera intrinsics where 2D views are projections of 3D ones.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub camera: Option<Intrinsics>,
    pub clips: Vec<ClipInfo>,
    /// Version 1: the one data file.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub data_file: Option<String>,
    /// Version 2: the shard files, in clip order.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub shards: Vec<ShardInfo>,
    #[serde(default)]
    pub normalization: Option<Normalization>,
    /// Version 3: the continuous recordings the clips were cut from, where the format has them.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub recordings: Vec<RecordingInfo>,
    /// Version 3: the recordings' shard files, in recording order.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub recording_shards: Vec<ShardInfo>,
    /// The name of the recordings' background class (default [`DEFAULT_BACKGROUND`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub background: Option<String>,
}

impl Manifest {
    /// Split name -> persons in it, sorted.
    pub fn split_persons(&self) -> BTreeMap<String, Vec<String>> {
        let mut out: BTreeMap<String, Vec<String>> = BTreeMap::new();
        for c in &self.clips {
            let v = out.entry(c.split.clone()).or_default();
            if !v.contains(&c.person) {
                v.push(c.person.clone());
            }
        }
        out.values_mut().for_each(|v| v.sort());
        out
    }

    /// The recordings' background class name.
    pub fn background_name(&self) -> &str {
        self.background.as_deref().unwrap_or(DEFAULT_BACKGROUND)
    }

    /// The data files the manifest points to, in clip order.
    pub fn shard_list(&self) -> Vec<ShardInfo> {
        match (&self.data_file, self.shards.is_empty()) {
            (Some(f), true) => vec![ShardInfo { file: f.clone(), clips: self.clips.len() }],
            _ => self.shards.clone(),
        }
    }
}

/// One clip's stored sequences.
#[derive(Debug, Clone, PartialEq)]
pub struct ClipData {
    pub views: BTreeMap<ViewKey, Sequence>,
}

/// One shard file of the manifest: its name in the dataset directory and how many clips it
/// holds (shards hold consecutive clips, in manifest order).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ShardInfo {
    pub file: String,
    pub clips: usize,
}

/// Checks that `data` has exactly the declared `views`, each with its layout and space and
/// the entry's frames (the one rule for clips and recordings built in memory and being written).
pub(crate) fn check_clip_views(info: &dyn StoredEntry, data: &ClipData, views: &BTreeMap<ViewKey, ViewInfo>) -> std::result::Result<(), String> {
    for (key, view) in views {
        let seq = data.views.get(key).ok_or_else(|| format!("view {key} missing"))?;
        if seq.layout != view.layout || seq.space != view.space {
            return Err(format!("view {key} is {} {:?}, the manifest says {} {:?}", seq.layout, seq.space, view.layout, view.space));
        }
        if seq.frames() != info.entry_frames() {
            return Err(format!("view {key} has {} frames, the manifest says {}", seq.frames(), info.entry_frames()));
        }
    }
    if data.views.len() != views.len() {
        return Err(format!("{} views, the manifest declares {}", data.views.len(), views.len()));
    }
    Ok(())
}
