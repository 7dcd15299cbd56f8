//! `skelfuse recognize`: actions from a video, a frame folder or estimated skeletons, with a
//! run: the skeletons the run was trained on are estimated in video mode (pose for a body-only
//! run, holistic where it reads hands; [`skelfuse_nn::video`] maps them to the run's views),
//! windows are cut as `stream` cuts them, and each window's top classes are one JSON line.

use super::pose::{EstimationArgs, Estimator, Kind};
use super::predict::ranked;
use crate::overlay::{Painter, VideoWriter};
use anyhow::{bail, Context, Result};
use clap::Args;
use skelfuse_core::pose_file::FramePose;
use skelfuse_hands::recordings::Source;
use skelfuse_nn::stream::Streamer;
use skelfuse_nn::video::{Estimation, VideoViews};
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
    /// Predict every K frames.
    #[arg(long, default_value_t = 8)]
    pub stride: usize,
    /// Classes per window.
    #[arg(long, default_value_t = 3)]
    pub top: usize,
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

/// Windows to lines: the streamer, the model and where lines go.
struct Recognizer<'a> {
    enc: &'a skelfuse_nn::encoder::EncoderState,
    model: &'a skelfuse_nn::model::Model,
    streamer: Streamer,
    views: VideoViews,
    window: usize,
    fps: f64,
    top: usize,
    names: std::collections::VecDeque<String>,
    out: Output,
    /// The latest window's top class and probability, for the overlay.
    current: Option<String>,
    windows: usize,
}

enum Output {
    Stdout,
    File(String),
}

impl Recognizer<'_> {
    /// Frame `t` (named `name`); a line when a window is due.
    fn push(&mut self, t: usize, f: &FramePose) -> Result<()> {
        let line = self.views.line(f, t as f64 / self.fps).map_err(anyhow::Error::msg)?;
        self.names.push_back(f.frame.clone());
        if self.names.len() > self.window {
            self.names.pop_front();
        }
        let Some(w) = self.streamer.push_line(line).with_context(|| format!("frame {} ({})", t + 1, f.frame))? else { return Ok(()) };
        let top = ranked(self.model, &self.enc.classes, self.enc.encode(&w.clip)?, self.top)?;
        let first = t + 1 - self.names.len();
        self.current = top.first().map(|(c, p)| format!("{c} {:.0}%", 100.0 * p));
        self.windows += 1;
        let line = serde_json::json!({
            "first_frame": first,
            "last_frame": t,
            "frames": [self.names.front(), self.names.back()],
            "time": [w.first_timestamp, w.last_timestamp],
            "top": top.iter().map(|(c, p)| serde_json::json!({"class": c, "probability": p})).collect::<Vec<_>>(),
        })
        .to_string();
        match &mut self.out {
            Output::Stdout => writeln!(std::io::stdout().lock(), "{line}")?,
            Output::File(text) => {
                text.push_str(&line);
                text.push('\n');
            }
        }
        Ok(())
    }
}

pub fn run(a: RecognizeArgs) -> Result<()> {
    let (_, enc, model) = skelfuse_nn::train::load_run(&a.run, tch::Device::Cpu)?;
    let views = VideoViews::of(&enc).with_context(|| format!("run {}", a.run.display()))?;
    let streamer = Streamer::new(enc.clone(), a.window, a.stride)?;
    if let Some(fps) = a.fps {
        anyhow::ensure!(fps.is_finite() && fps > 0.0, "--fps {fps}: a positive frame rate");
    }
    let fps = a.fps.or_else(|| a.video.as_deref().and_then(skelfuse_hands::frame::frame_rate)).unwrap_or(30.0);
    let out = if a.out.is_some() { Output::File(String::new()) } else { Output::Stdout };
    // From the first frame's decoding on (the models are loaded).
    let mut t0 = std::time::Instant::now();
    let mut how = "skeleton lines".to_string();
    let mut rec =
        Recognizer { enc: &enc, model: &model, streamer, views, window: a.window, fps, top: a.top, names: Default::default(), out, current: None, windows: 0 };
    let mut frames = 0usize;
    if let Some(path) = &a.skeletons {
        let file = std::fs::File::open(path).with_context(|| format!("opening {}", path.display()))?;
        for (k, line) in std::io::BufReader::new(file).lines().enumerate() {
            let line = line.with_context(|| format!("reading {}", path.display()))?;
            if line.trim().is_empty() {
                continue;
            }
            let f: FramePose = serde_json::from_str(&line).with_context(|| format!("{} line {}: not a pose or holistic line", path.display(), k + 1))?;
            rec.push(frames, &f).with_context(|| format!("{} line {}", path.display(), k + 1))?;
            frames += 1;
        }
        if frames == 0 {
            bail!("{}: no frames", path.display());
        }
    } else {
        let input = a.video.as_ref().or(a.frames.as_ref()).expect("clap requires an input");
        if a.video.is_some() && !input.is_file() {
            bail!("--video {}: no such video file", input.display());
        }
        let source = Source::of(input)?;
        let kind = match rec.views.estimation() {
            Estimation::Pose => Kind::Pose,
            Estimation::Holistic => Kind::Holistic,
        };
        let est = Estimator::load(&a.estimation, kind, a.threads, true, Estimator::video_sessions(kind))?;
        let name = input.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
        let total = source.known_len().map(|n| n as u64).or_else(|| skelfuse_hands::recordings::frame_count(input));
        let bar = super::recordings::bar("recognize", a.quiet, total.unwrap_or(0));
        let mut painter = Painter::default();
        let mut writer: Option<VideoWriter> = None;
        let mut saved = String::new();
        let holistic = est.is_holistic();
        how = est.describe();
        t0 = std::time::Instant::now();
        let done = est.each_frame(&name, &source, |t, img, e| {
            let f = e.line(source.frame_name(t), &img, holistic);
            rec.push(t, &f)?;
            if let Some(path) = &a.overlay {
                let w = match &mut writer {
                    Some(w) => w,
                    None => writer.insert(VideoWriter::create(path, img.width(), img.height(), fps)?),
                };
                w.push(t, &painter.draw(&img, &f, rec.current.as_deref())?)?;
            }
            if a.save_skeletons.is_some() {
                saved += &serde_json::to_string(&f)?;
                saved.push('\n');
            }
            frames = t + 1;
            bar.inc(1);
            Ok(())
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
    }
    if let (Some(p), Output::File(text)) = (&a.out, &rec.out) {
        super::write_atomic(p, text.as_bytes())?;
    }
    if frames < a.window {
        eprintln!("note: {frames} frames, fewer than one window of {} (--window): no prediction", a.window);
    }
    let secs = t0.elapsed().as_secs_f64();
    if !a.quiet {
        eprintln!("{frames} frames, {} windows; {:.1} frames/s from the first frame to the last label ({how})", rec.windows, frames as f64 / secs);
    }
    Ok(())
}
