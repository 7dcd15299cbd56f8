//! `skelfuse refine`: trains a temporal refinement stage ([`skelfuse_nn::models::refine`]) over a
//! window-trained run's offline per-frame probabilities of the recordings of some splits, and
//! keeps it in the run (`refine.safetensors`, `refine.json`), where `segment` (offline) uses it.

use crate::cli::device;
use anyhow::{bail, Context, Result};
use clap::Args;
use skelfuse_nn::infer::segment::{clip_probabilities, filled, SegmentOptions};
use skelfuse_nn::models::refine::{RefineInfo, RefineSettings, Refiner};
use skelfuse_nn::run::config::DeviceChoice;
use std::path::PathBuf;
use std::time::Instant;

#[derive(Debug, Args)]
pub struct RefineArgs {
    /// Run directory, trained on windows of recordings (`[data] windows`); the stage is written
    /// into it, replacing an earlier one.
    #[arg(long)]
    pub run: PathBuf,
    /// Dataset directory with continuous recordings (default: the run's data.dir).
    #[arg(long)]
    pub data: Option<PathBuf>,
    /// Splits whose recordings it is trained on, comma-separated.
    #[arg(long, default_value = "train,val", value_delimiter = ',')]
    pub splits: Vec<String>,
    /// Passes over the recordings.
    #[arg(long, default_value_t = 50, value_parser = clap::value_parser!(u64).range(1..))]
    pub epochs: u64,
    /// Refinement stages (each reads the softmax of the one before).
    #[arg(long, default_value_t = 3, value_parser = clap::value_parser!(u64).range(1..))]
    pub stages: u64,
    /// Dilated residual layers per stage (dilations 1, 2, 4, ...).
    #[arg(long, default_value_t = 10, value_parser = clap::value_parser!(u64).range(1..=20))]
    pub layers: u64,
    /// Channels of the layers.
    #[arg(long, default_value_t = 64, value_parser = clap::value_parser!(u64).range(1..))]
    pub channels: u64,
    /// Adam's learning rate.
    #[arg(long, default_value_t = 5e-4)]
    pub lr: f64,
    /// Weight of the truncated smoothing loss.
    #[arg(long, default_value_t = 0.15)]
    pub smoothing: f64,
    /// Seed of the stage's initial weights and of the order of the recordings.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Frames between the windows whose probabilities it reads (default: the run's stride).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..))]
    pub stride: Option<u64>,
    /// Device of the run's model and of the stage.
    #[arg(long, value_parser = device(), default_value = "cpu")]
    pub device: DeviceChoice,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

pub fn run(a: RefineArgs) -> Result<()> {
    let t0 = Instant::now();
    let device = a.device.resolve()?;
    let (cfg, enc, model) = skelfuse_nn::infer::load::load_run(&a.run, device)?;
    let model = skelfuse_nn::infer::classifier::Classifier::Torch(Box::new(model));
    let Some(trained) = cfg.data.windows else {
        bail!("the run {} was trained on clips: a refinement stage refines a run trained on windows of recordings ([data] windows), whose last class is the background", a.run.display());
    };
    let settings = RefineSettings {
        stages: a.stages as usize,
        layers: a.layers as usize,
        channels: a.channels as usize,
        epochs: a.epochs as usize,
        lr: a.lr,
        smoothing: a.smoothing,
        seed: a.seed,
    };
    settings.check()?;
    let data = a.data.clone().unwrap_or(cfg.data.dir.clone());
    let ds = super::open(&data)?;
    ds.require_recordings(&data, "refine")?;
    skelfuse_nn::infer::classifier::check_views(&ds, &enc).with_context(|| format!("the run {} cannot read {}", a.run.display(), data.display()))?;
    let recs: Vec<usize> = a.splits.iter().flat_map(|s| ds.split_recordings(s)).collect();
    if recs.is_empty() {
        let splits: std::collections::BTreeSet<&str> = ds.manifest.recordings.iter().map(|r| r.split.as_str()).collect();
        bail!(
            "{}: no recording in the splits {} (the recordings' splits: {})",
            data.display(),
            a.splits.join(", "),
            splits.into_iter().collect::<Vec<_>>().join(", ")
        );
    }
    let opts = SegmentOptions {
        window: trained.length,
        stride: a.stride.map_or(trained.stride, |s| s as usize),
        online: false,
        label: trained.label,
        min_segment: 0,
        batch: 64,
        threads: 0,
    };
    let classes = &enc.classes;
    let fallback = classes.len() - 1;
    eprintln!("refining {}: the offline probabilities of {} recording(s) of {} ({})", a.run.display(), recs.len(), data.display(), a.splits.join(", "));
    let mut inputs = Vec::with_capacity(recs.len());
    let mut ids = Vec::with_capacity(recs.len());
    for &r in &recs {
        let info = &ds.manifest.recordings[r];
        let truth = super::segment::truth_labels(&ds, r, classes, &data)?;
        let clip = skelfuse_data::dataset::assemble(ds.recording_raw(r, enc.selection, 0..info.frames)?, enc.selection)?;
        let (probs, _) = clip_probabilities(&model, &enc, &clip, &opts).with_context(|| format!("recording {}", info.id))?;
        inputs.push((filled(&probs, classes.len(), fallback), truth));
        ids.push(info.id.clone());
    }
    let bar = if a.quiet { indicatif::ProgressBar::hidden() } else { indicatif::ProgressBar::new(settings.epochs as u64) };
    bar.set_style(indicatif::ProgressStyle::with_template("refine [{bar:30}] epoch {pos}/{len}  ETA {eta}  {msg}").expect("template").progress_chars("=> "));
    let (refiner, losses) = Refiner::train(&inputs, classes.len(), settings, device, |_, loss| {
        bar.set_message(format!("loss {loss:.4}"));
        bar.inc(1);
    })?;
    bar.finish_and_clear();
    let info = RefineInfo {
        settings,
        classes: classes.clone(),
        window: opts.window,
        stride: opts.stride,
        recordings: ids,
        losses,
        seconds: t0.elapsed().as_secs_f64(),
    };
    refiner.save(&a.run, &info)?;
    println!(
        "refinement stage of {} trained on {} recording(s) in {:.1}s: loss {:.4} -> {:.4}; `skelfuse segment` uses it offline (--no-refine: not)",
        a.run.display(),
        info.recordings.len(),
        info.seconds,
        info.losses[0],
        info.losses[info.losses.len() - 1]
    );
    Ok(())
}
