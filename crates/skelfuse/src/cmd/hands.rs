//! `skelfuse hands`: hand skeletons for frames, written as JSON lines: one recording (`--frames`),
//! or a set of recordings into a folder, resumable and fanned out over Slurm (`--videos`).

use anyhow::{bail, Context, Result};
use clap::Args;
use clap::ValueEnum;
use image::RgbImage;
use serde::Deserialize;
use skelfuse_hands::estimator::{place_in_body, RuntimeChoice};
use skelfuse_hands::pipeline::Options;
use skelfuse_hands::recordings::{decoded, frame_count, frame_error, map_frames, Source};
use skelfuse_hands::runtime::{default_dir, Variant};
use skelfuse_hands::select::{fill_missing, BodyWrists, FrameHands, Hand};
use std::path::{Path, PathBuf};
use std::time::Instant;

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum HandModelArg {
    Full,
    Lite,
}

impl HandModelArg {
    pub fn name(self) -> &'static str {
        match self {
            HandModelArg::Full => "full",
            HandModelArg::Lite => "lite",
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum HandRuntimeArg {
    /// ONNX Runtime where this build has it and ORT_DYLIB_PATH names a loadable library, else
    /// tract (where this build has it).
    Auto,
    Tract,
    Ort,
}

impl HandRuntimeArg {
    pub fn name(self) -> &'static str {
        match self {
            HandRuntimeArg::Auto => "auto",
            HandRuntimeArg::Tract => "tract",
            HandRuntimeArg::Ort => "ort",
        }
    }
}

#[derive(Debug, Args)]
pub struct HandsArgs {
    /// Frames of one recording: a folder of images (PNG/JPEG, in name order) or a video file
    /// (decoded with ffmpeg, which must be installed, and streamed: no frame stored on disk).
    #[arg(long, required_unless_present = "videos", conflicts_with = "videos")]
    pub frames: Option<PathBuf>,
    /// Many recordings: a folder of videos and/or frame folders, or a text file listing them
    /// (one path per line, relative to the file's folder). Each gets OUT/NAME.jsonl, written
    /// whole when the recording is done; recordings whose output exists are skipped, so a
    /// killed run continues where it stopped.
    #[arg(long, value_name = "DIR|LIST")]
    pub videos: Option<PathBuf>,
    /// Body skeletons, one JSON object per line and frame:
    /// {"left": [x, y], "right": [x, y], "left_3d": [x, y, z], "right_3d": [x, y, z], "unit": "mm"}
    /// (wrists in pixels of the frame; optional 3D wrists, unit "m" or "mm", to move the world
    /// landmarks into the body's frame; null for a missing joint), line k for frame k. Or
    /// DATASET_DIR#CLIP_ID: the wrists of a dataset clip's body_2d (and body_3d) view, by the
    /// recording's frame numbers (a video's from 0, frame files' those in their names; frame
    /// files without numbers are the clip's own frames). With --videos: a folder of NAME.jsonl
    /// body files, or a dataset directory (the wrists of its clips, by recording and frame
    /// number). Frames no clip covers are not searched. Without it, every whole frame is
    /// searched and the model's handedness gives the side.
    #[arg(long)]
    pub body: Option<String>,
    /// Output: a JSON-lines file (one object per frame) with --frames, a folder with --videos.
    #[arg(long)]
    pub out: PathBuf,
    /// Frames processed at the same time (0: one per core); the output is in frame order.
    /// With tracking, frame files are decoded ahead on these threads (a video by ffmpeg) and
    /// estimated in order.
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
    /// Track hands from frame to frame as MediaPipe's video mode does: each hand is looked for
    /// where its landmarks were in the previous frame, and palms are detected only while fewer
    /// than two hands are tracked. Default: on for video files, off for folders of images
    /// (pass it for a folder of consecutive frames).
    #[arg(long, conflicts_with = "no_tracking")]
    pub tracking: bool,
    /// Detect palms in every frame on its own (MediaPipe's static image mode), also for videos.
    #[arg(long)]
    pub no_tracking: bool,
    /// With --videos: process only recording INDEX (0-based, in list order); what one task of
    /// the Slurm job array does.
    #[arg(long, value_name = "INDEX", requires = "videos", conflicts_with = "emit_slurm")]
    pub only: Option<usize>,
    /// With --videos: write a Slurm job-array script to FILE (one task per recording, with this
    /// command's options) instead of estimating. Submit it with `bash FILE`.
    #[arg(long, value_name = "FILE", requires = "videos")]
    pub emit_slurm: Option<PathBuf>,
    /// Extra `#SBATCH` option for the emitted script, e.g. `--sbatch=--time=04:00:00`
    /// (repeatable).
    #[arg(long, value_name = "OPTION", allow_hyphen_values = true, requires = "emit_slurm")]
    pub sbatch: Vec<String>,
    /// With --videos: a recording with a corrupt frame or video (or a missing body file) is
    /// reported with its name and frame and skipped; the others go on.
    #[arg(long, requires = "videos")]
    pub skip_bad: bool,
    /// With --videos: recordings estimated at the same time (0: one per core where recordings
    /// are tracked, whose frames go one after another, else 1, since static frames are already
    /// in flight --threads at a time). With at least one per core, each recording runs its
    /// models one after the other (below that, a recording's independent model runs go side by
    /// side). Each recording's output is the same at any value.
    #[arg(long, value_name = "N", default_value_t = 0, requires = "videos")]
    pub recordings: usize,
    /// Side in pixels of the square patch searched around each body wrist.
    #[arg(long, default_value_t = skelfuse_hands::estimator::DEFAULT_CROP)]
    pub crop: u32,
    /// Farthest a hand's wrist may be from the body's wrist, in pixels, to be kept.
    #[arg(long, default_value_t = skelfuse_hands::estimator::DEFAULT_MAX_DIST)]
    pub max_dist: f32,
    #[arg(long, value_enum, default_value_t = HandModelArg::Full)]
    pub model: HandModelArg,
    /// Folder of the converted models (default: $SKELFUSE_HAND_MODELS, else ~/.cache/skelfuse/hand-models).
    #[arg(long)]
    pub models: Option<PathBuf>,
    /// Inference library: ort (ONNX Runtime, about 2x faster; needs ORT_DYLIB_PATH naming
    /// libonnxruntime.so, e.g. from the PyPI onnxruntime wheel's onnxruntime/capi/, and a build
    /// with the default feature `ort`) or tract (pure Rust, nothing to install; a build with the
    /// optional feature `tract`); auto takes ort where it loads, else tract where built.
    #[arg(long, value_enum, default_value_t = HandRuntimeArg::Auto)]
    pub runtime: HandRuntimeArg,
    /// The frames are mirrored (selfie camera): keep MediaPipe's handedness labels.
    #[arg(long)]
    pub mirrored: bool,
    /// Do not fill a missing hand from the most recent earlier frame.
    #[arg(long)]
    pub no_fill: bool,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

/// One line of a body JSON-lines file.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct BodyLine {
    #[serde(default)]
    left: Option<[f32; 2]>,
    #[serde(default)]
    right: Option<[f32; 2]>,
    #[serde(default)]
    left_3d: Option<[f32; 3]>,
    #[serde(default)]
    right_3d: Option<[f32; 3]>,
    /// Unit of the 3D wrists: "m" (default) or "mm".
    #[serde(default)]
    unit: Option<String>,
}

fn read_body_lines(path: &Path) -> Result<Vec<BodyWrists>> {
    let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let mut out = Vec::new();
    for (k, line) in text.lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let b: BodyLine = serde_json::from_str(line).with_context(|| format!("{}: line {}", path.display(), k + 1))?;
        let f = match b.unit.as_deref() {
            None | Some("m") => 1.0,
            Some("mm") => 1e-3,
            Some(u) => bail!("{}: line {}: unit {u:?} is not m or mm", path.display(), k + 1),
        };
        let finite =
            b.left.iter().flatten().chain(b.right.iter().flatten()).chain(b.left_3d.iter().flatten()).chain(b.right_3d.iter().flatten()).all(|v| v.is_finite());
        if !finite {
            bail!("{}: line {}: a wrist coordinate is not finite", path.display(), k + 1);
        }
        let m = |p: Option<[f32; 3]>| p.map(|p| [p[0] * f, p[1] * f, p[2] * f]);
        out.push(BodyWrists { left: b.left, right: b.right, left_3d: m(b.left_3d), right_3d: m(b.right_3d) });
    }
    Ok(out)
}

/// The wrists of a dataset clip `DATASET_DIR#CLIP_ID`: body_2d in pixels, body_3d (if
/// stored) in metres. A video, and frame files with numbers in their names, are the
/// recording: frame number n has the clip's frame n - start_frame (frames outside the clip are
/// not searched). Frame files without numbers are the clip's own frames, one per clip frame.
fn body_from_clip(spec: &str, source: &Source) -> Result<Body> {
    let (dir, clip) = spec.split_once('#').context("--body DATASET_DIR#CLIP_ID")?;
    let ds = skelfuse_data::Dataset::open(Path::new(dir))?;
    let i = ds.find_clip(clip)?;
    let wrists = wrists_of_clip(&ds, i, spec)?;
    let numbers = source.file_numbers();
    if source.known_len().is_some() && numbers.is_none() {
        return Ok(Body::positional(wrists, spec));
    }
    let start = ds.manifest.clips[i].start_frame.unwrap_or(0);
    let span = (start, start + wrists.len().saturating_sub(1));
    let mut at = vec![BodyWrists::default(); start];
    at.extend(wrists);
    Ok(Body::numbered(at, spec, numbers, Some(span)))
}

/// The wrists of clip `i` of `ds` in every frame (`spec` names it in errors).
fn wrists_of_clip(ds: &skelfuse_data::Dataset, i: usize, spec: &str) -> Result<Vec<BodyWrists>> {
    use skelfuse_core::{CoordSpace, Part};
    use skelfuse_data::dataset::ViewKey;
    let views = ds.clip_data(i)?.views;
    let v2 = views.get(&ViewKey::new(Part::Body, 2)).with_context(|| format!("{spec}: the clip has no body_2d view (wrists in pixels are needed)"))?;
    if !matches!(v2.space, CoordSpace::ImagePixels { .. }) {
        bail!("{spec}: body_2d is not in image pixels ({:?})", v2.space);
    }
    let (lw, rw) = v2.layout.layout().wrists.with_context(|| format!("{spec}: layout {} has no wrists", v2.layout))?;
    let v3 = views.get(&ViewKey::new(Part::Body, 3)).filter(|v| matches!(v.space, CoordSpace::Camera { .. }));
    let joint2 = |t: usize, j: usize| -> Option<[f32; 2]> {
        let k = t * v2.joints() + j;
        (v2.conf()[k] > 0.0).then(|| [v2.coords()[k * 2], v2.coords()[k * 2 + 1]])
    };
    let joint3 = |t: usize, j: usize| -> Option<[f32; 3]> {
        let v = v3?;
        let CoordSpace::Camera { unit } = v.space else { return None };
        let k = t * v.joints() + j;
        let f = unit.to_metres();
        (v.conf()[k] > 0.0).then(|| [v.coords()[k * 3] * f, v.coords()[k * 3 + 1] * f, v.coords()[k * 3 + 2] * f])
    };
    Ok((0..v2.frames()).map(|t| BodyWrists { left: joint2(t, lw), right: joint2(t, rw), left_3d: joint3(t, lw), right_3d: joint3(t, rw) }).collect())
}

/// A recording's body wrists, frame by frame.
struct Body {
    wrists: Vec<BodyWrists>,
    /// Where they come from (errors name it).
    from: String,
    index: Index,
    none: BodyWrists,
}

/// How a recording's frames find their wrists.
enum Index {
    /// Frame t (in file or video order) has `wrists[t]`, one per frame (body lines).
    Position,
    /// `wrists` is indexed by the recording's frame numbers (a dataset's clips): frame t's
    /// number is `numbers[t]` (frame files named with numbers) or t (a video; files without
    /// numbers). Frames without wrists are not searched; `span`: the one clip's frames, at
    /// least one of which the recording must have.
    Number { numbers: Option<Vec<u64>>, span: Option<(usize, usize)> },
}

impl Body {
    fn positional(wrists: Vec<BodyWrists>, from: impl Into<String>) -> Self {
        Self { wrists, from: from.into(), index: Index::Position, none: BodyWrists::default() }
    }

    fn numbered(wrists: Vec<BodyWrists>, from: impl Into<String>, numbers: Option<Vec<u64>>, span: Option<(usize, usize)>) -> Self {
        Self { wrists, from: from.into(), index: Index::Number { numbers, span }, none: BodyWrists::default() }
    }

    /// Frame `t`'s number in the recording.
    fn number(&self, t: usize) -> usize {
        match &self.index {
            Index::Number { numbers: Some(n), .. } => n.get(t).map_or(t, |&n| n as usize),
            _ => t,
        }
    }

    /// Frame `t`'s wrists.
    fn at(&self, t: usize) -> std::result::Result<&BodyWrists, String> {
        match &self.index {
            Index::Position => self.wrists.get(t).ok_or_else(|| format!("no body skeleton for it ({} has {})", self.from, self.wrists.len())),
            Index::Number { .. } => Ok(self.wrists.get(self.number(t)).unwrap_or(&self.none)),
        }
    }

    /// That a recording of `n` frames has a body skeleton for each, and no more (body lines),
    /// or at least one frame of the clip (one dataset clip).
    fn check(&self, recording: &str, n: usize) -> Result<()> {
        match &self.index {
            Index::Position if self.wrists.len() != n => bail!("{recording}: {n} frames but {} body skeletons in {}", self.wrists.len(), self.from),
            Index::Number { span: Some((first, last)), numbers } => {
                if !(0..n).any(|t| (*first..=*last).contains(&self.number(t))) {
                    let (a, b) = (self.number(0), self.number(n.saturating_sub(1)));
                    let how = if numbers.is_some() { "by the numbers in their names" } else { "from 0, as a video's are" };
                    bail!("{recording}: none of its {n} frames (numbered {how}: {a}-{b}) is in {}'s frames {first}-{last}", self.from);
                }
                Ok(())
            }
            _ => Ok(()),
        }
    }
}

/// Frame `t`'s body wrists, where there is a body.
fn wrists_at<'b>(body: Option<&'b Body>, recording: &str, t: usize, place: &Path) -> Result<Option<&'b BodyWrists>> {
    Ok(body.map(|b| b.at(t).map_err(|e| frame_error(recording, t, place, e))).transpose()?)
}

/// What every frame of a run is estimated with.
struct Estimator {
    est: skelfuse_hands::estimator::Estimator,
    fill: bool,
    threads: usize,
}

/// How a recording is read: every frame on its own, or tracked (video mode).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Mode {
    Static,
    Tracking,
}

impl Estimator {
    /// Frame `t`'s record: the hands, in the body's frame where 3D wrists are given.
    /// `numbers`: the frame files' numbers ([`Source::file_numbers`]), else t is the number.
    fn record(
        recording: &str,
        t: usize,
        source: &Source,
        numbers: &Option<Vec<u64>>,
        img: &RgbImage,
        hands: Vec<Hand>,
        wrists: Option<&BodyWrists>,
    ) -> Result<FrameHands> {
        let (world_frame, hands) = place_in_body(hands, wrists).map_err(|e| frame_error(recording, t, source.place(t), e))?;
        let number = Some(numbers.as_ref().map_or(t as u64, |n| n[t]));
        Ok(FrameHands { frame: source.frame_name(t), number, width: img.width(), height: img.height(), world_frame, hands })
    }

    /// Every frame of a recording, in frame order; the first bad frame (in frame order) ends it
    /// with its error, as does a body without a skeleton for every frame. Static: `threads`
    /// frames in flight. Tracking: frames are estimated one after the other, each from the one
    /// before, with the next ones decoded ahead (frame files on `threads - 1` threads, at least
    /// one; a video by ffmpeg).
    fn recording(&self, recording: &str, source: &Source, body: Option<&Body>, mode: Mode, bar: &indicatif::ProgressBar) -> Result<Vec<FrameHands>> {
        let numbers = source.file_numbers();
        let mut frames = match mode {
            Mode::Static => self.parallel(recording, source, &numbers, body, bar)?,
            Mode::Tracking => self.tracked(recording, source, &numbers, body, bar)?,
        };
        if frames.is_empty() {
            bail!("{recording}: no frames in {}", source.place(0).display());
        }
        if let Some(b) = body {
            b.check(recording, frames.len())?;
        }
        if self.fill {
            fill_missing(&mut frames);
        }
        Ok(frames)
    }

    fn parallel(
        &self,
        recording: &str,
        source: &Source,
        numbers: &Option<Vec<u64>>,
        body: Option<&Body>,
        bar: &indicatif::ProgressBar,
    ) -> Result<Vec<FrameHands>> {
        map_frames(recording, source, self.threads, |t, img| -> Result<FrameHands> {
            let wrists = wrists_at(body, recording, t, source.place(t))?;
            let hands = self.est.hands(&img, None, wrists, None)?;
            let r = Self::record(recording, t, source, numbers, &img, hands, wrists);
            bar.inc(1);
            r
        })
    }

    fn tracked(
        &self,
        recording: &str,
        source: &Source,
        numbers: &Option<Vec<u64>>,
        body: Option<&Body>,
        bar: &indicatif::ProgressBar,
    ) -> Result<Vec<FrameHands>> {
        std::thread::scope(|scope| -> Result<Vec<FrameHands>> {
            // Frame files decoded ahead on `threads - 1` threads (at least one), a video by ffmpeg.
            let decoded = decoded(scope, recording, source, self.threads.saturating_sub(1))?;
            // A frame past the body's skeletons is a bad frame.
            let frames_in = decoded.enumerate().map(|(t, img)| -> Result<(RgbImage, ())> {
                let img = img?;
                wrists_at(body, recording, t, source.place(t))?;
                Ok((img, ()))
            });
            let wrists = |t: usize| body.and_then(|b| b.at(t).ok());
            let mut frames = Vec::new();
            // A bad frame t + 1 is reported after frame t (see `track`).
            self.est.track(frames_in, wrists, |t, img, (), hands| {
                frames.push(Self::record(recording, t, source, numbers, &img, hands, wrists(t))?);
                bar.inc(1);
                Ok(())
            })?;
            Ok(frames)
        })
    }
}

/// Tracking where asked, else on for a video file and off for a folder of images (which need
/// not be consecutive frames).
fn mode(a: &HandsArgs, input: &Path) -> Mode {
    if a.tracking || (!a.no_tracking && !input.is_dir()) {
        Mode::Tracking
    } else {
        Mode::Static
    }
}

fn counts(frames: &[FrameHands]) -> (usize, usize) {
    let found = frames.iter().map(|f| f.hands.iter().filter(|h| !h.filled).count()).sum();
    let filled = frames.iter().map(|f| f.hands.iter().filter(|h| h.filled).count()).sum();
    (found, filled)
}

fn estimator(a: &HandsArgs) -> Result<(Estimator, Variant)> {
    let variant = match a.model {
        HandModelArg::Full => Variant::Full,
        HandModelArg::Lite => Variant::Lite,
    };
    let dir = a.models.clone().unwrap_or_else(default_dir);
    let threads = if a.threads == 0 { std::thread::available_parallelism().map_or(1, |n| n.get()) } else { a.threads };
    // Frames (static) or a frame's hands (tracking) run `threads` at a time, on ONNX Runtime
    // each on a session of its own with one intra-op thread.
    let runtime = match a.runtime {
        HandRuntimeArg::Auto => RuntimeChoice::Auto,
        HandRuntimeArg::Tract => RuntimeChoice::Tract,
        HandRuntimeArg::Ort => RuntimeChoice::Ort,
    };
    let est = skelfuse_hands::estimator::Estimator::load(
        &dir,
        variant,
        runtime,
        threads,
        Options { mirrored: a.mirrored, ..Options::default() },
        a.crop,
        a.max_dist,
    )?;
    Ok((Estimator { est, fill: !a.no_fill, threads }, variant))
}

pub fn run(a: HandsArgs) -> Result<()> {
    if a.videos.is_some() {
        return run_many(&a);
    }
    let frames_in = a.frames.as_ref().expect("clap requires --frames or --videos");
    let (est, variant) = estimator(&a)?;
    let source = Source::of(frames_in)?;
    let body = match &a.body {
        None => None,
        Some(spec) if spec.contains('#') && !Path::new(spec).exists() => Some(body_from_clip(spec, &source)?),
        Some(path) => Some(Body::positional(read_body_lines(Path::new(path))?, path)),
    };
    let name = frames_in.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    if let (Some(b), Some(n)) = (&body, source.known_len()) {
        b.check(&name, n)?;
    }
    let total = source.known_len().map(|n| n as u64).or_else(|| frame_count(frames_in));
    let bar = super::recordings::bar("hands", a.quiet, total.unwrap_or(0));
    let t0 = Instant::now();
    let frames = est.recording(&name, &source, body.as_ref(), mode(&a, frames_in), &bar);
    bar.finish_and_clear();
    let frames = frames?;
    super::write_atomic(&a.out, super::json_lines(&frames)?.as_bytes())?;
    let (found, filled) = counts(&frames);
    let secs = t0.elapsed().as_secs_f64();
    println!(
        "{}: {} frames, {found} hands found, {filled} filled from earlier frames; {:.1} frames/s ({} models, {})",
        a.out.display(),
        frames.len(),
        frames.len() as f64 / secs,
        variant.name(),
        est.est.runtime
    );
    Ok(())
}

/// Where the body wrists of each recording come from (one value per command, so the size of
/// the dataset variant does not matter).
#[allow(clippy::large_enum_variant)]
enum Bodies {
    None,
    /// `<recording>.jsonl` body lines in a folder.
    Folder(PathBuf),
    /// A dataset's clips with their recording and first frame.
    Dataset(skelfuse_data::Dataset),
}

impl Bodies {
    fn from_arg(arg: Option<&str>) -> Result<Self> {
        Ok(match arg {
            None => Bodies::None,
            Some(p) if Path::new(p).join("manifest.json").is_file() => Bodies::Dataset(skelfuse_data::Dataset::open(Path::new(p))?),
            Some(p) if Path::new(p).is_dir() => Bodies::Folder(PathBuf::from(p)),
            Some(p) => bail!("--body {p}: with --videos, a folder of <recording>.jsonl body files or a dataset directory"),
        })
    }

    /// The wrists of every frame of `recording`; from a dataset, by the recording's frame
    /// numbers (frame files': the numbers in their names; a video's: positions from 0), frames
    /// no clip covers have none (no hands are searched there). Where the frame count is known, a
    /// body file is checked against it here (else once the recording is decoded).
    fn of(&self, recording: &str, source: &Source) -> Result<Option<Body>> {
        let frames = source.known_len();
        match self {
            Bodies::None => Ok(None),
            Bodies::Folder(dir) => {
                let path = dir.join(format!("{recording}.jsonl"));
                if !path.is_file() {
                    bail!("{recording}: no body file {}", path.display());
                }
                let b = Body::positional(read_body_lines(&path)?, path.display().to_string());
                if let Some(n) = frames {
                    b.check(recording, n)?;
                }
                Ok(Some(b))
            }
            Bodies::Dataset(ds) => {
                let mut out: Vec<BodyWrists> = Vec::new();
                let mut any = false;
                for (i, c) in ds.manifest.clips.iter().enumerate() {
                    if c.recording.as_deref() != Some(recording) {
                        continue;
                    }
                    let start = c.start_frame.unwrap_or(0);
                    let w = wrists_of_clip(ds, i, &format!("{}#{}", recording, c.id))?;
                    if out.len() < start + w.len() {
                        out.resize(start + w.len(), BodyWrists::default());
                    }
                    for (t, w) in w.into_iter().enumerate() {
                        out[start + t] = w;
                    }
                    any = true;
                }
                if !any {
                    bail!("{recording}: the dataset has no clip of this recording");
                }
                Ok(Some(Body::numbered(out, format!("the dataset's clips of {recording}"), source.file_numbers(), None)))
            }
        }
    }
}

/// `hands --videos`: one JSON-lines file per recording in `--out`, skipping finished ones.
fn run_many(a: &HandsArgs) -> Result<()> {
    let videos = a.videos.as_ref().expect("checked by the caller");
    let set = super::recordings::Set {
        command: "hands",
        videos,
        out: &a.out,
        only: a.only,
        emit_slurm: a.emit_slurm.as_deref(),
        sbatch: &a.sbatch,
        slurm_options: slurm_options(a)?,
        skip_bad: a.skip_bad,
        quiet: a.quiet,
    };
    let Some(plan) = set.plan()? else { return Ok(()) };
    let bodies = Bodies::from_arg(a.body.as_deref())?;
    let (mut est, variant) = estimator(a)?;
    let tracked = plan.todo.iter().any(|(_, p)| mode(a, p) == Mode::Tracking);
    let in_flight = match a.recordings {
        0 if tracked => est.threads,
        0 => 1,
        n => n,
    }
    .clamp(1, plan.todo.len().max(1));
    // With a recording in flight per core, each runs its models one at a time (no palms looked
    // for ahead, no thread per hand): the other recordings keep the cores busy.
    if in_flight >= est.threads {
        est.est.pipeline.overlap = false;
    }
    let done = set.run(plan, in_flight, |name, path, bar| {
        let source = Source::of(path).with_context(|| format!("{name}: reading its frames"))?;
        let body = bodies.of(name, &source)?;
        let frames = est.recording(name, &source, body.as_ref(), mode(a, path), bar)?;
        // Complete or absent: the file appears whole, under its final name.
        super::write_atomic(&set.output(name), super::json_lines(&frames)?.as_bytes())?;
        Ok(frames.len())
    })?;
    set.report(&done, &format!("{} models, {}", variant.name(), est.est.runtime));
    Ok(())
}

/// This run's options as the Slurm tasks pass them.
fn slurm_options(a: &HandsArgs) -> Result<String> {
    use super::recordings::quote_path;
    let mut opts = format!(" --crop {} --max-dist {} --model {} --runtime {} --threads {}", a.crop, a.max_dist, a.model.name(), a.runtime.name(), a.threads);
    if let Some(b) = &a.body {
        opts += &format!(" --body {}", quote_path(Path::new(b))?);
    }
    if let Some(m) = &a.models {
        opts += &format!(" --models {}", quote_path(m)?);
    }
    for (flag, on) in
        [(" --mirrored", a.mirrored), (" --no-fill", a.no_fill), (" --skip-bad", a.skip_bad), (" --tracking", a.tracking), (" --no-tracking", a.no_tracking)]
    {
        if on {
            opts += flag;
        }
    }
    Ok(opts)
}
