//! `skelfuse recognize`: actions from a video, a frame folder or estimated skeletons, with a
//! run: the skeletons the run was trained on are estimated in video mode (pose for a body-only
//! run, holistic where it reads hands; [`skelfuse_nn::infer::video`] maps them to the run's views),
//! windows are cut as `stream` cuts them, and each window's top classes are one JSON line.

use super::pose::{EstimationArgs, Estimator, Kind};
use crate::overlay::{Painter, VideoWriter};
use anyhow::{bail, Context, Result};
use clap::Args;
use skelfuse_core::pose_file::FramePose;
use skelfuse_hands::recordings::Source;
use skelfuse_nn::infer::recognizer::{Due, Windows};
use skelfuse_nn::infer::video::Estimation;
use std::io::{BufRead, Write};
use std::path::PathBuf;

#[derive(Debug, Args)]
pub struct RecognizeArgs {
    /// Run directory (its best model, selection and normalization are used).
    #[arg(long)]
    pub run: PathBuf,
    /// A video file (decoded with ffmpeg, which must be installed).
    #[arg(long, required_unless_present_any = ["frames", "skeletons"], conflicts_with_all = ["frames", "skeletons"])]
    pub video: Option<PathBuf>,
    /// A folder of consecutive frames (PNG/JPEG, in name order).
    #[arg(long, conflicts_with = "skeletons")]
    pub frames: Option<PathBuf>,
    /// The JSON lines of `skelfuse pose` or `skelfuse holistic` instead of estimating (the same
    /// windows and classes as --video on the video they were made from).
    #[arg(long, value_name = "FILE.jsonl")]
    pub skeletons: Option<PathBuf>,
    /// Frames per window.
    #[arg(long, default_value_t = 48)]
    pub window: usize,
    #[command(flatten)]
    pub model: crate::cmd::classifier::ModelRuntimeArgs,
    /// Predict every K frames, the first time once --window frames have come.
    #[arg(long, default_value_t = 8)]
    pub stride: usize,
    /// Classes per window.
    #[arg(long, default_value_t = 3)]
    pub top: usize,
    /// Also print segment lines as segments are decided: `{"segment": {"class", "start_frame",
    /// "end_frame", "confidence", "decided_frame"}}` (0-based, end inclusive), by the online
    /// rule and smoothing of `segment --online` (a frame takes the latest window that ended at or
    /// before it; a new class is taken on after --min-segment frames of it, the delay this adds).
    /// Frames before the first window take the run's last class (its background, for a run
    /// trained on windows).
    #[arg(long)]
    pub segments: bool,
    /// With --segments: segments shorter than N frames are not taken on.
    #[arg(long, value_name = "N", default_value_t = 8, requires = "segments")]
    pub min_segment: usize,
    /// Frames per second, for the windows' times (default: the video's own rate as ffprobe
    /// reads it; 30 for a frame folder or skeleton lines).
    #[arg(long)]
    pub fps: Option<f64>,
    /// Write the window lines to FILE (whole, when done) instead of stdout. A line:
    /// {"first_frame", "last_frame" (0-based positions), "frames" (their names), "time" ([start,
    /// end] in seconds), "top": [{"class", "probability"}]}.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Also write the video with the skeletons and the current top class drawn on it (H.264
    /// through ffmpeg; written whole when done).
    #[arg(long, value_name = "OUT.mp4", conflicts_with = "skeletons")]
    pub overlay: Option<PathBuf>,
    /// Also write the estimated skeletons as `pose`/`holistic` lines (what --skeletons reads).
    #[arg(long, value_name = "FILE.jsonl", conflicts_with = "skeletons")]
    pub save_skeletons: Option<PathBuf>,
    /// Frame files decoded ahead on this many threads (0: one per core).
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
    #[command(flatten)]
    pub estimation: EstimationArgs,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

/// Due windows to lines: the model and where lines go.
struct Predictor<'a> {
    enc: &'a skelfuse_nn::run::encoder::EncoderState,
    model: &'a super::classifier::Classifier,
    top: usize,
    out: Output,
    /// The latest window's top class and probability, for the overlay.
    current: Option<String>,
    windows: usize,
    /// With --segments, the online segmenter.
    segmenter: Option<skelfuse_nn::infer::segment::OnlineSegmenter>,
}

enum Output {
    Stdout,
    File(String),
}

impl Predictor<'_> {
    fn predict(&mut self, d: Due) -> Result<()> {
        let w = skelfuse_nn::infer::recognizer::classify(self.enc, self.model, d)?;
        let probs = &w.probabilities;
        self.current = w.top(&self.enc.classes, 1).first().map(|(c, p)| format!("{c} {:.0}%", 100.0 * p));
        self.windows += 1;
        let line = w.to_json(&self.enc.classes, self.top).to_string();
        self.emit(&line)?;
        if let Some(seg) = &mut self.segmenter {
            let decided = seg.push_window(w.last_frame, probs);
            self.emit_segments(decided)?;
        }
        Ok(())
    }

    fn emit(&mut self, line: &str) -> Result<()> {
        match &mut self.out {
            Output::Stdout => writeln!(std::io::stdout().lock(), "{line}")?,
            Output::File(text) => {
                text.push_str(line);
                text.push('\n');
            }
        }
        Ok(())
    }

    fn emit_segments(&mut self, decided: Vec<skelfuse_nn::infer::segment::DecidedSegment>) -> Result<()> {
        for s in decided {
            let line = serde_json::json!({"segment": s.to_json(&self.enc.classes)}).to_string();
            self.emit(&line)?;
        }
        Ok(())
    }

    /// The stream ended after `frames` frames: the open segment is decided.
    fn finish(&mut self, frames: usize) -> Result<()> {
        if let Some(seg) = &mut self.segmenter {
            let decided = seg.finish(frames);
            self.emit_segments(decided)?;
        }
        Ok(())
    }
}

/// Frames estimated ahead of the model (and of the overlay's drawing) at most.
const AHEAD: usize = 4;

pub fn run(a: RecognizeArgs) -> Result<()> {
    // Beside the estimation of a video, ONNX Runtime gets one thread (as libtorch does below).
    let (enc, model) = super::classifier::load(&a.run, a.model.model_runtime, skelfuse_nn::run::config::DeviceChoice::Cpu, a.skeletons.is_none().then_some(1))?;
    if let Some(fps) = a.fps {
        anyhow::ensure!(fps.is_finite() && fps > 0.0, "--fps {fps}: a positive frame rate");
    }
    let fps = a.fps.or_else(|| a.video.as_deref().and_then(skelfuse_hands::frame::frame_rate)).unwrap_or(30.0);
    let out = if a.out.is_some() { Output::File(String::new()) } else { Output::Stdout };
    let mut windows = Windows::new(&enc, a.window, a.stride, fps).with_context(|| format!("run {}", a.run.display()))?;
    let segmenter = a.segments.then(|| skelfuse_nn::infer::segment::OnlineSegmenter::new(a.min_segment, enc.classes.len() - 1));
    let mut rec = Predictor { enc: &enc, model: &model, top: a.top, out, current: None, windows: 0, segmenter };
    let read = match &a.skeletons {
        Some(path) => from_skeletons(path, &mut windows, &mut rec)?,
        None => from_frames(&a, fps, &mut windows, &mut rec)?,
    };
    let frames = read.frames;
    if frames >= a.window {
        rec.finish(frames)?;
    }
    if let (Some(p), Output::File(text)) = (&a.out, &rec.out) {
        super::write_atomic(p, text.as_bytes())?;
    }
    if frames < a.window {
        eprintln!("note: {frames} frames, fewer than one window of {} (--window): no prediction", a.window);
    }
    let secs = read.t0.elapsed().as_secs_f64();
    if !a.quiet {
        eprintln!("{frames} frames, {} windows; {:.1} frames/s from the first frame to the last label ({})", rec.windows, frames as f64 / secs, read.how);
    }
    Ok(())
}

/// What a source gave: its frames, how they were estimated, and when the first was read (the
/// models loaded).
struct Read {
    frames: usize,
    how: String,
    t0: std::time::Instant,
}

/// `--skeletons`: pose or holistic lines, each pushed into the windows, each due window
/// classified.
fn from_skeletons(path: &std::path::Path, windows: &mut Windows, rec: &mut Predictor) -> Result<Read> {
    let t0 = std::time::Instant::now();
    let file = std::fs::File::open(path).with_context(|| format!("opening {}", path.display()))?;
    let mut frames = 0usize;
    for (k, line) in std::io::BufReader::new(file).lines().enumerate() {
        let line = line.with_context(|| format!("reading {}", path.display()))?;
        if line.trim().is_empty() {
            continue;
        }
        let f: FramePose = serde_json::from_str(&line).with_context(|| format!("{} line {}: not a pose or holistic line", path.display(), k + 1))?;
        if let Some(due) = windows.push(frames, &f).with_context(|| format!("{} line {}", path.display(), k + 1))? {
            rec.predict(due)?;
        }
        frames += 1;
    }
    if frames == 0 {
        bail!("{}: no frames", path.display());
    }
    Ok(Read { frames, how: "skeleton lines".to_string(), t0 })
}

/// `--video` or `--frames`: the skeletons the run reads estimated on a thread of their own,
/// `AHEAD` frames ahead of the model and the overlay here (the model of one window runs beside
/// the estimation of the next frames); the overlay and the estimated skeletons written where
/// asked.
fn from_frames(a: &RecognizeArgs, fps: f64, windows: &mut Windows, rec: &mut Predictor) -> Result<Read> {
    let input = a.video.as_ref().or(a.frames.as_ref()).expect("clap requires an input");
    if a.video.is_some() && !input.is_file() {
        bail!("--video {}: no such video file", input.display());
    }
    let source = Source::of(input)?;
    let kind = match windows.views().estimation() {
        Estimation::Pose => Kind::Pose,
        Estimation::Holistic => Kind::Holistic,
    };
    let est = Estimator::load(&a.estimation, kind, a.threads, true, Estimator::video_sessions(kind))?;
    // The estimation keeps the cores busy; libtorch's own thread pool beside it would
    // oversubscribe them.
    skelfuse_nn::infer::classifier::one_torch_thread();
    let name = input.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    let total = source.known_len().map(|n| n as u64).or_else(|| skelfuse_hands::recordings::frame_count(input));
    let bar = super::recordings::bar("recognize", a.quiet, total.unwrap_or(0));
    let mut painter = Painter::default();
    let mut writer: Option<VideoWriter> = None;
    let mut saved = String::new();
    let holistic = est.is_holistic();
    let how = est.describe();
    let t0 = std::time::Instant::now();
    let mut frames = 0usize;
    let keep_images = a.overlay.is_some();
    let done = std::thread::scope(|scope| -> Result<()> {
        let (tx, rx) = std::sync::mpsc::sync_channel::<(usize, Option<image::RgbImage>, FramePose, Option<Due>)>(AHEAD);
        let (est, source, name) = (&est, &source, &name);
        let estimating = scope.spawn(move || {
            est.each_frame(name, source, |t, img, e| {
                let f = e.line(source.frame_name(t), &img, holistic);
                let due = windows.push(t, &f)?;
                // A closed channel: the model side failed, and says why.
                tx.send((t, keep_images.then_some(img), f, due)).map_err(|_| anyhow::anyhow!("stopped"))
            })
        });
        let mut failed = None;
        for (t, img, f, due) in rx.iter() {
            let step = (|| -> Result<()> {
                if let Some(due) = due {
                    rec.predict(due)?;
                }
                if let (Some(path), Some(img)) = (&a.overlay, &img) {
                    let w = match &mut writer {
                        Some(w) => w,
                        None => writer.insert(VideoWriter::create(path, img.width(), img.height(), fps)?),
                    };
                    w.push(t, &painter.draw(img, &f, rec.current.as_deref())?)?;
                }
                if a.save_skeletons.is_some() {
                    saved += &serde_json::to_string(&f)?;
                    saved.push('\n');
                }
                Ok(())
            })();
            if let Err(e) = step {
                failed = Some(e);
                break;
            }
            frames = t + 1;
            bar.inc(1);
        }
        drop(rx);
        let estimated = estimating.join().map_err(|_| anyhow::anyhow!("the estimation thread panicked"))?;
        match failed {
            Some(e) => Err(e),
            None => estimated,
        }
    });
    bar.finish_and_clear();
    done?;
    if frames == 0 {
        bail!("{name}: no frames in {}", input.display());
    }
    if let Some(w) = writer {
        w.finish()?;
    }
    if let Some(p) = &a.save_skeletons {
        super::write_atomic(p, saved.as_bytes())?;
    }
    Ok(Read { frames, how, t0 })
}
