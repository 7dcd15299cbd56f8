//! The skelfuse dataset directory.
//!
//! ```text
//! DIR/manifest.json                  self-describing manifest (format, version, classes,
//!                                    persons, splits, views with layouts and units, clips,
//!                                    normalization, shard files)
//! DIR/clips-<id>-<k>.safetensors     the clips' sequences as f32 tensors, in shards of at
//!                                    most about 2 GB holding consecutive clips
//! ```
//!
//! Tensors are named `<clip index>/<view>` (`[frames, joints, dims]`) and
//! `<clip index>/<view>/conf` (`[frames, joints]`, 0 = missing joint). Views are named
//! `body_3d`, `body_2d`, `left_hand_3d`, `left_hand_2d`, `right_hand_3d`, `right_hand_2d`; a
//! dataset has any subset of them, with a body view in every dataset.
//!
//! Opening maps the shards and reads their headers only ([`crate::store`]); a clip is read
//! when it is asked for, and its values are checked then. Version 1 datasets (one data file,
//! `data_file` in the manifest) open as a dataset of one shard.
//!
//! Saving writes the shards under fresh names, then the manifest to a temporary file that is
//! renamed over the old one, then removes the old shards: an interrupted save leaves the
//! previous dataset readable.

use crate::error::{DataError, Result};
use crate::store::{MappedStore, ShardInfo, ShardWriter, DEFAULT_SHARD_BYTES};
use serde::{Deserialize, Serialize};
use skelfuse_core::geometry::{hand_into_body_frame, Intrinsics};
use skelfuse_core::normalize::{NormMode, NormStats, StatsAccumulator};
use skelfuse_core::{Clip, CoordSpace, LayoutId, Part, Sequence, Side};
use std::collections::BTreeMap;
use std::fmt;
use std::path::{Path, PathBuf};
use std::str::FromStr;
use std::sync::Arc;

pub const FORMAT: &str = "skelfuse-dataset";
/// The version this build writes; it reads this one and version 1.
pub const VERSION: u32 = 2;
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
    type Err = DataError;
    fn from_str(s: &str) -> Result<Self> {
        Self::parse(s).map_err(DataError::Selection)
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
    type Err = DataError;
    /// Parses `body3d`, `body2d`, `body3d+hands2d`, ... ([`Selection::NAMES`]).
    fn from_str(s: &str) -> Result<Self> {
        Self::parse(s).map_err(DataError::Selection)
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

/// Where a dataset's clips are: in memory (made by an import or `synth`, not yet saved) or
/// in mapped shard files (opened).
#[derive(Debug, Clone)]
enum Store {
    Memory(Vec<ClipData>),
    Mapped(Arc<MappedStore>),
}

/// A dataset: its manifest and its clips, in memory or mapped from disk.
#[derive(Debug, Clone)]
pub struct Dataset {
    pub manifest: Manifest,
    store: Store,
}

impl Dataset {
    /// A new dataset in memory; checks that every clip has every view with the declared
    /// layout and space.
    pub fn new(mut manifest: Manifest, clips: Vec<ClipData>) -> Result<Self> {
        manifest.format = FORMAT.to_string();
        manifest.version = VERSION;
        manifest.data_file = None;
        manifest.shards.clear();
        check_manifest(&manifest, Path::new("<memory>"))?;
        let bad = |msg: String| DataError::Format { path: PathBuf::from("<memory>"), msg };
        if manifest.clips.len() != clips.len() {
            return Err(bad(format!("{} clips in the manifest, {} stored", manifest.clips.len(), clips.len())));
        }
        for (info, data) in manifest.clips.iter().zip(&clips) {
            check_clip_views(info, data, &manifest.views).map_err(|e| bad(format!("clip {}: {e}", info.id)))?;
        }
        Ok(Self { manifest, store: Store::Memory(clips) })
    }

    /// Opens a dataset directory: reads the manifest and maps the shards, checking their
    /// headers against it; no clip data is read (see [`Dataset::clip_data`]).
    pub fn open(dir: &Path) -> Result<Self> {
        let mpath = dir.join(MANIFEST);
        let text = std::fs::read_to_string(&mpath).map_err(|e| DataError::io(&mpath, e))?;
        let manifest: Manifest = serde_json::from_str(&text).map_err(|e| DataError::Json { path: mpath.clone(), source: e })?;
        if manifest.format != FORMAT {
            return Err(DataError::Format { path: mpath, msg: format!("format {:?} is not {FORMAT:?}", manifest.format) });
        }
        if !(1..=VERSION).contains(&manifest.version) {
            return Err(DataError::Format { path: mpath, msg: format!("version {} is not supported (this build reads 1 to {VERSION})", manifest.version) });
        }
        if manifest.version == 1 && manifest.data_file.is_none() {
            return Err(DataError::Format { path: mpath, msg: "version 1 manifest without data_file".into() });
        }
        check_manifest(&manifest, &mpath)?;
        let store = MappedStore::open(dir, &manifest.shard_list(), &manifest.clips, &manifest.views)?;
        Ok(Self { manifest, store: Store::Mapped(Arc::new(store)) })
    }

    /// Writes the dataset to `dir` (created if needed) in shards of at most about 2 GB.
    /// Refuses to replace an existing dataset unless `overwrite`.
    pub fn save(&self, dir: &Path, overwrite: bool) -> Result<()> {
        self.save_sharded(dir, overwrite, DEFAULT_SHARD_BYTES)
    }

    /// [`Dataset::save`] with shards of at most `shard_bytes` (a clip larger than that gets a
    /// shard of its own). Memory holds one clip at a time.
    pub fn save_sharded(&self, dir: &Path, overwrite: bool, shard_bytes: u64) -> Result<()> {
        std::fs::create_dir_all(dir).map_err(|e| DataError::io(dir, e))?;
        let mpath = dir.join(MANIFEST);
        let old: Vec<ShardInfo> = if mpath.exists() {
            if !overwrite {
                return Err(DataError::Exists(dir.to_path_buf()));
            }
            std::fs::read_to_string(&mpath)
                .ok()
                .and_then(|t| serde_json::from_str::<Manifest>(&t).ok())
                .map(|m| m.shard_list())
                .unwrap_or_default()
        } else {
            Vec::new()
        };
        let mut writer = ShardWriter::new(dir, self.manifest.views.clone(), shard_bytes);
        for (i, info) in self.manifest.clips.iter().enumerate() {
            writer.push(info, &self.clip_data(i)?)?;
        }
        let shards = writer.finish()?;
        let mut manifest = self.manifest.clone();
        manifest.version = VERSION;
        manifest.data_file = None;
        manifest.shards = shards.clone();
        if let Err(e) = write_atomic(&mpath, serde_json::to_string_pretty(&manifest).expect("manifest serializes").as_bytes()) {
            shards.iter().for_each(|s| {
                let _ = std::fs::remove_file(dir.join(&s.file));
            });
            return Err(e);
        }
        for o in old.iter().filter(|o| !shards.iter().any(|s| s.file == o.file)) {
            let _ = std::fs::remove_file(dir.join(&o.file));
        }
        Ok(())
    }

    /// Clip `i`'s stored views (read from its shard for an opened dataset).
    pub fn clip_data(&self, i: usize) -> Result<ClipData> {
        self.read_views(i, &|_| true)
    }

    /// Stored view `key` of clip `i`.
    pub fn view(&self, i: usize, key: ViewKey) -> Result<Sequence> {
        self.read_views(i, &|k| *k == key)?
            .views
            .remove(&key)
            .ok_or_else(|| DataError::Selection(format!("no {key} view in this dataset")))
    }

    /// Every clip's stored views, in order (the whole dataset in memory).
    pub fn load_all(&self) -> Result<Vec<ClipData>> {
        (0..self.len()).map(|i| self.clip_data(i)).collect()
    }

    fn read_views(&self, i: usize, wanted: &dyn Fn(&ViewKey) -> bool) -> Result<ClipData> {
        if i >= self.len() {
            return Err(DataError::UnknownClip(format!("#{i}: the dataset has {} clips", self.len())));
        }
        match &self.store {
            Store::Memory(clips) => Ok(ClipData { views: clips[i].views.iter().filter(|(k, _)| wanted(k)).map(|(k, v)| (*k, v.clone())).collect() }),
            Store::Mapped(m) => m.read(i, &self.manifest.clips[i], &self.manifest.views, wanted),
        }
    }

    pub fn len(&self) -> usize {
        self.manifest.clips.len()
    }

    pub fn is_empty(&self) -> bool {
        self.manifest.clips.is_empty()
    }

    /// The index of a clip given by id, or `#N` for the N-th clip (0-based).
    pub fn find_clip(&self, spec: &str) -> Result<usize> {
        if let Some(n) = spec.strip_prefix('#') {
            let n: usize = n.parse().map_err(|_| DataError::UnknownClip(format!("{spec} (expected #N with N a number)")))?;
            if n >= self.len() {
                return Err(DataError::UnknownClip(format!("{spec}: the dataset has {} clips (#0..#{})", self.len(), self.len().saturating_sub(1))));
            }
            return Ok(n);
        }
        self.manifest
            .clips
            .iter()
            .position(|c| c.id == spec)
            .ok_or_else(|| DataError::UnknownClip(spec.to_string()))
    }

    /// The selections this dataset can serve, richest first.
    pub fn selections(&self) -> Vec<Selection> {
        let has = |p: Part, d: usize| self.manifest.views.contains_key(&ViewKey::new(p, d));
        let mut out = Vec::new();
        for body_dims in [3, 2] {
            if !has(Part::Body, body_dims) {
                continue;
            }
            for hd in [3, 2] {
                if has(Part::LeftHand, hd) || has(Part::RightHand, hd) {
                    out.push(Selection { body_dims, hand_dims: Some(hd) });
                }
            }
            out.push(Selection { body_dims, hand_dims: None });
        }
        out
    }

    /// The default selection for a fusion: 3D body where stored, and hands of the same dims
    /// where stored (else the other dims), or none for body-only encodings.
    pub fn default_selection(&self, with_hands: bool) -> Result<Selection> {
        let all = self.selections();
        let body_dims = all.first().map(|s| s.body_dims).ok_or_else(|| DataError::Format { path: PathBuf::from(MANIFEST), msg: "no body view".into() })?;
        if !with_hands {
            return Ok(Selection { body_dims, hand_dims: None });
        }
        let same = Selection { body_dims, hand_dims: Some(body_dims) };
        if all.contains(&same) {
            return Ok(same);
        }
        all.into_iter()
            .find(|s| s.body_dims == body_dims && s.hand_dims.is_some())
            .ok_or_else(|| DataError::Selection("this dataset has no hand views".into()))
    }

    /// The selection an encoding uses: `asked`, or the dataset's default when none is asked
    /// for; refused where the encoding needs hands and the selection has none, or where the
    /// dataset cannot serve it. The one place this rule lives.
    pub fn resolve_selection(&self, asked: Option<Selection>, with_hands: bool) -> Result<Selection> {
        let sel = match asked {
            Some(s) => s,
            None => self.default_selection(with_hands)?,
        };
        if with_hands && sel.hand_dims.is_none() {
            return Err(DataError::SelectionWithoutHands(sel));
        }
        let all = self.selections();
        if !all.contains(&sel) {
            return Err(DataError::SelectionUnavailable { selection: sel, available: all.iter().map(|s| s.to_string()).collect::<Vec<_>>().join(", ") });
        }
        Ok(sel)
    }

    /// Clip `index` as the encoder sees it under `sel`: 3D hand-centred hands are moved into
    /// the 3D body's frame (wrist on the body's wrist), other views are used as stored.
    pub fn clip(&self, index: usize, sel: Selection) -> Result<Clip> {
        assemble(self.clip_raw(index, sel)?, sel)
    }

    /// Clip `index` with the stored views of `sel`, before [`assemble`] (hands as stored).
    pub fn clip_raw(&self, index: usize, sel: Selection) -> Result<Clip> {
        let mut data = self.read_views(index, &|k| sel.reads(k))?;
        let info = &self.manifest.clips[index];
        let body = data
            .views
            .remove(&ViewKey::new(Part::Body, sel.body_dims))
            .ok_or_else(|| DataError::Selection(format!("{sel}: no body_{}d view in this dataset", sel.body_dims)))?;
        let mut hand = |side: Side| sel.hand_dims.and_then(|hd| data.views.remove(&ViewKey::new(Part::hand(side), hd)));
        let clip = Clip {
            id: info.id.clone(),
            label: info.label,
            person: info.person.clone(),
            source: info.source.clone(),
            body,
            left_hand: hand(Side::Left),
            right_hand: hand(Side::Right),
        };
        Ok(clip)
    }

    /// Fits normalization statistics for every selection on the clips of split `on` (the
    /// training split) only, and stores them in the manifest. Clips are read one at a time.
    pub fn fit_normalization(&mut self, mode: NormMode, on: &str) -> Result<()> {
        let train: Vec<usize> = (0..self.len()).filter(|&i| self.manifest.clips[i].split == on).collect();
        if train.is_empty() {
            return Err(DataError::Selection(format!("no clip in split {on:?} to fit normalization on")));
        }
        let (mut stats, mut unfitted) = (BTreeMap::new(), BTreeMap::new());
        for sel in self.selections() {
            let (mut body, mut hands) = (StatsAccumulator::default(), StatsAccumulator::default());
            let body_err = |e| DataError::Core { context: format!("fitting {sel} body statistics"), source: e };
            let hand_err = |e| DataError::Core { context: format!("fitting {sel} hand statistics"), source: e };
            for &i in &train {
                let c = self.clip(i, sel)?;
                body.add(&c.body).map_err(body_err)?;
                for h in c.left_hand.iter().chain(c.right_hand.iter()) {
                    hands.add(h).map_err(hand_err)?;
                }
            }
            let body = body.finish(mode).map_err(body_err)?;
            let hands = match sel.hand_dims {
                None => None,
                Some(d) => match hands.finish(mode) {
                    Ok(h) => Some(h),
                    Err(skelfuse_core::CoreError::Empty(_)) => {
                        unfitted.insert(sel, format!("no clip of split {on:?} has a present joint in its left_hand_{d}d or right_hand_{d}d view"));
                        continue;
                    }
                    Err(e) => return Err(hand_err(e)),
                },
            };
            stats.insert(sel, NormStats { body, hands });
        }
        self.manifest.normalization = Some(Normalization { mode, fitted_on: on.to_string(), stats, unfitted });
        Ok(())
    }

    /// The stored statistics for `sel`.
    pub fn stats(&self, sel: Selection) -> Result<&NormStats> {
        let n = self.manifest.normalization.as_ref().ok_or_else(|| DataError::Selection("normalization statistics have not been fitted for this dataset".into()))?;
        n.stats.get(&sel).ok_or_else(|| match n.unfitted.get(&sel) {
            Some(why) => DataError::Selection(format!("no normalization statistics for {sel}: {why}; use an encoding without hands (fusion body) or a split with hands in training")),
            None => DataError::Selection(format!("no normalization statistics for {sel}")),
        })
    }
}

/// Turns a clip of stored views (as `Dataset::clip` reads them, or as a live stream delivers
/// them) into what the encoder sees under `sel`: 3D hand-centred hands are moved into the 3D
/// body's frame (wrist on the body's wrist); other views are used as they are.
pub fn assemble(mut clip: Clip, sel: Selection) -> Result<Clip> {
    let place = |h: Option<Sequence>, side: Side, body: &Sequence| -> Result<Option<Sequence>> {
        match h {
            Some(h) if matches!(h.space, CoordSpace::HandCentred { .. }) && matches!(body.space, CoordSpace::Camera { .. }) => {
                hand_into_body_frame(&h, body, side).map(Some).map_err(|e| DataError::clip(&clip.id, e))
            }
            other => Ok(other),
        }
    };
    clip.left_hand = place(clip.left_hand.take(), Side::Left, &clip.body)?;
    clip.right_hand = place(clip.right_hand.take(), Side::Right, &clip.body)?;
    if sel.hand_dims.is_some() && clip.left_hand.is_none() && clip.right_hand.is_none() {
        return Err(DataError::Selection(format!("{sel}: no {}D hand views", sel.hand_dims.unwrap_or(0))));
    }
    clip.validate().map_err(|e| DataError::clip(&clip.id, e))?;
    Ok(clip)
}

/// Checks that `data` has exactly the declared `views`, each with its layout and space and
/// `info.frames` frames (the one rule for clips built in memory and clips being written).
pub(crate) fn check_clip_views(info: &ClipInfo, data: &ClipData, views: &BTreeMap<ViewKey, ViewInfo>) -> std::result::Result<(), String> {
    for (key, view) in views {
        let seq = data.views.get(key).ok_or_else(|| format!("view {key} missing"))?;
        if seq.layout != view.layout || seq.space != view.space {
            return Err(format!("view {key} is {} {:?}, the manifest says {} {:?}", seq.layout, seq.space, view.layout, view.space));
        }
        if seq.frames() != info.frames {
            return Err(format!("view {key} has {} frames, the manifest says {}", seq.frames(), info.frames));
        }
    }
    if data.views.len() != views.len() {
        return Err(format!("{} views, the manifest declares {}", data.views.len(), views.len()));
    }
    Ok(())
}

/// Checks what the manifest alone can tell: a body view, labels within the classes, no empty
/// clip.
fn check_manifest(m: &Manifest, path: &Path) -> Result<()> {
    let bad = |msg: String| DataError::Format { path: path.to_path_buf(), msg };
    if !m.views.keys().any(|k| k.part == Part::Body) {
        return Err(bad("no body view".into()));
    }
    for info in &m.clips {
        if info.label >= m.classes.len() {
            return Err(bad(format!("clip {}: label {} but {} classes", info.id, info.label, m.classes.len())));
        }
        if info.frames == 0 {
            return Err(bad(format!("clip {}: no frames", info.id)));
        }
    }
    Ok(())
}

/// [`skelfuse_core::io::write_atomic`] with the path in the error.
pub(crate) fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    skelfuse_core::io::write_atomic(path, bytes).map_err(|e| DataError::io(path, e))
}
