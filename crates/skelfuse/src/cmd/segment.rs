//! `skelfuse segment`: every frame of each continuous recording of a split labelled with a run
//! ([`skelfuse_nn::infer::segment`]), scored against the recordings' own frame labels as temporal
//! action segmentation is scored ([`skelfuse_core::segmentation`]), with a timeline per
//! recording. Everything is computed before anything is written, so bad input writes nothing;
//! each file is written to a temporary name and renamed.

use crate::cli::device;
use crate::report::esc;
use anyhow::{bail, Context, Result};
use clap::Args;
use serde_json::{json, Map, Value};
use skelfuse_core::pose_file::FramePose;
use skelfuse_core::segmentation::{combine, score, segments, SegmentationMetrics, F1_OVERLAPS};
use skelfuse_data::Dataset;
use skelfuse_nn::infer::segment::{clip_probabilities, filled, labels_of, segment_clip, FrameLabels, SegmentOptions, SegmentTiming};
use skelfuse_nn::run::config::DeviceChoice;
use std::path::{Path, PathBuf};
use std::time::Instant;

#[derive(Debug, Args)]
#[command(group(clap::ArgGroup::new("unlabelled").args(["skeletons", "video"])))]
pub struct SegmentArgs {
    /// Run directory (one trained on windows, `[data] windows`, knows its window length and has
    /// a background class; a run trained on clips needs --window).
    #[arg(long)]
    pub run: PathBuf,
    /// Dataset directory with continuous recordings (default: the run's data.dir).
    #[arg(long, conflicts_with = "unlabelled")]
    pub data: Option<PathBuf>,
    /// An unlabelled recording instead of a dataset: the JSON lines of `skelfuse pose` or
    /// `skelfuse holistic` (of a video: `skelfuse holistic --frames VIDEO --out FILE.jsonl`),
    /// read as `recognize --skeletons` reads them. Writes the frames, segments and timeline;
    /// metrics only with --labels.
    #[arg(long, value_name = "FILE.jsonl")]
    pub skeletons: Option<PathBuf>,
    /// An unlabelled video instead (decoded with ffmpeg): the skeletons the run reads are
    /// estimated in video mode as `recognize --video` estimates them (pose, or holistic where the
    /// run reads hands), then segmented as --skeletons would be.
    #[arg(long, value_name = "FILE", conflicts_with = "skeletons")]
    pub video: Option<PathBuf>,
    /// With --video: also write the estimated skeletons as `pose`/`holistic` lines (what
    /// --skeletons reads, to segment again without estimating).
    #[arg(long, value_name = "FILE.jsonl", requires = "video")]
    pub save_skeletons: Option<PathBuf>,
    /// The true labels of --skeletons or --video: one class name per line per frame (the run's
    /// classes; its background's name between actions), to score the segmentation.
    #[arg(long, value_name = "FILE.txt", requires = "unlabelled")]
    pub labels: Option<PathBuf>,
    /// Split whose recordings are labelled.
    #[arg(long, default_value = "test")]
    pub split: String,
    /// Output directory: RECORDING.frames.txt, RECORDING.png, segments.jsonl, metrics.json.
    #[arg(long)]
    pub out: PathBuf,
    /// Causal labelling: a frame takes only the latest window that ends at or before it, and
    /// smoothing looks at no later frame (detection delay and false starts are reported).
    #[arg(long)]
    pub online: bool,
    /// Frames between window starts (default: the run's window stride, else 4).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..))]
    pub stride: Option<u64>,
    /// Frames per window (default: the run's window length).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..))]
    pub window: Option<u64>,
    /// Remove segments shorter than N frames (0: no smoothing).
    #[arg(long, value_name = "N", default_value_t = 8)]
    pub min_segment: usize,
    /// Windows per forward pass.
    #[arg(long, default_value_t = 64, value_parser = clap::value_parser!(u64).range(1..))]
    pub batch: u64,
    /// Device of the model (libtorch's; the ONNX runtimes compute on the CPU).
    #[arg(long, value_parser = device(), default_value = "cpu")]
    pub device: DeviceChoice,
    #[command(flatten)]
    pub model: super::classifier::ModelRuntimeArgs,
    /// Replace the outputs of an earlier segmentation in --out.
    #[arg(long)]
    pub force: bool,
    /// Leave out the run's refinement stage (`skelfuse refine`; used offline where the run has
    /// one).
    #[arg(long)]
    pub no_refine: bool,
    /// With --video: frame files decoded ahead on this many threads (0: one per core).
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
    #[command(flatten)]
    pub estimation: super::pose::EstimationArgs,
    /// No progress bar (--video's estimation).
    #[arg(long)]
    pub quiet: bool,
}

/// The run's refinement stage where offline segmentation uses it.
#[cfg(feature = "torch")]
fn refiner(a: &SegmentArgs, enc: &skelfuse_nn::run::encoder::EncoderState) -> Result<Option<Refiner>> {
    Ok(match Refiner::load(&a.run, a.device.resolve()?)? {
        Some(_) if a.no_refine => None,
        Some(_) if a.online => {
            eprintln!("note: the run's refinement stage looks at later frames; --online segments without it");
            None
        }
        Some((_, info)) if info.classes != enc.classes => {
            bail!(
                "{}: the refinement stage's classes ({}) are not the run's ({}); run `skelfuse refine` again",
                a.run.display(),
                info.classes.join(", "),
                enc.classes.join(", ")
            )
        }
        found => found.map(|(r, _)| r),
    })
}

#[cfg(feature = "torch")]
use skelfuse_nn::models::refine::Refiner;

/// A build without libtorch has no refinement stage to run: it refuses a run with one unless
/// told to leave it out.
#[cfg(not(feature = "torch"))]
enum Refiner {}

#[cfg(not(feature = "torch"))]
impl Refiner {
    fn refine(&self, _: &[Vec<f32>]) -> Result<Vec<Vec<f32>>> {
        match *self {}
    }
}

#[cfg(not(feature = "torch"))]
fn refiner(a: &SegmentArgs, _: &skelfuse_nn::run::encoder::EncoderState) -> Result<Option<Refiner>> {
    let (_, info) = skelfuse_nn::run::dir::RunDir::new(&a.run).refinement();
    if info.exists() && !a.no_refine && !a.online {
        bail!(
            "{}: the run has a refinement stage, which runs on libtorch, and this build (the deploy build) has none: pass --no-refine to segment without it, or segment with the default build",
            info.display()
        );
    }
    Ok(None)
}

/// One labelled recording: its id, true and predicted class per frame (run class indices; a
/// background frame of a run without a background class gets the index after its classes).
struct Labelled {
    id: String,
    truth: Option<Vec<usize>>,
    pred: FrameLabels,
}

/// What `segment` reads: the recordings, their dataset (None for skeleton lines or a video),
/// the background's name, the frame rate, where they came from, and the poses estimated from a
/// video (for `--save-skeletons`).
struct Inputs {
    inputs: Vec<Input>,
    ds: Option<Dataset>,
    background: String,
    fps: f64,
    data: PathBuf,
    estimated: Option<Vec<FramePose>>,
}

/// The classes scored (the run's, and the background after them where the run lacks it), the
/// background's index among them, and the run class a frame no window speaks for takes.
struct Classes {
    names: Vec<String>,
    bg: usize,
    fallback: usize,
}

pub fn run(a: SegmentArgs) -> Result<()> {
    let t_all = Instant::now();
    let cfg = skelfuse_nn::run::dir::RunDir::new(&a.run).read_config()?;
    let (enc, model) = super::classifier::load(&a.run, a.model.model_runtime, a.device, None)?;
    let refiner = refiner(&a, &enc)?;
    let opts = options(&a, cfg.data.windows)?;
    check_out(&a.out, a.force)?;
    let mut read = read_inputs(&a, &cfg, &enc)?;
    let classes = scored_classes(&enc.classes, &read.background);
    let labels_truth = match (&a.labels, &read.inputs[..]) {
        (Some(path), [Input::Clip(clip)]) => Some(read_labels(path, clip.body.frames(), &classes.names)?),
        _ => None,
    };
    let (done, timing) = label_inputs(&a, &mut read, &classes, labels_truth, &model, &enc, refiner.as_ref(), &opts)?;
    let seconds = t_all.elapsed().as_secs_f64();
    let (metrics, overall) = metrics_of(&a, &read, &classes, &done, &opts, refiner.is_some(), &timing, seconds)?;
    // Everything is known: write.
    write_outputs(&a, &read, &classes, &done, &metrics)?;
    print_summary(&a, &read, &classes, &done, &opts, overall.as_ref(), &timing, seconds);
    Ok(())
}

/// The windows segmented: the run's (or `--window`, which a run trained on clips needs), every
/// `--stride` frames.
fn options(a: &SegmentArgs, trained: Option<skelfuse_data::windows::WindowSpec>) -> Result<SegmentOptions> {
    let window = match (a.window, trained) {
        (Some(w), _) => w as usize,
        (None, Some(w)) => w.length,
        (None, None) => bail!("the run {} was trained on clips, not on windows of recordings: give --window N (frames per window)", a.run.display()),
    };
    Ok(SegmentOptions {
        window,
        stride: a.stride.map(|s| s as usize).or(trained.map(|w| w.stride)).unwrap_or(4),
        online: a.online,
        label: trained.map_or(skelfuse_data::windows::WindowLabel::Centre, |w| w.label),
        min_segment: a.min_segment,
        batch: a.batch as usize,
        threads: 0,
    })
}

/// Reads what is segmented: skeleton lines, a video (its poses estimated), or a split of a
/// dataset's recordings.
fn read_inputs(a: &SegmentArgs, cfg: &skelfuse_nn::run::config::TrainConfig, enc: &skelfuse_nn::run::encoder::EncoderState) -> Result<Inputs> {
    // The background's name: the dataset's, or (for skeleton lines and videos) the run's last
    // class where the run was trained on windows.
    let unlabelled_bg = || {
        if cfg.data.windows.is_some() {
            enc.classes.last().cloned().unwrap_or_default()
        } else {
            skelfuse_data::manifest::DEFAULT_BACKGROUND.to_string()
        }
    };
    let video_views =
        |path: &Path| skelfuse_nn::infer::video::VideoViews::of(enc).with_context(|| format!("the run {} cannot read {}", a.run.display(), path.display()));
    let one =
        |clip, fps, data: &Path, estimated| Inputs { inputs: vec![clip], ds: None, background: unlabelled_bg(), fps, data: data.to_path_buf(), estimated };
    Ok(match (&a.skeletons, &a.video) {
        (Some(path), _) => {
            let views = video_views(path)?;
            let clip = skeleton_clip(path, &read_pose_lines(path)?, enc, &views, 30.0)?;
            one(clip, 30.0, path, None)
        }
        (None, Some(path)) => {
            let views = video_views(path)?;
            let (poses, fps) = estimate_video(path, &views, a)?;
            let clip = skeleton_clip(path, &poses, enc, &views, fps)?;
            one(clip, fps, path, Some(poses))
        }
        (None, None) => {
            let data = a.data.clone().unwrap_or(cfg.data.dir.clone());
            let ds = super::open(&data)?;
            ds.require_recordings(&data, "segment")?;
            skelfuse_nn::infer::classifier::check_views(&ds, enc).with_context(|| format!("the run {} cannot read {}", a.run.display(), data.display()))?;
            let recs = ds.split_recordings(&a.split);
            if recs.is_empty() {
                let splits: std::collections::BTreeSet<&str> = ds.manifest.recordings.iter().map(|r| r.split.as_str()).collect();
                bail!(
                    "{}: no recording in split {:?} (the recordings' splits: {})",
                    data.display(),
                    a.split,
                    splits.into_iter().collect::<Vec<_>>().join(", ")
                );
            }
            let background = ds.manifest.background_name().to_string();
            let fps = ds.manifest.fps as f64;
            Inputs { inputs: recs.into_iter().map(Input::Recording).collect(), ds: Some(ds), background, fps, data, estimated: None }
        }
    })
}

fn scored_classes(run_classes: &[String], background: &str) -> Classes {
    let mut names = run_classes.to_vec();
    if !names.iter().any(|c| c == background) {
        names.push(background.to_string());
    }
    let bg = names.iter().position(|c| c == background).expect("pushed above");
    Classes { names, bg, fallback: bg.min(run_classes.len() - 1) }
}

/// Labels every frame of every input (refined by the run's refinement stage where it has one);
/// the inputs are taken out of `read`.
#[allow(clippy::too_many_arguments)]
fn label_inputs(
    a: &SegmentArgs,
    read: &mut Inputs,
    classes: &Classes,
    labels_truth: Option<Vec<usize>>,
    model: &super::classifier::Classifier,
    enc: &skelfuse_nn::run::encoder::EncoderState,
    refiner: Option<&Refiner>,
    opts: &SegmentOptions,
) -> Result<(Vec<Labelled>, SegmentTiming)> {
    let inputs = std::mem::take(&mut read.inputs);
    let ds = read.ds.as_ref();
    let total: usize = inputs.iter().map(|i| i.frames(ds)).sum();
    eprintln!(
        "segmenting {} recording(s) ({total} frames) of {} with {}: windows of {} frames every {}, {}{}, segments under {} frames removed",
        inputs.len(),
        read.data.display(),
        a.run.display(),
        opts.window,
        opts.stride,
        if opts.online { "online (causal)" } else { "offline" },
        if refiner.is_some() { ", refined by its refinement stage" } else { "" },
        opts.min_segment
    );
    let mut timing = SegmentTiming::default();
    let mut done = Vec::with_capacity(inputs.len());
    let n_inputs = inputs.len();
    for (n, input) in inputs.into_iter().enumerate() {
        let (id, clip, truth) = match (input, ds) {
            (Input::Recording(r), Some(ds)) => {
                let info = &ds.manifest.recordings[r];
                let truth = truth_labels(ds, r, &classes.names, &read.data)?;
                let clip = skelfuse_data::dataset::assemble(ds.recording_raw(r, enc.selection, 0..info.frames)?, enc.selection)?;
                (info.id.clone(), clip, Some(truth))
            }
            (Input::Clip(clip), _) => (clip.id.clone(), *clip, labels_truth.clone()),
            (Input::Recording(_), None) => unreachable!("recordings come with their dataset"),
        };
        let (pred, t) = match refiner {
            Some(r) => {
                let (probs, t) = clip_probabilities(model, enc, &clip, opts).with_context(|| format!("recording {id}"))?;
                let refined = r.refine(&filled(&probs, enc.classes.len(), classes.fallback)).with_context(|| format!("refining recording {id}"))?;
                (labels_of(&refined.into_iter().map(Some).collect::<Vec<_>>(), classes.fallback, opts), t)
            }
            None => segment_clip(model, enc, &clip, classes.fallback, opts).with_context(|| format!("recording {id}"))?,
        };
        timing.add(&t);
        eprintln!("  [{}/{n_inputs}] {id}: {} frames, {} windows", n + 1, clip.body.frames(), t.windows);
        done.push(Labelled { id, truth, pred });
    }
    Ok((done, timing))
}

/// `metrics.json`: the scores overall and per recording (where there are labels), the settings
/// and the timing; and the overall scores.
#[allow(clippy::too_many_arguments)]
fn metrics_of(
    a: &SegmentArgs,
    read: &Inputs,
    classes: &Classes,
    done: &[Labelled],
    opts: &SegmentOptions,
    refined: bool,
    timing: &SegmentTiming,
    seconds: f64,
) -> Result<(Value, Option<SegmentationMetrics>)> {
    let mut scores = Vec::with_capacity(done.len());
    let mut per_recording = Map::new();
    for l in done {
        if let Some(truth) = &l.truth {
            let s = score(truth, &l.pred.labels, classes.names.len(), Some(classes.bg)).with_context(|| format!("scoring recording {}", l.id))?;
            per_recording.insert(l.id.clone(), metrics_json(&combine(std::slice::from_ref(&s), read.fps)?, &classes.names, opts.online));
            scores.push(s);
        }
    }
    let overall = if scores.is_empty() { None } else { Some(combine(&scores, read.fps)?) };
    let mut metrics = overall.as_ref().map_or_else(|| json!({}), |o| metrics_json(o, &classes.names, opts.online));
    let frames: usize = done.iter().map(|l| l.pred.labels.len()).sum();
    let obj = metrics.as_object_mut().expect("an object");
    obj.insert("recordings".into(), Value::Object(per_recording));
    obj.insert(
        "settings".into(),
        json!({"run": a.run, "data": read.data, "split": a.split, "window": opts.window, "stride": opts.stride, "online": opts.online, "window_label": opts.label.name(),
               "min_segment": opts.min_segment, "refined": refined, "background": read.background, "classes": classes.names, "fps": read.fps}),
    );
    obj.insert(
        "timing".into(),
        json!({"windows": timing.windows, "encode_s": timing.encode_s, "model_s": timing.model_s, "total_s": seconds,
               "real_time_factor": frames as f64 / read.fps / seconds.max(1e-9)}),
    );
    Ok((metrics, overall))
}

/// Writes the frame labels, segments and timeline of every recording, the estimated skeletons
/// where asked, and `metrics.json`, each to a temporary name renamed when done.
fn write_outputs(a: &SegmentArgs, read: &Inputs, classes: &Classes, done: &[Labelled], metrics: &Value) -> Result<()> {
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    let mut lines = String::new();
    for l in done {
        let names: String = l.pred.labels.iter().map(|&c| format!("{}\n", classes.names[c])).collect();
        super::write_atomic(&a.out.join(format!("{}.frames.txt", l.id)), names.as_bytes())?;
        for s in segments(&l.pred.labels) {
            let conf = l.pred.confidence[s.start..=s.end].iter().map(|&v| v as f64).sum::<f64>() / s.len() as f64;
            lines += &serde_json::to_string(
                &json!({"recording": l.id, "class": classes.names[s.class], "start_frame": s.start, "end_frame": s.end, "confidence": conf}),
            )?;
            lines.push('\n');
        }
        let png = crate::report::svg_to_png(&timeline_svg(&l.id, l.truth.as_deref(), &l.pred.labels, &classes.names, classes.bg))?;
        super::write_atomic(&a.out.join(format!("{}.png", l.id)), &png)?;
    }
    super::write_atomic(&a.out.join("segments.jsonl"), lines.as_bytes())?;
    if let (Some(p), Some(poses)) = (&a.save_skeletons, &read.estimated) {
        let mut text = String::new();
        for f in poses {
            text += &serde_json::to_string(f)?;
            text.push('\n');
        }
        super::write_atomic(p, text.as_bytes())?;
    }
    super::write_atomic(&a.out.join("metrics.json"), serde_json::to_string_pretty(metrics)?.as_bytes())?;
    Ok(())
}

/// The summary on stdout: the scores (or the segments found, where there are no labels), the
/// online delays, the speed.
#[allow(clippy::too_many_arguments)]
fn print_summary(
    a: &SegmentArgs,
    read: &Inputs,
    classes: &Classes,
    done: &[Labelled],
    opts: &SegmentOptions,
    overall: Option<&SegmentationMetrics>,
    timing: &SegmentTiming,
    seconds: f64,
) {
    let frames: usize = done.iter().map(|l| l.pred.labels.len()).sum();
    let Some(overall) = overall else {
        let segs = done.iter().map(|l| segments(&l.pred.labels).iter().filter(|s| s.class != classes.bg).count()).sum::<usize>();
        println!(
            "{} ({frames} frames{}): {segs} action segments; no labels to score against (--labels)",
            read.data.display(),
            if opts.online { ", online" } else { "" }
        );
        return;
    };
    println!(
        "{} on {} recordings ({} frames){}: MoF {:.1}  edit {:.1}  F1@10 {:.1}  F1@25 {:.1}  F1@50 {:.1}",
        if a.skeletons.is_some() || a.video.is_some() { "the recording" } else { a.split.as_str() },
        done.len(),
        frames,
        if opts.online { ", online" } else { "" },
        overall.mof,
        overall.edit,
        overall.f1[0],
        overall.f1[1],
        overall.f1[2]
    );
    if opts.online {
        println!(
            "  detection delay: mean {} frames, median {} ({} of {} segments missed); false starts {:.2} per minute",
            overall.delay_mean.map_or("-".into(), |v| format!("{v:.1}")),
            overall.delay_median.map_or("-".into(), |v| format!("{v:.1}")),
            overall.missed,
            overall.true_segments,
            overall.false_starts_per_minute
        );
    }
    println!(
        "  {} windows in {:.1}s (encoding {:.1}s, model {:.1}s): {:.0}x real time; wrote {}",
        timing.windows,
        seconds,
        timing.encode_s,
        timing.model_s,
        frames as f64 / read.fps / seconds.max(1e-9),
        a.out.display()
    );
}

/// What is segmented: a dataset's recording (by index), or a clip read from skeleton lines.
enum Input {
    Recording(usize),
    Clip(Box<skelfuse_core::Clip>),
}

impl Input {
    fn frames(&self, ds: Option<&Dataset>) -> usize {
        match (self, ds) {
            (Input::Recording(r), Some(ds)) => ds.manifest.recordings[*r].frames,
            (Input::Clip(c), _) => c.body.frames(),
            (Input::Recording(_), None) => 0,
        }
    }
}

/// The `pose`/`holistic` lines of a file, in order.
fn read_pose_lines(path: &Path) -> Result<Vec<FramePose>> {
    use std::io::BufRead;
    let file = std::fs::File::open(path).with_context(|| format!("opening {}", path.display()))?;
    let mut poses = Vec::new();
    for (k, line) in std::io::BufReader::new(file).lines().enumerate() {
        let line = line.with_context(|| format!("reading {}", path.display()))?;
        if line.trim().is_empty() {
            continue;
        }
        poses.push(serde_json::from_str(&line).with_context(|| format!("{} line {}: not a pose or holistic line", path.display(), k + 1))?);
    }
    Ok(poses)
}

/// The skeletons of a video, estimated in video mode as `recognize --video` estimates them for
/// the run's views; and the video's frame rate.
fn estimate_video(path: &Path, views: &skelfuse_nn::infer::video::VideoViews, a: &SegmentArgs) -> Result<(Vec<FramePose>, f64)> {
    use super::pose::{Estimator, Kind};
    if !path.is_file() {
        bail!("--video {}: no such video file", path.display());
    }
    let kind = match views.estimation() {
        skelfuse_nn::infer::video::Estimation::Pose => Kind::Pose,
        skelfuse_nn::infer::video::Estimation::Holistic => Kind::Holistic,
    };
    let source = skelfuse_hands::recordings::Source::of(path)?;
    let est = Estimator::load(&a.estimation, kind, a.threads, true, Estimator::video_sessions(kind))?;
    let name = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    let total = source.known_len().map(|n| n as u64).or_else(|| skelfuse_hands::recordings::frame_count(path));
    let bar = super::recordings::bar("estimating", a.quiet, total.unwrap_or(0));
    let holistic = est.is_holistic();
    let mut poses = Vec::new();
    est.each_frame(&name, &source, |t, img, e| {
        poses.push(e.line(source.frame_name(t), &img, holistic));
        bar.inc(1);
        Ok(())
    })?;
    bar.finish_and_clear();
    eprintln!("{}: {} frames estimated ({})", path.display(), poses.len(), est.describe());
    Ok((poses, skelfuse_hands::frame::frame_rate(path).unwrap_or(30.0)))
}

/// Frames of `pose`/`holistic` estimates (of `path`, at `fps`) as one assembled clip of the
/// run's views (as `stream` and `recognize` turn frames into windows).
fn skeleton_clip(
    path: &Path,
    poses: &[FramePose],
    enc: &skelfuse_nn::run::encoder::EncoderState,
    views: &skelfuse_nn::infer::video::VideoViews,
    fps: f64,
) -> Result<Input> {
    if poses.is_empty() {
        bail!("{}: no frames", path.display());
    }
    let n = poses.len();
    let mut streamer = skelfuse_nn::infer::stream::Streamer::new(enc.clone(), n, n)?;
    let mut whole = None;
    for (t, f) in poses.iter().enumerate() {
        let line = views.line(f, t as f64 / fps).map_err(|e| anyhow::anyhow!("{} frame {} ({}): {e}", path.display(), t + 1, f.frame))?;
        if let Some(w) = streamer.push_line(line).with_context(|| format!("{} frame {}", path.display(), t + 1))? {
            whole = Some(w);
        }
    }
    let mut clip = whole.expect("the last frame completes the one window").clip;
    clip.id = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "recording".into());
    Ok(Input::Clip(Box::new(clip)))
}

/// A labels file: one class name per line per frame, each one of `classes`.
fn read_labels(path: &Path, frames: usize, classes: &[String]) -> Result<Vec<usize>> {
    let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let lines: Vec<&str> = text.lines().map(str::trim).filter(|l| !l.is_empty()).collect();
    if lines.len() != frames {
        bail!("{}: {} labels for {frames} frames (one per frame)", path.display(), lines.len());
    }
    lines
        .iter()
        .enumerate()
        .map(|(t, l)| {
            classes
                .iter()
                .position(|c| c == l)
                .with_context(|| format!("{} line {}: class {l:?} is not one of the run's ({})", path.display(), t + 1, classes.join(", ")))
        })
        .collect()
}

/// Refuses to mix with an earlier segmentation's outputs unless `force`.
fn check_out(out: &Path, force: bool) -> Result<()> {
    if out.join("metrics.json").exists() && !force {
        bail!("{} already holds a segmentation (metrics.json); pass --force to replace it", out.display());
    }
    Ok(())
}

/// Recording `r`'s frame labels as indices into `classes` (the background by name).
pub(crate) fn truth_labels(ds: &Dataset, r: usize, classes: &[String], dir: &Path) -> Result<Vec<usize>> {
    let info = &ds.manifest.recordings[r];
    let bg = ds.manifest.background_name();
    // The run's index of each dataset class, and of the background (None: the run lacks it).
    let of = |name: &str| classes.iter().position(|c| c == name);
    let map: Vec<Option<usize>> = ds.manifest.classes.iter().map(|c| of(c)).collect();
    let background = of(bg);
    info.frame_labels()
        .into_iter()
        .enumerate()
        .map(|(t, l)| {
            l.map_or(background, |c| map[c]).with_context(|| {
                let name = l.map_or(bg, |c| ds.manifest.classes[c].as_str());
                format!("{}: recording {} frame {t}: class {name:?} is not one of the run's classes ({})", dir.display(), info.id, classes.join(", "))
            })
        })
        .collect()
}

/// The metrics as `metrics.json` spells them (percent; F1 under `f1@K`).
fn metrics_json(m: &SegmentationMetrics, classes: &[String], online: bool) -> Value {
    let mut o = Map::new();
    o.insert("mof".into(), json!(m.mof));
    o.insert("edit".into(), json!(m.edit));
    for (k, v) in F1_OVERLAPS.iter().zip(m.f1) {
        o.insert(format!("f1@{k}"), json!(v));
    }
    o.insert("frames".into(), json!(m.frames));
    o.insert("class_recall".into(), Value::Object(classes.iter().zip(&m.class_recall).map(|(c, r)| (c.clone(), json!(r))).collect()));
    let class_f1 = |k: usize| Value::Object(classes.iter().zip(&m.class_f1).map(|(c, f)| (c.clone(), json!(f.map(|f| f[k])))).collect());
    for (k, overlap) in F1_OVERLAPS.iter().enumerate() {
        o.insert(format!("class_f1@{overlap}"), class_f1(k));
    }
    if online {
        o.insert("delay_mean_frames".into(), json!(m.delay_mean));
        o.insert("delay_median_frames".into(), json!(m.delay_median));
        o.insert("missed".into(), json!(m.missed));
        o.insert("true_segments".into(), json!(m.true_segments));
        o.insert("false_starts_per_minute".into(), json!(m.false_starts_per_minute));
    }
    Value::Object(o)
}

/// A colour per class (the background light grey).
fn colour(class: usize, background: usize) -> String {
    const PALETTE: [&str; 12] =
        ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#17becf", "#bcbd22", "#7f7f7f", "#aec7e8", "#ffbb78"];
    if class == background {
        "#e6e6e6".into()
    } else {
        PALETTE[class % PALETTE.len()].into()
    }
}

/// The timeline of one recording: ground truth above, prediction below, one colour per class,
/// a legend of the classes that occur.
pub fn timeline_svg(id: &str, truth: Option<&[usize]>, pred: &[usize], classes: &[String], background: usize) -> String {
    let (w, left, bar) = (1000.0f64, 110.0f64, 28.0f64);
    let frames = pred.len().max(1) as f64;
    let x = |t: usize| left + (w - left - 10.0) * t as f64 / frames;
    let used: Vec<usize> = truth.unwrap_or_default().iter().chain(pred).copied().collect::<std::collections::BTreeSet<_>>().into_iter().collect();
    let rows = used.len().div_ceil(4);
    let bars: Vec<(&str, &[usize])> = match truth {
        Some(t) => vec![("truth", t), ("predicted", pred)],
        None => vec![("predicted", pred)],
    };
    let h = 60.0 + bars.len() as f64 * (bar + 8.0) + 20.0 * rows as f64 + 10.0;
    let mut s = format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w}\" height=\"{h}\" font-family=\"sans-serif\" font-size=\"13\">\
         <text x=\"10\" y=\"20\" font-size=\"15\">{} ({} frames)</text>",
        esc(id),
        pred.len()
    );
    for (row, (name, labels)) in bars.iter().copied().enumerate() {
        let y = 35.0 + row as f64 * (bar + 8.0);
        s += &format!("<text x=\"10\" y=\"{:.1}\">{name}</text>", y + bar * 0.65);
        for seg in segments(labels) {
            s += &format!(
                "<rect x=\"{:.2}\" y=\"{y:.1}\" width=\"{:.2}\" height=\"{bar}\" fill=\"{}\"/>",
                x(seg.start),
                (x(seg.end + 1) - x(seg.start)).max(0.5),
                colour(seg.class, background)
            );
        }
    }
    let ly = 35.0 + bars.len() as f64 * (bar + 8.0) + 12.0;
    for (k, &c) in used.iter().enumerate() {
        let (lx, yy) = (10.0 + 245.0 * (k % 4) as f64, ly + 20.0 * (k / 4) as f64);
        s += &format!(
            "<rect x=\"{lx:.1}\" y=\"{:.1}\" width=\"14\" height=\"14\" fill=\"{}\" stroke=\"#999\"/><text x=\"{:.1}\" y=\"{:.1}\">{}</text>",
            yy - 11.0,
            colour(c, background),
            lx + 20.0,
            yy,
            esc(&classes[c])
        );
    }
    s += "</svg>";
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_timeline_renders_with_a_legend() {
        let classes: Vec<String> = ["a", "b<c", "background"].iter().map(|s| s.to_string()).collect();
        let svg = timeline_svg("rec", Some(&[2, 0, 0, 1, 2]), &[2, 0, 1, 1, 2], &classes, 2);
        assert!(svg.contains(">truth<"));
        assert!(!timeline_svg("rec", None, &[2, 0, 1, 1, 2], &classes, 2).contains(">truth<"));
        assert!(svg.contains("b&lt;c") && svg.contains("#e6e6e6"));
        let png = crate::report::svg_to_png(&svg).unwrap();
        assert_eq!(&png[1..4], b"PNG");
    }
}
