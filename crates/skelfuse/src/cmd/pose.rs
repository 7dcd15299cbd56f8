//! `skelfuse pose` and `skelfuse holistic`: MediaPipe Pose (33 body landmarks in pixels and 33
//! world landmarks in metres), and for holistic MediaPipe Holistic's hands from the pose, for the
//! frames of one recording (`--frames`), or a set of recordings into a folder, resumable and
//! fanned out over Slurm (`--videos`); JSON lines in the format of `skelfuse_core::pose_file`.

use super::hands::HandRuntimeArg;
use anyhow::{Context, Result};
use clap::Args;
use skelfuse_core::pose_file::FramePose;
use skelfuse_hands::estimator::RuntimeChoice;
use skelfuse_hands::holistic::{Holistic, HolisticTracking, StageTimes};
use skelfuse_hands::pose::{PoseModels, PoseOptions, PosePipeline, PoseTracking};
use skelfuse_hands::recordings::{decoded, frame_count, frame_error, map_frames, Source};
use skelfuse_hands::runtime::default_dir;
use std::path::{Path, PathBuf};
use std::time::Instant;

#[derive(Debug, Args)]
pub struct PoseArgs {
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
    /// Output: a JSON-lines file (one object per frame) with --frames, a folder with --videos.
    /// A line: {"frame", "width", "height", "pose": null | {"score", "landmarks": [[x, y, z,
    /// visibility, presence] x 33], "world": [[x, y, z] x 33]}} (x, y, z in pixels, world in
    /// metres); holistic adds "hands": [{"side", "score", "landmarks", "world"}] as `skelfuse
    /// hands` writes them (the person's own sides) and "world_frame": "hand".
    #[arg(long)]
    pub out: PathBuf,
    /// Detect the pose in every frame on its own (MediaPipe's static image mode). By default
    /// frames are a video (a video file, or a folder of consecutive frames in name order): each
    /// frame's region comes from the previous frame's landmarks, and the detector runs only where
    /// the pose was lost.
    #[arg(long)]
    pub no_tracking: bool,
    #[command(flatten)]
    pub estimation: EstimationArgs,
    /// Frames in flight without tracking (0: one per core); with tracking, frame files decoded
    /// ahead on these threads. The output is in frame order and the same at any value.
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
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
    /// With --videos: a recording with a corrupt frame or video is reported with its name and
    /// frame and skipped; the others go on.
    #[arg(long, requires = "videos")]
    pub skip_bad: bool,
    /// With --videos: recordings estimated at the same time (0: one per core in video mode, else
    /// 1, since static frames are already in flight --threads at a time).
    #[arg(long, value_name = "N", default_value_t = 0, requires = "videos")]
    pub recordings: usize,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

/// The settings of pose and holistic estimation (`pose`, `holistic`, `recognize`, `stream`).
#[derive(Debug, Args)]
pub struct EstimationArgs {
    /// In video mode, leave the landmarks unfiltered (MediaPipe's smooth_landmarks=False).
    #[arg(long)]
    pub no_smoothing: bool,
    /// Lowest detector score for a pose (MediaPipe's min_detection_confidence).
    #[arg(long, default_value_t = 0.5, value_name = "P")]
    pub min_detection_confidence: f32,
    /// Lowest pose presence of the landmark model (MediaPipe's min_tracking_confidence): below
    /// it the frame has no pose, and in video mode the next frame detects again.
    #[arg(long, default_value_t = 0.5, value_name = "P")]
    pub min_tracking_confidence: f32,
    /// Folder of the converted models (default: $SKELFUSE_HAND_MODELS, else ~/.cache/skelfuse/hand-models).
    #[arg(long)]
    pub models: Option<PathBuf>,
    /// Inference library: ort (ONNX Runtime; needs ORT_DYLIB_PATH naming libonnxruntime.so and
    /// a build with the default feature `ort`) or tract (pure Rust; a build with the optional
    /// feature `tract`); auto takes ort where it loads, else tract where built.
    #[arg(long, value_enum, default_value_t = HandRuntimeArg::Auto)]
    pub runtime: HandRuntimeArg,
}

impl EstimationArgs {
    /// These settings as command-line options (for the Slurm script).
    fn options(&self) -> Result<String> {
        let mut o = format!(
            " --runtime {} --min-detection-confidence {} --min-tracking-confidence {}",
            self.runtime.name(),
            self.min_detection_confidence,
            self.min_tracking_confidence
        );
        if let Some(m) = &self.models {
            o += &format!(" --models {}", super::recordings::quote_path(m)?);
        }
        if self.no_smoothing {
            o += " --no-smoothing";
        }
        Ok(o)
    }
}

/// Which estimation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    Pose,
    Holistic,
}

impl Kind {
    fn command(self) -> &'static str {
        match self {
            Kind::Pose => "pose",
            Kind::Holistic => "holistic",
        }
    }
}

enum Model {
    Pose(PosePipeline),
    Holistic(Holistic),
}

/// The pipeline and how a recording is read.
pub struct Estimator {
    model: Model,
    threads: usize,
    tracking: bool,
}

/// One frame's estimate.
pub struct Estimate {
    pub pose: Option<skelfuse_hands::pose::Pose>,
    /// Holistic's hands (none for pose).
    pub hands: Vec<skelfuse_hands::select::Hand>,
    pub times: StageTimes,
}

impl Estimate {
    /// The frame's line (`frame`: its name).
    pub fn line(&self, frame: String, img: &image::RgbImage, holistic: bool) -> FramePose {
        FramePose {
            frame,
            width: img.width(),
            height: img.height(),
            pose: self.pose.as_ref().map(|p| p.record()),
            hands: holistic.then(|| self.hands.clone()),
            world_frame: holistic.then_some(skelfuse_core::hands_file::WorldFrame::Hand),
        }
    }
}

impl Estimator {
    /// The models with `sessions` ONNX Runtime sessions (one per thread running them at once;
    /// 0: one per thread of `threads`, itself 0 for one per core); `tracking`: video mode.
    pub fn load(a: &EstimationArgs, kind: Kind, threads: usize, tracking: bool, sessions: usize) -> Result<Self> {
        let dir = a.models.clone().unwrap_or_else(default_dir);
        let threads = if threads == 0 { std::thread::available_parallelism().map_or(1, |n| n.get()) } else { threads };
        for (name, p) in [("--min-detection-confidence", a.min_detection_confidence), ("--min-tracking-confidence", a.min_tracking_confidence)] {
            anyhow::ensure!((0.0..=1.0).contains(&p), "{name} {p}: a probability in [0, 1]");
        }
        let runtime = match a.runtime {
            HandRuntimeArg::Auto => RuntimeChoice::Auto,
            HandRuntimeArg::Tract => RuntimeChoice::Tract,
            HandRuntimeArg::Ort => RuntimeChoice::Ort,
        };
        let sessions = if sessions == 0 { threads } else { sessions };
        let options = PoseOptions { min_detection: a.min_detection_confidence, min_presence: a.min_tracking_confidence, smoothing: !a.no_smoothing };
        let model = match kind {
            Kind::Pose => Model::Pose(PosePipeline::new(PoseModels::load(&dir, runtime, sessions)?, options)),
            Kind::Holistic => Model::Holistic(Holistic::load(&dir, runtime, sessions, options)?),
        };
        Ok(Self { model, threads, tracking })
    }

    /// The ONNX Runtime sessions video mode wants: for holistic, the poses and each side's
    /// hands run side by side, each on sessions of one thread.
    pub fn video_sessions(kind: Kind) -> usize {
        match kind {
            Kind::Holistic => 2,
            Kind::Pose => 1,
        }
    }

    /// Holistic's frames in flight in video mode ([`Holistic::ahead`]); pose has none.
    pub fn set_ahead(&mut self, frames: usize) {
        if let Model::Holistic(h) = &mut self.model {
            h.ahead = frames;
        }
    }

    pub fn is_holistic(&self) -> bool {
        matches!(self.model, Model::Holistic(_))
    }

    /// Video mode over consecutive frames, each given with what the caller keeps of it (`T`):
    /// `each(t, frame, kept, estimate)` for every frame in order. The first error (a frame's,
    /// a model's or `each`'s) ends it.
    pub fn track<T>(
        &self,
        frames: impl Iterator<Item = Result<(image::RgbImage, T)>>,
        mut each: impl FnMut(usize, image::RgbImage, T, Estimate) -> Result<()>,
    ) -> Result<()> {
        match &self.model {
            Model::Pose(p) => {
                let mut state = PoseTracking::default();
                for (t, f) in frames.enumerate() {
                    let (img, kept) = f?;
                    let t0 = Instant::now();
                    let pose = p.track(&img, &mut state)?;
                    let times = StageTimes { pose: t0.elapsed(), ..Default::default() };
                    each(t, img, kept, Estimate { pose, hands: Vec::new(), times })?;
                }
                Ok(())
            }
            Model::Holistic(h) => h.track(frames, |t, img, kept, f| each(t, img, kept, Estimate { pose: f.pose, hands: f.hands, times: f.times })),
        }
    }

    fn runtime(&self) -> &'static str {
        match &self.model {
            Model::Pose(p) => p.models.runtime,
            Model::Holistic(h) => h.pose.models.runtime,
        }
    }

    /// Every frame's line of one recording, in frame order; the first bad frame ends it.
    fn recording(&self, name: &str, source: &Source, bar: &indicatif::ProgressBar) -> Result<Vec<FramePose>> {
        let holistic = self.is_holistic();
        let frames = if self.tracking {
            let mut out = Vec::new();
            self.each_frame(name, source, |t, img, e| {
                out.push(e.line(source.frame_name(t), &img, holistic));
                bar.inc(1);
                Ok(())
            })?;
            out
        } else {
            map_frames(name, source, self.threads, |t, img| -> Result<FramePose> {
                let at = |e: skelfuse_hands::HandsError| frame_error(name, t, source.place(t), e);
                let e = match &self.model {
                    Model::Pose(p) => Estimate { pose: p.estimate(&img).map_err(at)?, hands: Vec::new(), times: StageTimes::default() },
                    Model::Holistic(h) => {
                        let f = h.estimate(&img, &mut HolisticTracking::default(), false, None).map_err(at)?;
                        Estimate { pose: f.pose, hands: f.hands, times: f.times }
                    }
                };
                bar.inc(1);
                Ok(e.line(source.frame_name(t), &img, holistic))
            })?
        };
        anyhow::ensure!(!frames.is_empty(), "{name}: no frames in {}", source.place(0).display());
        Ok(frames)
    }

    /// Video mode over the frames of `source` (decoded ahead on `threads` threads for a frame
    /// folder): `each(t, frame, estimate)` in order; an error names the recording and frame.
    pub fn each_frame(&self, name: &str, source: &Source, mut each: impl FnMut(usize, image::RgbImage, Estimate) -> Result<()>) -> Result<()> {
        std::thread::scope(|scope| -> Result<()> {
            let frames = decoded(scope, name, source, self.threads)?.map(|img| -> Result<(image::RgbImage, ())> { Ok((img?, ())) });
            let mut done = 0;
            // A model's error comes after the frames before the one it failed on (holistic
            // estimates ahead, but hands on its results in order), so it names that frame.
            self.track(frames, |t, img, (), e| {
                done = t + 1;
                each(t, img, e)
            })
            .with_context(|| format!("{name}: frame {} ({})", done + 1, source.place(done).display()))
        })
    }

    pub fn describe(&self) -> String {
        format!("{}, {}", if self.tracking { "video mode" } else { "static images" }, self.runtime())
    }
}

pub fn run(a: PoseArgs, kind: Kind) -> Result<()> {
    if let Some(videos) = &a.videos {
        return run_many(&a, kind, videos);
    }
    let input = a.frames.as_ref().expect("clap requires --frames or --videos");
    let source = Source::of(input)?;
    // Without tracking, `threads` frames run at once, each on an ONNX Runtime session of its
    // own; with it, the frames run in turn.
    let sessions = if a.no_tracking { 0 } else { Estimator::video_sessions(kind) };
    let est = Estimator::load(&a.estimation, kind, a.threads, !a.no_tracking, sessions)?;
    let name = input.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    let total = source.known_len().map(|n| n as u64).or_else(|| frame_count(input));
    let bar = super::recordings::bar(kind.command(), a.quiet, total.unwrap_or(0));
    let t0 = Instant::now();
    let frames = est.recording(&name, &source, &bar);
    bar.finish_and_clear();
    let frames = frames?;
    super::write_atomic(&a.out, super::json_lines(&frames)?.as_bytes())?;
    let found = frames.iter().filter(|f| f.pose.is_some()).count();
    let hands: usize = frames.iter().map(|f| f.hands.as_ref().map_or(0, |h| h.len())).sum();
    let hands = if kind == Kind::Holistic { format!(", {hands} hands") } else { String::new() };
    let secs = t0.elapsed().as_secs_f64();
    println!("{}: {} frames, a pose in {found}{hands}; {:.1} frames/s ({})", a.out.display(), frames.len(), frames.len() as f64 / secs, est.describe());
    Ok(())
}

fn run_many(a: &PoseArgs, kind: Kind, videos: &Path) -> Result<()> {
    let mut opts = format!("{} --threads {}", a.estimation.options()?, a.threads);
    for (flag, on) in [(" --no-tracking", a.no_tracking), (" --skip-bad", a.skip_bad)] {
        if on {
            opts += flag;
        }
    }
    let set = super::recordings::Set {
        command: kind.command(),
        videos,
        out: &a.out,
        only: a.only,
        emit_slurm: a.emit_slurm.as_deref(),
        sbatch: &a.sbatch,
        slurm_options: opts,
        skip_bad: a.skip_bad,
        quiet: a.quiet,
    };
    let Some(plan) = set.plan()? else { return Ok(()) };
    let mut est = Estimator::load(&a.estimation, kind, a.threads, !a.no_tracking, 0)?;
    let in_flight = match a.recordings {
        0 if est.tracking => est.threads,
        0 => 1,
        n => n,
    }
    .clamp(1, plan.todo.len().max(1));
    if in_flight > 1 {
        // Recordings in flight share the cores: a static recording's frames its share of the
        // threads, a tracked holistic recording's models the calling thread alone.
        if !est.tracking {
            est.threads = (est.threads / in_flight).max(1);
        }
        if let Model::Holistic(h) = &mut est.model {
            h.overlap = false;
        }
    }
    let done = set.run(plan, in_flight, |name, path, bar| {
        let source = Source::of(path).with_context(|| format!("{name}: reading its frames"))?;
        let frames = est.recording(name, &source, bar)?;
        super::write_atomic(&set.output(name), super::json_lines(&frames)?.as_bytes())?;
        Ok(frames.len())
    })?;
    set.report(&done, &est.describe());
    Ok(())
}
