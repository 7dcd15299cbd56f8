//! Importers: recording formats of the field -> skelfuse dataset directories.
//!
//! Each format module parses its files into [`RawClip`]s (one per trimmed action instance,
//! with one or more views) and says how to split them ([`SplitRule`]). [`finish`] then
//! assigns splits, carves a validation split where the dataset has none, fits normalization
//! on the training split and builds the [`Dataset`]; [`write_new`] writes it through a
//! temporary directory and a rename, so a failed import leaves no partial dataset.
//!
//! Bad files: every parse error names the file and the line, frame or field. By default the
//! import stops with all errors listed; with `skip_bad` the bad files are skipped and reported.

pub mod arrays;
pub mod azure;
pub mod bvh;
#[cfg(feature = "cli")]
pub mod cli;
pub mod clip_list;
pub mod hands;
pub mod ikea;
pub mod labelled;
pub mod mediapipe_npy;
pub mod msr;
pub mod ntu;
pub mod openpose;
pub mod pickle;
pub mod pose;
pub mod pyskl;
pub mod sfinge;
pub mod tracking;

use crate::dataset::{ClipData, ClipInfo, Dataset, Manifest, ViewInfo, ViewKey};
use crate::error::{DataError, Result};
use crate::store::ShardWriter;
use rand::seq::SliceRandom;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use skelfuse_core::normalize::NormMode;
use skelfuse_core::Sequence;
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// One imported action instance.
#[derive(Debug, Clone)]
pub struct RawClip {
    pub id: String,
    /// Class name (must be one of the import's classes).
    pub label: String,
    /// Person id, where the dataset has them.
    pub person: Option<String>,
    /// Where it came from (file, frame range).
    pub source: String,
    /// The recording and its first frame, where the clip's frames are consecutive frames of
    /// a recording (so that separately estimated hands can be attached by frame).
    pub origin: Option<Origin>,
    pub views: BTreeMap<ViewKey, Sequence>,
}

/// One imported continuous recording, kept whole beside the clips cut from it.
#[derive(Debug, Clone)]
pub struct RawRecording {
    pub id: String,
    pub person: Option<String>,
    pub source: String,
    /// One label per frame: a class name, or `None` for the background (frames no labelled
    /// action covers, or labelled with a background label).
    pub labels: Vec<Option<String>>,
    /// The name the background's frames had in the source (its background label), if any.
    pub background: Option<String>,
    /// The split the format gives the recording; None: the split most of its clips got.
    pub split: Option<String>,
    pub views: BTreeMap<ViewKey, Sequence>,
}

/// A clip's place in its recording.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Origin {
    pub recording: String,
    pub start: usize,
}

/// How the format defines its splits.
#[derive(Debug, Clone)]
pub enum SplitRule {
    /// These persons are test; the rest train (validation carved from the training persons).
    TestPersons(BTreeSet<String>),
    /// No person ids: a seeded split per class (70% train, 15% val, 15% test of each class's
    /// clips), which cannot be person-disjoint.
    PerClassRandom,
    /// Seeded person-disjoint split of the clips' persons (25% test, 15% validation, at least one
    /// person each; see [`crate::split::person_split`]); per-class random where there are fewer
    /// than three persons.
    PersonRandom,
    /// A split name per clip id, from the dataset itself (validation carved from train).
    PerClip(BTreeMap<String, String>),
}

/// A file that could not be imported, and why.
#[derive(Debug, Clone)]
pub struct Skipped {
    pub path: PathBuf,
    pub reason: String,
}

/// What a format parser hands to [`finish`].
#[derive(Debug, Clone)]
pub struct Parsed {
    pub name: String,
    pub description: String,
    pub fps: f32,
    pub classes: Vec<String>,
    pub clips: Vec<RawClip>,
    pub split: SplitRule,
    pub errors: Vec<Skipped>,
}

/// Options shared by every format.
#[derive(Debug, Clone)]
pub struct ImportOptions {
    /// Import what parses and report the rest, instead of stopping at the first bad file.
    pub skip_bad: bool,
    /// A custom split: CSV lines `key,split` where key is a clip id or a person id.
    pub split_file: Option<PathBuf>,
    /// Seed of the validation carve and of random splits.
    pub seed: u64,
    /// Fraction of training persons (or clips) that become validation when the dataset has no
    /// validation split.
    pub val_fraction: f32,
    /// Largest shard file a streaming import writes ([`import_streaming`]).
    pub shard_bytes: u64,
}

impl Default for ImportOptions {
    fn default() -> Self {
        Self { skip_bad: false, split_file: None, seed: 0, val_fraction: 0.2, shard_bytes: crate::store::DEFAULT_SHARD_BYTES }
    }
}

/// The result of an import: the dataset and what was skipped.
#[derive(Debug)]
pub struct Imported {
    pub dataset: Dataset,
    pub skipped: Vec<Skipped>,
    /// How the split was made, for the user.
    pub split_note: String,
    /// Views the format has but no clip fills (no present joint anywhere: OpenPose run without
    /// `--hand`), left out of the dataset.
    pub absent_views: Vec<ViewKey>,
}

/// An error at a place in a file.
pub fn parse_error(path: &Path, place: impl std::fmt::Display, msg: impl std::fmt::Display) -> DataError {
    DataError::Format { path: path.to_path_buf(), msg: format!("{place}: {msg}") }
}

/// Files under `dir` (recursively) whose name satisfies `keep`, sorted by path.
pub fn walk(dir: &Path, keep: &dyn Fn(&Path) -> bool) -> Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        let entries = std::fs::read_dir(&d).map_err(|e| DataError::io(&d, e))?;
        for e in entries {
            let e = e.map_err(|e| DataError::io(&d, e))?;
            let p = e.path();
            if p.is_dir() {
                stack.push(p);
            } else if keep(&p) {
                out.push(p);
            }
        }
    }
    out.sort();
    Ok(out)
}

/// Sorts names the way people number files: `2` before `10`.
pub fn natural_key(s: &str) -> (u64, String) {
    let digits: String = s.chars().take_while(|c| c.is_ascii_digit()).collect();
    (digits.parse().unwrap_or(u64::MAX), s.to_string())
}

/// The `key,value` lines of a small CSV (blank lines and `#` comments skipped, a first line
/// equal to `header` too), each with its 1-based line number; errors name the file and line.
pub fn read_pairs(path: &Path, header: &str) -> Result<Vec<(usize, String, String)>> {
    let text = std::fs::read_to_string(path).map_err(|e| DataError::io(path, e))?;
    let mut out = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') || (n == 0 && line.eq_ignore_ascii_case(header)) {
            continue;
        }
        let (k, v) = line.split_once(',').ok_or_else(|| parse_error(path, format!("line {}", n + 1), format!("expected `{header}`")))?;
        let (k, v) = (k.trim(), v.trim());
        if k.is_empty() || v.is_empty() {
            return Err(parse_error(path, format!("line {}", n + 1), format!("an empty field; expected `{header}`")));
        }
        out.push((n + 1, k.to_string(), v.to_string()));
    }
    Ok(out)
}

fn read_split_file(path: &Path) -> Result<BTreeMap<String, String>> {
    let mut out = BTreeMap::new();
    for (line, k, s) in read_pairs(path, "key,split")? {
        if !matches!(s.as_str(), "train" | "val" | "test") {
            return Err(parse_error(path, format!("line {line}"), format!("split {s:?} is not train, val or test")));
        }
        out.insert(k, s);
    }
    Ok(out)
}

fn persons_of(clips: &[RawClip]) -> BTreeSet<String> {
    clips.iter().filter_map(|c| c.person.clone()).collect()
}

/// Replaces the class list of `parsed` by the names in `path` (one per line, label order);
/// a clip whose label is not among them is an error naming the clip's source.
pub fn apply_class_list(parsed: &mut Parsed, path: &Path) -> Result<()> {
    let names = clip_list::read_class_list(path)?;
    if let Some(c) = parsed.clips.iter().find(|c| !names.contains(&c.label)) {
        return Err(DataError::Import(format!("{}: label {:?} is not in the class list {}", c.source, c.label, path.display())));
    }
    parsed.classes = names;
    Ok(())
}

/// What the split note says of a dataset without training clips.
pub const NO_TRAINING_SPLIT: &str =
    "no training clips: this dataset can only be evaluated or predicted with a run trained elsewhere, which brings its own normalization";

/// Fits normalization on the training split, where there is one (a dataset without it has none).
fn fit_if_trainable(dataset: &mut Dataset) -> Result<()> {
    if dataset.manifest.clips.iter().any(|c| c.split == "train") {
        dataset.fit_normalization(NormMode::PerChannel, "train")?;
    }
    Ok(())
}

/// Assigns splits, carves validation, fits normalization and builds the dataset in memory.
pub fn finish(parsed: Parsed, opts: &ImportOptions) -> Result<Imported> {
    let Parsed { name, description, fps, classes, clips, split, errors } = parsed;
    if !errors.is_empty() && !opts.skip_bad {
        return Err(DataError::BadFiles(errors.into_iter().map(|e| e.reason).collect()));
    }
    let skipped = errors;
    let built = (|| {
        if clips.is_empty() {
            return Err(DataError::Import("no clip could be imported".into()));
        }
        finish_clips(name, description, fps, classes, clips, split, opts)
    })();
    match built {
        Ok((dataset, split_note, absent_views)) => Ok(Imported { dataset, skipped, split_note, absent_views }),
        Err(e) => Err(with_skipped(e, &skipped)),
    }
}

/// The views of `clip` with at least one present joint.
fn present_views(clip: &RawClip) -> impl Iterator<Item = ViewKey> + '_ {
    clip.views.iter().filter(|(_, s)| s.conf().iter().any(|&c| c > 0.0)).map(|(k, _)| *k)
}

/// Removes from `views` the hand views no clip fills (`present` holds those some clip fills);
/// returns the removed keys. A body view no clip fills is an error.
fn drop_absent_views(views: &mut BTreeMap<ViewKey, ViewInfo>, present: &BTreeSet<ViewKey>) -> Result<Vec<ViewKey>> {
    let absent: Vec<ViewKey> = views.keys().filter(|k| !present.contains(k)).copied().collect();
    if let Some(b) = absent.iter().find(|k| k.part == skelfuse_core::Part::Body) {
        return Err(DataError::Import(format!("no clip has a present joint in its {b} view (every joint missing or zero)")));
    }
    for k in &absent {
        views.remove(k);
    }
    Ok(absent)
}

fn finish_clips(
    name: String,
    description: String,
    fps: f32,
    classes: Vec<String>,
    mut clips: Vec<RawClip>,
    split: SplitRule,
    opts: &ImportOptions,
) -> Result<(Dataset, String, Vec<ViewKey>)> {
    // Views must agree across clips.
    let mut views: BTreeMap<ViewKey, ViewInfo> = views_of(&clips[0]);
    for c in &clips {
        let these = views_of(c);
        if these != views {
            return Err(DataError::Import(format!(
                "{}: its views ({}) differ from the first clip's ({}: {})",
                c.source,
                describe_views(&these),
                clips[0].source,
                describe_views(&views)
            )));
        }
    }
    let present: BTreeSet<ViewKey> = clips.iter().flat_map(present_views).collect();
    let absent = drop_absent_views(&mut views, &present)?;
    for c in &mut clips {
        c.views.retain(|k, _| views.contains_key(k));
    }
    let frames: Vec<usize> = clips.iter().map(|c| c.views.values().next().map(|v| v.frames()).unwrap_or(0)).collect();
    let (assign, note) = plan_splits(&clips, &classes, split, opts)?;
    let (infos, persons) = clip_infos(&clips, &classes, assign, &frames);
    let data: Vec<ClipData> = clips.into_iter().map(|c| ClipData { views: c.views }).collect();
    let manifest = new_manifest(name, description, fps, classes, persons, views, infos);
    let mut dataset = Dataset::new(manifest, data)?;
    fit_if_trainable(&mut dataset)?;
    Ok((dataset, note, absent))
}

/// `body_2d coco_17 (image_pixels), ...`: each view with its layout and coordinate space.
fn describe_views(views: &BTreeMap<ViewKey, ViewInfo>) -> String {
    if views.is_empty() {
        return "no views".into();
    }
    views.iter().map(|(k, v)| format!("{k} {} ({:?})", v.layout, v.space)).collect::<Vec<_>>().join(", ")
}

/// `e`, followed by the files `--skip-bad` left out before it, each with its reason (an import
/// that fails after skipping says what it skipped).
fn with_skipped(e: DataError, skipped: &[Skipped]) -> DataError {
    if skipped.is_empty() {
        return e;
    }
    let list: Vec<String> = skipped.iter().map(|s| format!("\n  {}", s.reason)).collect();
    DataError::Import(format!("{e}\nskipped {} bad file(s) before that:{}", skipped.len(), list.concat()))
}

fn views_of(c: &RawClip) -> BTreeMap<ViewKey, ViewInfo> {
    c.views.iter().map(|(k, s)| (*k, ViewInfo { layout: s.layout, space: s.space })).collect()
}

fn new_manifest(
    name: String,
    description: String,
    fps: f32,
    classes: Vec<String>,
    persons: Vec<String>,
    views: BTreeMap<ViewKey, ViewInfo>,
    clips: Vec<ClipInfo>,
) -> Manifest {
    Manifest {
        format: String::new(),
        version: 0,
        name,
        description,
        fps,
        classes,
        persons,
        views,
        camera: None,
        clips,
        data_file: None,
        shards: Vec::new(),
        normalization: None,
        recordings: Vec::new(),
        recording_shards: Vec::new(),
        background: None,
    }
}

/// The manifest records of `clips` (metadata; their views are not read) with their splits, and
/// the persons they name.
fn clip_infos(clips: &[RawClip], classes: &[String], assign: Vec<String>, frames: &[usize]) -> (Vec<ClipInfo>, Vec<String>) {
    let class_index: BTreeMap<&str, usize> = classes.iter().enumerate().map(|(i, c)| (c.as_str(), i)).collect();
    let persons: Vec<String> = clips.iter().filter_map(|c| c.person.clone()).collect::<BTreeSet<_>>().into_iter().collect();
    let infos = clips
        .iter()
        .zip(assign)
        .zip(frames)
        .map(|((c, s), &frames)| ClipInfo {
            recording: c.origin.as_ref().map(|o| o.recording.clone()),
            start_frame: c.origin.as_ref().map(|o| o.start),
            id: c.id.clone(),
            label: class_index[c.label.as_str()],
            person: c.person.clone().unwrap_or_else(|| "unknown".into()),
            split: s,
            frames,
            source: c.source.clone(),
        })
        .collect();
    let persons = if persons.is_empty() { vec!["unknown".to_string()] } else { persons };
    (infos, persons)
}

/// The manifest records of `recordings`: each takes the split its format gave it, else the split
/// most of its clips got (the earliest such split on a tie; where it has no clip, that of a clip
/// of its person, else `train`), and its labels as class indices (a label the classes lack is background).
fn recording_infos(recordings: &[RawRecording], clips: &[RawClip], assign: &[String], classes: &[String]) -> Vec<crate::manifest::RecordingInfo> {
    let class_index: BTreeMap<&str, usize> = classes.iter().enumerate().map(|(i, c)| (c.as_str(), i)).collect();
    // Each recording's clips' splits, counted in the order they first appear.
    let mut by_recording: BTreeMap<&str, Vec<(&str, usize)>> = BTreeMap::new();
    for (c, s) in clips.iter().zip(assign) {
        if let Some(o) = &c.origin {
            let votes = by_recording.entry(o.recording.as_str()).or_default();
            match votes.iter_mut().find(|(v, _)| *v == s.as_str()) {
                Some(v) => v.1 += 1,
                None => votes.push((s.as_str(), 1)),
            }
        }
    }
    recordings
        .iter()
        .map(|r| {
            let votes = by_recording.get(r.id.as_str()).map_or(&[][..], Vec::as_slice);
            let best = votes.iter().fold(None, |b: Option<(&str, usize)>, &(s, n)| match b {
                Some((_, bn)) if bn >= n => b,
                _ => Some((s, n)),
            });
            let split = match (&r.split, best) {
                (Some(s), _) => s.clone(),
                (None, Some((s, _))) => s.to_string(),
                (None, None) => {
                    clips.iter().zip(assign).find(|(c, _)| c.person.is_some() && c.person == r.person).map_or("train".to_string(), |(_, s)| s.clone())
                }
            };
            let labels: Vec<Option<usize>> = r.labels.iter().map(|l| l.as_deref().and_then(|n| class_index.get(n).copied())).collect();
            crate::manifest::RecordingInfo {
                id: r.id.clone(),
                person: r.person.clone().unwrap_or_else(|| "unknown".into()),
                split,
                frames: labels.len(),
                source: r.source.clone(),
                labels: crate::manifest::RecordingInfo::runs_of(&labels),
            }
        })
        .collect()
}

/// Checks labels and ids of `clips` (their metadata only) and assigns each a split by `split`
/// (or the custom split file), carving validation where there is none; returns the splits and
/// how they were made.
fn plan_splits(clips: &[RawClip], classes: &[String], split: SplitRule, opts: &ImportOptions) -> Result<(Vec<String>, String)> {
    let class_index: BTreeMap<&str, usize> = classes.iter().enumerate().map(|(i, c)| (c.as_str(), i)).collect();
    for c in clips {
        if !class_index.contains_key(c.label.as_str()) {
            return Err(DataError::Import(format!("{}: label {:?} is not in the class list", c.source, c.label)));
        }
    }
    let mut ids = BTreeSet::new();
    for c in clips {
        if !ids.insert(c.id.as_str()) {
            return Err(DataError::Import(format!("clip id {} occurs twice (second: {})", c.id, c.source)));
        }
    }

    let mut rng = ChaCha8Rng::seed_from_u64(opts.seed ^ 0x494d_504f_5254);
    let mut assign: Vec<String> = vec![String::new(); clips.len()];
    let note;
    match (&opts.split_file, split) {
        (Some(path), _) => {
            let map = read_split_file(path)?;
            for (i, c) in clips.iter().enumerate() {
                let s = map.get(&c.id).or_else(|| c.origin.as_ref().and_then(|o| map.get(&o.recording))).or_else(|| c.person.as_ref().and_then(|p| map.get(p)));
                assign[i] = s.cloned().ok_or_else(|| parse_error(path, "keys", format!("neither clip {} nor its recording or person is listed", c.id)))?;
            }
            note = format!("custom split from {}", path.display());
        }
        (None, SplitRule::TestPersons(test)) => {
            for (i, c) in clips.iter().enumerate() {
                let p = c.person.as_deref().unwrap_or("");
                assign[i] = if test.contains(p) { "test" } else { "train" }.to_string();
            }
            note = format!("test persons {}", test.iter().cloned().collect::<Vec<_>>().join(" "));
        }
        (None, SplitRule::PerClip(map)) => {
            for (i, c) in clips.iter().enumerate() {
                assign[i] = map.get(&c.id).cloned().unwrap_or_else(|| "train".into());
            }
            note = "the dataset's own train/test split".into();
        }
        (None, SplitRule::PersonRandom) if persons_of(clips).len() >= 3 => {
            let persons: Vec<String> = persons_of(clips).into_iter().collect();
            let map = crate::split::person_split(&persons, opts.seed, crate::split::SplitFractions::default());
            for (i, c) in clips.iter().enumerate() {
                assign[i] = map[c.person.as_deref().unwrap_or("")].clone();
            }
            note = format!("seeded person-disjoint split (seed {})", opts.seed);
        }
        (None, SplitRule::PerClassRandom | SplitRule::PersonRandom) => {
            for k in 0..classes.len() {
                let mut members: Vec<usize> = (0..clips.len()).filter(|&i| class_index[clips[i].label.as_str()] == k).collect();
                members.shuffle(&mut rng);
                let n = members.len();
                let n_test = ((n as f32 * 0.15).round() as usize).min(n.saturating_sub(1));
                let n_val = ((n as f32 * 0.15).round() as usize).min(n.saturating_sub(1 + n_test));
                for (r, &i) in members.iter().enumerate() {
                    assign[i] = if r < n_test {
                        "test"
                    } else if r < n_test + n_val {
                        "val"
                    } else {
                        "train"
                    }
                    .to_string();
                }
            }
            note = format!("too few person ids: seeded per-class split of clips (70/15/15, seed {}), not person-disjoint", opts.seed);
        }
    }
    // Carve validation out of the training persons where there is none.
    let mut note = note;
    if !assign.iter().any(|s| s == "val") && assign.iter().any(|s| s == "train") {
        let mut train_persons: Vec<String> =
            clips.iter().zip(&assign).filter(|(_, s)| *s == "train").filter_map(|(c, _)| c.person.clone()).collect::<BTreeSet<_>>().into_iter().collect();
        if train_persons.len() >= 2 {
            train_persons.shuffle(&mut rng);
            let n = ((train_persons.len() as f32 * opts.val_fraction).round() as usize).clamp(1, train_persons.len() - 1);
            let val: BTreeSet<String> = train_persons[..n].iter().cloned().collect();
            for (c, s) in clips.iter().zip(assign.iter_mut()) {
                if *s == "train" && c.person.as_ref().is_some_and(|p| val.contains(p)) {
                    *s = "val".into();
                }
            }
            note.push_str(&format!("; validation persons {} (seeded from the training persons)", val.into_iter().collect::<Vec<_>>().join(" ")));
        } else {
            let mut train: Vec<usize> = (0..clips.len()).filter(|&i| assign[i] == "train").collect();
            train.shuffle(&mut rng);
            let n = (train.len() as f32 * opts.val_fraction).round() as usize;
            for &i in &train[..n.min(train.len().saturating_sub(1))] {
                assign[i] = "val".into();
            }
            note.push_str("; validation: a seeded share of the training clips (one training person)");
        }
    }
    if !assign.iter().any(|s| s == "train") {
        // Recordings to evaluate a run trained elsewhere on (eval, predict): no normalization of
        // their own is fitted (a run brings its own).
        note.push_str(&format!("; {NO_TRAINING_SPLIT}"));
    }

    Ok((assign, note))
}

/// Runs a streaming parser into memory: its clips end up in [`Parsed::clips`].
pub fn collect(parse: &mut dyn FnMut(&mut dyn ClipSink) -> Result<Parsed>) -> Result<Parsed> {
    let mut clips = Vec::new();
    let mut parsed = parse(&mut clips)?;
    parsed.clips = clips;
    Ok(parsed)
}

/// Where a format parser puts each clip as it is made: a `Vec` (in memory), or a
/// [`ShardSink`], which writes the clip's data to shard files at once and keeps its metadata.
pub trait ClipSink {
    fn push(&mut self, clip: RawClip) -> Result<()>;
    /// Keeps a continuous recording whole (a format that has them pushes each after its clips);
    /// a sink that keeps clips only ignores it.
    fn push_recording(&mut self, recording: RawRecording) -> Result<()> {
        let _ = recording;
        Ok(())
    }
}

impl ClipSink for Vec<RawClip> {
    fn push(&mut self, clip: RawClip) -> Result<()> {
        Vec::push(self, clip);
        Ok(())
    }
}

/// Streams clips into shard files of a dataset directory being built: memory holds the clip
/// being written and every clip's metadata (a few hundred bytes each), never the recordings'
/// data. Hands, where given, are attached to each clip on its way in.
pub struct ShardSink {
    dir: PathBuf,
    shard_bytes: u64,
    hands: Option<hands::HandAttacher>,
    writer: Option<ShardWriter>,
    views: Option<(BTreeMap<ViewKey, ViewInfo>, String)>,
    /// The clips written, in order, with their views left out.
    clips: Vec<RawClip>,
    frames: Vec<usize>,
    /// Clips the hand attacher skipped.
    errors: Vec<Skipped>,
    /// Views some written clip fills (has a present joint in).
    present: BTreeSet<ViewKey>,
    progress: Option<Box<dyn FnMut(usize)>>,
    /// The recordings' shards and the recordings written, with their views left out.
    recording_writer: Option<ShardWriter>,
    recordings: Vec<RawRecording>,
}

impl ShardSink {
    /// A sink writing shards of at most `shard_bytes` into `dir` (which must exist).
    pub fn new(dir: &Path, shard_bytes: u64, hands: Option<hands::HandAttacher>) -> Self {
        Self {
            dir: dir.to_path_buf(),
            shard_bytes,
            hands,
            writer: None,
            views: None,
            clips: Vec::new(),
            frames: Vec::new(),
            errors: Vec::new(),
            present: BTreeSet::new(),
            progress: None,
            recording_writer: None,
            recordings: Vec::new(),
        }
    }

    /// Calls `f` with the number of clips written after each clip.
    pub fn with_progress(mut self, f: impl FnMut(usize) + 'static) -> Self {
        self.progress = Some(Box::new(f));
        self
    }

    /// Clips written so far.
    pub fn len(&self) -> usize {
        self.clips.len()
    }

    pub fn is_empty(&self) -> bool {
        self.clips.is_empty()
    }
}

impl ShardSink {
    /// Takes the first clip's (or recording's) views as the dataset's; refuses others.
    fn check_views(&mut self, clip: &RawClip) -> Result<()> {
        let views = views_of(clip);
        match &self.views {
            None => {
                self.writer = Some(ShardWriter::new(&self.dir, views.clone(), self.shard_bytes));
                self.views = Some((views, clip.source.clone()));
            }
            Some((v, first)) if *v != views => {
                return Err(DataError::Import(format!(
                    "{}: its views ({}) differ from the first clip's ({first}: {})",
                    clip.source,
                    describe_views(&views),
                    describe_views(v)
                )));
            }
            Some(_) => {}
        }
        Ok(())
    }
}

impl ClipSink for ShardSink {
    fn push_recording(&mut self, rec: RawRecording) -> Result<()> {
        let RawRecording { id, person, source, labels, background, split, views } = rec;
        // Hands are attached as to a clip that starts at the recording's first frame.
        let as_clip = RawClip {
            id: id.clone(),
            label: String::new(),
            person: person.clone(),
            source: source.clone(),
            origin: Some(Origin { recording: id.clone(), start: 0 }),
            views,
        };
        let as_clip = match &mut self.hands {
            Some(h) => match h.attach(as_clip, &mut self.errors)? {
                Some(c) => c,
                None => return Ok(()),
            },
            None => as_clip,
        };
        self.check_views(&as_clip)?;
        let frames = as_clip.views.values().next().map(|v| v.frames()).unwrap_or(0);
        if frames != labels.len() {
            return Err(DataError::Import(format!("{source}: {} frame labels for {frames} frames", labels.len())));
        }
        let views = self.views.as_ref().map(|(v, _)| v.clone()).expect("set by check_views");
        let dir = self.dir.clone();
        let shard_bytes = self.shard_bytes;
        let writer = self.recording_writer.get_or_insert_with(|| ShardWriter::named(&dir, "recordings", views, shard_bytes));
        let info =
            crate::manifest::RecordingInfo { id: id.clone(), person: String::new(), split: String::new(), frames, source: source.clone(), labels: Vec::new() };
        writer.push(&info, &ClipData { views: as_clip.views })?;
        self.recordings.push(RawRecording { id, person, source, labels, background, split, views: BTreeMap::new() });
        Ok(())
    }

    fn push(&mut self, clip: RawClip) -> Result<()> {
        let clip = match &mut self.hands {
            Some(h) => match h.attach(clip, &mut self.errors)? {
                Some(c) => c,
                None => return Ok(()),
            },
            None => clip,
        };
        self.check_views(&clip)?;
        let frames = clip.views.values().next().map(|v| v.frames()).unwrap_or(0);
        self.present.extend(present_views(&clip));
        let RawClip { id, label, person, source, origin, views } = clip;
        let info = ClipInfo {
            id: id.clone(),
            label: 0,
            person: String::new(),
            split: String::new(),
            frames,
            source: source.clone(),
            recording: None,
            start_frame: None,
        };
        self.writer.as_mut().expect("made with the first clip").push(&info, &ClipData { views })?;
        self.clips.push(RawClip { id, label, person, source, origin, views: BTreeMap::new() });
        self.frames.push(frames);
        if let Some(f) = &mut self.progress {
            f(self.clips.len());
        }
        Ok(())
    }
}

/// Imports into a new dataset directory `out` in bounded memory: `parse` streams its clips into
/// a [`ShardSink`] (the shards go to a temporary sibling of `out`); `relabel` replaces the class
/// list as [`apply_class_list`] does; then splits are assigned from the clips' metadata,
/// normalization is fitted reading the written training clips back one at a time, the manifest
/// is written and the directory renamed into place. A failure at any point leaves `out` as it
/// was and removes the temporary directory.
pub fn import_streaming(
    out: &Path,
    force: bool,
    opts: &ImportOptions,
    hands: Option<&Path>,
    relabel: Option<&Path>,
    progress: Option<Box<dyn FnMut(usize)>>,
    parse: &mut dyn FnMut(&mut dyn ClipSink) -> Result<Parsed>,
) -> Result<Imported> {
    check_out(out, force)?;
    let hands = hands.map(hands::HandAttacher::open).transpose()?;
    let (parent, tmp) = partial_dir(out)?;
    let _ = std::fs::remove_dir_all(&tmp);
    std::fs::create_dir_all(&tmp).map_err(|e| DataError::io(&tmp, e))?;
    let result = (|| {
        let mut sink = ShardSink::new(&tmp, opts.shard_bytes, hands);
        sink.progress = progress;
        let mut parsed = parse(&mut sink)?;
        let ShardSink { writer, views, clips, frames, errors, present, recording_writer, recordings, .. } = sink;
        parsed.clips = clips;
        parsed.errors.extend(errors);
        if let Some(path) = relabel {
            apply_class_list(&mut parsed, path)?;
        }
        let Parsed { name, description, fps, classes, clips, split, errors } = parsed;
        if !errors.is_empty() && !opts.skip_bad {
            return Err(DataError::BadFiles(errors.into_iter().map(|e| e.reason).collect()));
        }
        let placed = (|| {
            let (Some(writer), Some((views, _))) = (writer, views) else {
                return Err(DataError::Import("no clip could be imported".into()));
            };
            let mut kept = views.clone();
            let absent = drop_absent_views(&mut kept, &present)?;
            let (assign, note) = plan_splits(&clips, &classes, split, opts)?;
            let recording_infos = recording_infos(&recordings, &clips, &assign, &classes);
            let (infos, persons) = clip_infos(&clips, &classes, assign, &frames);
            drop(clips);
            let mut manifest = new_manifest(name, description, fps, classes, persons, views, infos);
            manifest.format = crate::dataset::FORMAT.to_string();
            manifest.version = crate::dataset::VERSION;
            manifest.shards = writer.finish()?;
            if let Some(w) = recording_writer {
                manifest.recording_shards = w.finish()?;
                manifest.recordings = recording_infos;
                manifest.background = recordings.iter().find_map(|r| r.background.clone());
            }
            let mpath = tmp.join(crate::dataset::MANIFEST);
            let write = |m: &Manifest| {
                skelfuse_core::io::write_atomic(&mpath, serde_json::to_string_pretty(m).expect("manifest serializes").as_bytes())
                    .map_err(|e| DataError::io(&mpath, e))
            };
            write(&manifest)?;
            let mut dataset = Dataset::open(&tmp)?;
            if !absent.is_empty() {
                // Rewrite the shards without the views no clip fills (rare: one more pass).
                dataset.manifest.views = kept;
                dataset.save_sharded(&tmp, true, opts.shard_bytes)?;
                dataset = Dataset::open(&tmp)?;
            }
            fit_if_trainable(&mut dataset)?;
            write(&dataset.manifest)?;
            Ok((note, absent))
        })();
        match placed {
            Ok((note, absent)) => Ok((errors, note, absent)),
            Err(e) => Err(with_skipped(e, &errors)),
        }
    })();
    let placed = result.and_then(|r| place(&parent, &tmp, out).map(|()| r));
    match placed {
        Ok((skipped, split_note, absent_views)) => Ok(Imported { dataset: Dataset::open(out)?, skipped, split_note, absent_views }),
        Err(e) => {
            let _ = std::fs::remove_dir_all(&tmp);
            Err(e)
        }
    }
}

/// The parent of `out` (created) and the temporary sibling a new `out` is built in.
fn partial_dir(out: &Path) -> Result<(PathBuf, PathBuf)> {
    let parent = out.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new(".")).to_path_buf();
    std::fs::create_dir_all(&parent).map_err(|e| DataError::io(&parent, e))?;
    let base = out.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_else(|| "dataset".into());
    let tmp = parent.join(format!(".{base}.partial-{}", std::process::id()));
    Ok((parent, tmp))
}

/// Renames the finished `tmp` to `out`, replacing an existing `out` only once `tmp` is complete.
fn place(parent: &Path, tmp: &Path, out: &Path) -> Result<()> {
    if out.exists() {
        let base = out.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_else(|| "dataset".into());
        let old = parent.join(format!(".{base}.old-{}", std::process::id()));
        std::fs::rename(out, &old).map_err(|e| DataError::io(out, e))?;
        std::fs::rename(tmp, out).map_err(|e| DataError::io(out, e))?;
        let _ = std::fs::remove_dir_all(&old);
    } else {
        std::fs::rename(tmp, out).map_err(|e| DataError::io(out, e))?;
    }
    Ok(())
}

/// Fails early when `out` already holds something and `force` is not set.
pub fn check_out(out: &Path, force: bool) -> Result<()> {
    if out.exists() && !force {
        let empty = std::fs::read_dir(out).map(|mut d| d.next().is_none()).unwrap_or(false);
        if !empty {
            return Err(DataError::Exists(out.to_path_buf()));
        }
    }
    Ok(())
}

/// Writes `ds` as a new directory `out`: built in a sibling temporary directory, then renamed
/// into place (an existing `out` is replaced only with `force`).
pub fn write_new(ds: &Dataset, out: &Path, force: bool) -> Result<()> {
    check_out(out, force)?;
    let (parent, tmp) = partial_dir(out)?;
    let _ = std::fs::remove_dir_all(&tmp);
    let result = ds.save(&tmp, false).and_then(|()| place(&parent, &tmp, out));
    if result.is_err() {
        let _ = std::fs::remove_dir_all(&tmp);
    }
    result
}
