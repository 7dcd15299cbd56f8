//! The skelfuse dataset directory.
//!
//! ```text
//! DIR/manifest.json                  self-describing manifest (format, version, classes,
//!                                    persons, splits, views with layouts and units, clips,
//!                                    normalization, shard files)
//! DIR/clips-<id>-<k>.safetensors     the clips' sequences as f32 tensors, in shards of at
//!                                    most about 2 GB holding consecutive clips
//! DIR/recordings-<id>-<k>.safetensors  version 3, where the format has them: the continuous
//!                                    recordings the clips were cut from, whole, stored the
//!                                    same way (their frame labels are in the manifest)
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
use crate::manifest::check_clip_views;
pub use crate::manifest::{
    ClipData, ClipInfo, LabelRun, Manifest, Normalization, RecordingInfo, Selection, ShardInfo, ViewInfo, ViewKey, FORMAT, MANIFEST, VERSION,
};
use crate::store::{MappedStore, ShardWriter, DEFAULT_SHARD_BYTES};
use skelfuse_core::geometry::hand_into_body_frame;
use skelfuse_core::normalize::{NormMode, NormStats, StatsAccumulator};
use skelfuse_core::{Clip, CoordSpace, Part, Sequence, Side};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Where a dataset's clips (or recordings) are: in memory (made by an import or `synth`, not
/// yet saved), in mapped shard files (opened), or, for clips, windows of the recordings
/// ([`Dataset::windows`]).
#[derive(Debug, Clone)]
pub(crate) enum Store {
    Memory(Arc<Vec<ClipData>>),
    Mapped(Arc<MappedStore>),
    /// Per clip: its recording and first frame (its length is the clip's `frames`).
    Windows(Arc<Vec<(usize, usize)>>),
}

/// A dataset: its manifest and its clips, in memory or mapped from disk, and its recordings
/// where it has them.
#[derive(Debug, Clone)]
pub struct Dataset {
    pub manifest: Manifest,
    pub(crate) store: Store,
    /// The recordings' data (never [`Store::Windows`]); `None` where the manifest lists none.
    pub(crate) recordings: Option<Store>,
}

impl Dataset {
    /// A new dataset in memory; checks that every clip has every view with the declared
    /// layout and space.
    pub fn new(manifest: Manifest, clips: Vec<ClipData>) -> Result<Self> {
        Self::with_recordings(manifest, clips, Vec::new())
    }

    /// [`Dataset::new`] with the data of the manifest's recordings, checked the same way.
    pub fn with_recordings(mut manifest: Manifest, clips: Vec<ClipData>, recordings: Vec<ClipData>) -> Result<Self> {
        manifest.format = FORMAT.to_string();
        manifest.version = VERSION;
        manifest.data_file = None;
        manifest.shards.clear();
        manifest.recording_shards.clear();
        check_manifest(&manifest, Path::new("<memory>"))?;
        let bad = |msg: String| DataError::Format { path: PathBuf::from("<memory>"), msg };
        if manifest.clips.len() != clips.len() {
            return Err(bad(format!("{} clips in the manifest, {} stored", manifest.clips.len(), clips.len())));
        }
        for (info, data) in manifest.clips.iter().zip(&clips) {
            check_clip_views(info, data, &manifest.views).map_err(|e| bad(format!("clip {}: {e}", info.id)))?;
        }
        if manifest.recordings.len() != recordings.len() {
            return Err(bad(format!("{} recordings in the manifest, {} stored", manifest.recordings.len(), recordings.len())));
        }
        for (info, data) in manifest.recordings.iter().zip(&recordings) {
            check_clip_views(info, data, &manifest.views).map_err(|e| bad(format!("recording {}: {e}", info.id)))?;
        }
        let recordings = (!recordings.is_empty()).then(|| Store::Memory(Arc::new(recordings)));
        Ok(Self { manifest, store: Store::Memory(Arc::new(clips)), recordings })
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
        let recordings = if manifest.recordings.is_empty() {
            None
        } else {
            Some(Store::Mapped(Arc::new(MappedStore::open(dir, &manifest.recording_shards, &manifest.recordings, &manifest.views)?)))
        };
        Ok(Self { manifest, store: Store::Mapped(Arc::new(store)), recordings })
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
                .map(|m| m.shard_list().into_iter().chain(m.recording_shards).collect())
                .unwrap_or_default()
        } else {
            Vec::new()
        };
        let mut writer = ShardWriter::new(dir, self.manifest.views.clone(), shard_bytes);
        for (i, info) in self.manifest.clips.iter().enumerate() {
            writer.push(info, &self.clip_data(i)?)?;
        }
        let mut recordings = ShardWriter::named(dir, "recordings", self.manifest.views.clone(), shard_bytes);
        for (r, info) in self.manifest.recordings.iter().enumerate() {
            recordings.push(info, &self.recording_frames(r, &|_| true, 0..info.frames)?)?;
        }
        // A failure below drops `recordings`, which removes its files; the clips' shards are
        // removed by hand once `finish` has handed them over.
        let shards = writer.finish()?;
        let remove = |list: &[ShardInfo]| {
            list.iter().for_each(|s| {
                let _ = std::fs::remove_file(dir.join(&s.file));
            })
        };
        let recording_shards = match recordings.finish() {
            Ok(r) => r,
            Err(e) => {
                remove(&shards);
                return Err(e);
            }
        };
        let mut manifest = self.manifest.clone();
        manifest.version = VERSION;
        manifest.data_file = None;
        manifest.shards = shards.clone();
        manifest.recording_shards = recording_shards.clone();
        let shards: Vec<ShardInfo> = shards.into_iter().chain(recording_shards).collect();
        if let Err(e) = write_atomic(&mpath, serde_json::to_string_pretty(&manifest).expect("manifest serializes").as_bytes()) {
            remove(&shards);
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
        self.read_views(i, &|k| *k == key)?.views.remove(&key).ok_or_else(|| DataError::Selection(format!("no {key} view in this dataset")))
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
            Store::Windows(at) => {
                let (r, start) = at[i];
                self.recording_frames(r, wanted, start..start + self.manifest.clips[i].frames)
            }
        }
    }

    /// Recording `r`'s stored views, whole.
    pub fn recording_data(&self, r: usize) -> Result<ClipData> {
        let frames = self.manifest.recordings.get(r).map_or(0, |i| i.frames);
        self.recording_frames(r, &|_| true, 0..frames)
    }

    /// Frames `frames` of recording `r`'s stored views `wanted`.
    pub(crate) fn recording_frames(&self, r: usize, wanted: &dyn Fn(&ViewKey) -> bool, frames: std::ops::Range<usize>) -> Result<ClipData> {
        let info = self
            .manifest
            .recordings
            .get(r)
            .ok_or_else(|| DataError::NoRecordings(format!("recording #{r}: the dataset has {} recordings", self.manifest.recordings.len())))?;
        match &self.recordings {
            Some(Store::Memory(recs)) => {
                let mut views = BTreeMap::new();
                for (k, v) in recs[r].views.iter().filter(|(k, _)| wanted(k)) {
                    views.insert(*k, v.slice(frames.start, frames.end).map_err(|e| DataError::Core { context: format!("recording {}", info.id), source: e })?);
                }
                Ok(ClipData { views })
            }
            Some(Store::Mapped(m)) => m.read_frames(r, info, &self.manifest.views, wanted, frames),
            Some(Store::Windows(_)) | None => Err(DataError::NoRecordings(format!("recording {}: its data is not stored", info.id))),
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
        self.manifest.clips.iter().position(|c| c.id == spec).ok_or_else(|| DataError::UnknownClip(spec.to_string()))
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
        all.into_iter().find(|s| s.body_dims == body_dims && s.hand_dims.is_some()).ok_or_else(|| DataError::Selection("this dataset has no hand views".into()))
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
        let data = self.read_views(index, &|k| sel.reads(k))?;
        let info = &self.manifest.clips[index];
        clip_of(data, sel, info.id.clone(), info.label, info.person.clone(), info.source.clone())
    }

    /// Frames `frames` of recording `r` with the stored views of `sel`, before [`assemble`]
    /// (hands as stored), as a clip: its id is the recording's and its label 0 (a recording's
    /// labels are per frame: [`RecordingInfo::frame_labels`]).
    pub fn recording_raw(&self, r: usize, sel: Selection, frames: std::ops::Range<usize>) -> Result<Clip> {
        let data = self.recording_frames(r, &|k| sel.reads(k), frames)?;
        let info = &self.manifest.recordings[r];
        clip_of(data, sel, info.id.clone(), 0, info.person.clone(), info.source.clone())
    }

    /// The recordings of `split`, in manifest order.
    pub fn split_recordings(&self, split: &str) -> Vec<usize> {
        (0..self.manifest.recordings.len()).filter(|&r| self.manifest.recordings[r].split == split).collect()
    }

    /// Refuses a dataset without recordings, naming `dir` and what `why` needs them for.
    pub fn require_recordings(&self, dir: &Path, why: &str) -> Result<()> {
        if self.manifest.recordings.is_empty() {
            return Err(DataError::NoRecordings(format!(
                "{}: the dataset has no continuous recordings, which {why} needs (it holds {} clips, version {} format); `skelfuse synth` writes recordings, and so do the imports of frame-labelled recordings (arrays, bvh, pose)",
                dir.display(),
                self.len(),
                self.manifest.version
            )));
        }
        Ok(())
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
        let n = self
            .manifest
            .normalization
            .as_ref()
            .ok_or_else(|| DataError::Selection("normalization statistics have not been fitted for this dataset".into()))?;
        n.stats.get(&sel).ok_or_else(|| match n.unfitted.get(&sel) {
            Some(why) => DataError::Selection(format!(
                "no normalization statistics for {sel}: {why}; use an encoding without hands (fusion body) or a split with hands in training"
            )),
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
    let mut ids = std::collections::BTreeSet::new();
    for info in &m.recordings {
        if !ids.insert(info.id.as_str()) {
            return Err(bad(format!("recording id {} occurs twice", info.id)));
        }
        if info.frames == 0 {
            return Err(bad(format!("recording {}: no frames", info.id)));
        }
        let labelled: usize = info.labels.iter().map(|r| r.frames).sum();
        if labelled != info.frames {
            return Err(bad(format!("recording {}: its labels cover {labelled} frames, it has {}", info.id, info.frames)));
        }
        if let Some(l) = info.labels.iter().filter_map(|r| r.label).find(|&l| l >= m.classes.len()) {
            return Err(bad(format!("recording {}: label {l} but {} classes", info.id, m.classes.len())));
        }
    }
    let has_background = m.recordings.iter().flat_map(|r| &r.labels).any(|l| l.label.is_none());
    if has_background && m.classes.iter().any(|c| c == m.background_name()) {
        return Err(bad(format!("the background class name {:?} is also an action class", m.background_name())));
    }
    Ok(())
}

/// [`skelfuse_core::io::write_atomic`] with the path in the error.
pub(crate) fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    skelfuse_core::io::write_atomic(path, bytes).map_err(|e| DataError::io(path, e))
}

/// The clip of stored views `data` under `sel`, with its metadata.
fn clip_of(mut data: ClipData, sel: Selection, id: String, label: usize, person: String, source: String) -> Result<Clip> {
    let body = data
        .views
        .remove(&ViewKey::new(Part::Body, sel.body_dims))
        .ok_or_else(|| DataError::Selection(format!("{sel}: no body_{}d view in this dataset", sel.body_dims)))?;
    let mut hand = |side: Side| sel.hand_dims.and_then(|hd| data.views.remove(&ViewKey::new(Part::hand(side), hd)));
    let (left_hand, right_hand) = (hand(Side::Left), hand(Side::Right));
    Ok(Clip { id, label, person, source, body, left_hand, right_hand })
}
