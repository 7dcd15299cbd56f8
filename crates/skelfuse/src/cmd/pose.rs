//! `skelfuse pose` and `skelfuse holistic`: MediaPipe Pose (33 body landmarks in pixels and 33
//! world landmarks in metres), and for holistic MediaPipe Holistic's hands from the pose, for the
//! frames of one recording (`--frames`), or a set of recordings into a folder, resumable and
//! fanned out over Slurm (`--videos`); JSON lines in the format of `skelfuse_core::pose_file`.

use super::hands::HandRuntimeArg;
use anyhow::{Context, Result};
use clap::Args;
use skelfuse_core::pose_file::FramePose;
use skelfuse_hands::estimator::RuntimeChoice;
use skelfuse_hands::holistic::{Holistic, HolisticTracking};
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
    /// (one path per line, relative to the file's folder). Each gets OUT/<name>.jsonl, written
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
    /// Folder of the converted models (default: $SKELFUSE_HAND_MODELS, else ~/.cache/skelfuse/hand-models).
    #[arg(long)]
    pub models: Option<PathBuf>,
    /// Inference library: ort (ONNX Runtime; needs ORT_DYLIB_PATH naming libonnxruntime.so and
    /// a build with the default feature `ort`) or tract (pure Rust; a build with the optional
    /// feature `tract`); auto takes ort where it loads, else tract where built.
    #[arg(long, value_enum, default_value_t = HandRuntimeArg::Auto)]
    pub runtime: HandRuntimeArg,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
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
struct Estimator {
    model: Model,
    threads: usize,
    tracking: bool,
}

impl Estimator {
    /// The models with `sessions` ONNX Runtime sessions (one per thread running them at once;
    /// 0: one per thread of `--threads`).
    fn load(a: &PoseArgs, kind: Kind, sessions: usize) -> Result<Self> {
        let dir = a.models.clone().unwrap_or_else(default_dir);
        let threads = if a.threads == 0 { std::thread::available_parallelism().map_or(1, |n| n.get()) } else { a.threads };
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
        Ok(Self { model, threads, tracking: !a.no_tracking })
    }

    fn runtime(&self) -> &'static str {
        match &self.model {
            Model::Pose(p) => p.models.runtime,
            Model::Holistic(h) => h.pose.models.runtime,
        }
    }

    /// Every frame's line of one recording, in frame order; the first bad frame ends it.
    fn recording(&self, name: &str, source: &Source, bar: &indicatif::ProgressBar) -> Result<Vec<FramePose>> {
        let holistic = matches!(self.model, Model::Holistic(_));
        let line = |t: usize, img: &image::RgbImage, pose: Option<skelfuse_hands::pose::Pose>, hands: Vec<skelfuse_hands::select::Hand>| FramePose {
            frame: source.frame_name(t),
            width: img.width(),
            height: img.height(),
            pose: pose.map(|p| p.record()),
            hands: holistic.then_some(hands),
            world_frame: holistic.then_some(skelfuse_core::hands_file::WorldFrame::Hand),
        };
        let frames = match (&self.model, self.tracking) {
            (Model::Pose(p), true) => std::thread::scope(|scope| -> Result<Vec<FramePose>> {
                let mut state = PoseTracking::default();
                let mut out = Vec::new();
                for (t, img) in decoded(scope, name, source, self.threads)?.enumerate() {
                    let img = img?;
                    let pose = p.track(&img, &mut state).map_err(|e| frame_error(name, t, source.place(t), e))?;
                    out.push(line(t, &img, pose, Vec::new()));
                    bar.inc(1);
                }
                Ok(out)
            })?,
            (Model::Holistic(h), true) => std::thread::scope(|scope| -> Result<Vec<FramePose>> {
                let frames = decoded(scope, name, source, self.threads)?.map(|img| -> Result<(image::RgbImage, ())> { Ok((img?, ())) });
                let mut out = Vec::new();
                // A model's error names the frame it failed on (the next frame's pose is estimated
                // beside this frame's hands, so it may be frame t + 1).
                h.track(frames, |t, img, (), f| -> Result<()> {
                    out.push(line(t, &img, f.pose, f.hands));
                    bar.inc(1);
                    Ok(())
                })
                .with_context(|| format!("{name}: frame {} ({})", out.len() + 1, source.place(out.len()).display()))?;
                Ok(out)
            })?,
            (model, false) => map_frames(name, source, self.threads, |t, img| -> Result<FramePose> {
                let at = |e: skelfuse_hands::HandsError| frame_error(name, t, source.place(t), e);
                let (pose, hands) = match model {
                    Model::Pose(p) => (p.estimate(&img).map_err(at)?, Vec::new()),
                    Model::Holistic(h) => {
                        let f = h.estimate(&img, &mut HolisticTracking::default(), false, None).map_err(at)?;
                        (f.pose, f.hands)
                    }
                };
                bar.inc(1);
                Ok(line(t, &img, pose, hands))
            })?,
        };
        anyhow::ensure!(!frames.is_empty(), "{name}: no frames in {}", source.place(0).display());
        Ok(frames)
    }

    fn describe(&self) -> String {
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
    // own; with it, one session (with ONNX Runtime's own threads) runs the frames in turn.
    let sessions = match (a.no_tracking, kind) {
        (true, _) => 0,
        // The next frame's pose runs beside this frame's hands, each on a session of one thread.
        (false, Kind::Holistic) => 2,
        (false, Kind::Pose) => 1,
    };
    let est = Estimator::load(&a, kind, sessions)?;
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
    let mut opts = format!(
        " --runtime {} --threads {} --min-detection-confidence {} --min-tracking-confidence {}",
        a.runtime.name(),
        a.threads,
        a.min_detection_confidence,
        a.min_tracking_confidence
    );
    if let Some(m) = &a.models {
        opts += &format!(" --models {}", super::recordings::quote_path(m)?);
    }
    for (flag, on) in [(" --no-tracking", a.no_tracking), (" --no-smoothing", a.no_smoothing), (" --skip-bad", a.skip_bad)] {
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
    let mut est = Estimator::load(a, kind, 0)?;
    let in_flight = match a.recordings {
        0 if est.tracking => est.threads,
        0 => 1,
        n => n,
    }
    .clamp(1, plan.todo.len().max(1));
    if in_flight > 1 && !est.tracking {
        // Recordings in flight share the frames' threads.
        est.threads = (est.threads / in_flight).max(1);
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
