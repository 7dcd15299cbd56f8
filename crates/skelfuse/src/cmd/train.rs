//! `skelfuse train`: one run from a config, or `--resume` of a killed one.

use crate::cli::{device, memory_format, named, precision};
use anyhow::Result;
use clap::Args;
use skelfuse_nn::compute::MemoryFormat;
use skelfuse_nn::compute::Precision;
use skelfuse_nn::models::init::InitRule;
use skelfuse_nn::run::config::DeviceChoice;
use skelfuse_nn::run::config::TrainConfig;
use skelfuse_nn::run::dir::{Results, RunDir, RunStatus};
use skelfuse_nn::train::{self as training, Progress};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[derive(Debug, Args)]
pub struct TrainArgs {
    /// Experiment config (TOML), e.g. configs/synthetic-small.toml. Not needed with --resume.
    #[arg(long, required_unless_present = "resume")]
    pub config: Option<PathBuf>,
    /// Run directory to write (default: runs/NAME, the config's name).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Dataset directory (overrides data.dir).
    #[arg(long)]
    pub data: Option<PathBuf>,
    /// Epochs (overrides optim.epochs).
    #[arg(long)]
    pub epochs: Option<usize>,
    /// Maximum learning rate of the one-cycle schedule (overrides optim.schedule.max_lr).
    #[arg(long)]
    pub max_lr: Option<f64>,
    /// Stop after N optimizer steps, then validate, test and write the results (overrides
    /// optim.max_steps; the schedule keeps its full length). For smoke runs and benchmarks.
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u64).range(1..))]
    pub max_steps: Option<u64>,
    /// Seed (overrides seed).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Device (overrides device): cuda needs a libtorch that sees a GPU, auto takes it where
    /// present.
    #[arg(long, value_parser = device())]
    pub device: Option<DeviceChoice>,
    /// Precision of the forward pass (overrides precision): bf16 autocasts it to bfloat16 and
    /// needs a device with native bfloat16 (a GPU of compute capability 8.0+, or a CPU with
    /// AVX512-BF16 / AMX-BF16).
    #[arg(long, value_parser = precision())]
    pub precision: Option<Precision>,
    /// Memory format of images and convolution weights (overrides memory_format).
    #[arg(long, value_parser = memory_format())]
    pub memory_format: Option<MemoryFormat>,
    /// How fresh weights are drawn (overrides model.init): pytorch (torchvision's / timm's
    /// rules, the default) or tch (tch's layer defaults).
    #[arg(long, value_parser = named::<InitRule>(InitRule::NAMES))]
    pub init: Option<InitRule>,
    /// Weights to start from (overrides model.weights): a local checkpoint (safetensors,
    /// torch.save .pth), hf-hub:ORG/NAME (or hf-hub:ORG/NAME@REVISION) (for example
    /// hf-hub:timm/resnet50.tv_in1k), a torchvision URL or torchvision:ARCH.WEIGHTS; names are
    /// downloaded into the Hugging Face / torchvision caches on first use.
    #[arg(long, value_name = "FILE|NAME")]
    pub weights: Option<String>,
    /// Continue the run in this directory from its last finished epoch.
    #[arg(long, conflicts_with_all = ["config", "out", "data", "epochs", "max_lr", "max_steps", "seed", "precision", "memory_format", "init", "weights"])]
    pub resume: Option<PathBuf>,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

/// Exit status of a diverged training run (what `sweep` reads from its `train` processes).
pub const EXIT_DIVERGED: u8 = 3;

/// Runs training with a progress bar on stderr (epoch, step, loss, lr, last val mAcc, ETA).
pub fn run_training(cfg: &TrainConfig, out: &Path, resume: bool, quiet: bool) -> Result<Results> {
    let bar = if quiet { indicatif::ProgressBar::hidden() } else { indicatif::ProgressBar::new(0) };
    bar.set_style(
        indicatif::ProgressStyle::with_template("{prefix} [{bar:30}] {pos}/{len} steps  {msg}  ETA {eta}").expect("valid template").progress_chars("=> "),
    );
    let mut last_val = String::from("-");
    let mut steps_per_epoch = 1;
    let mut epochs = 1;
    let results = training::train(cfg, out, resume, &mut |p| match p {
        Progress::Start { epochs: e, steps_per_epoch: s, first_epoch } => {
            epochs = *e;
            steps_per_epoch = *s;
            bar.set_length((e * s) as u64);
            bar.set_position((first_epoch * s) as u64);
            bar.reset_eta();
        }
        Progress::Step { epoch, step, loss, lr } => {
            bar.set_prefix(format!("{} epoch {}/{epochs}", cfg.name, epoch + 1));
            bar.set_position((epoch * steps_per_epoch + step + 1) as u64);
            bar.set_message(format!("step {}/{steps_per_epoch} loss {loss:.4} lr {lr:.2e} val mAcc {last_val}", step + 1));
        }
        Progress::Epoch(r) => {
            last_val = format!("{:.3}", r.val_macc);
            if quiet {
                return;
            }
            bar.println(format!(
                "epoch {:3}: loss {:.4}  val top-1 {:.3}  mAcc {:.3}  ({:.1}s, {:.1}s waiting for input)",
                r.epoch, r.train_loss, r.val_top1, r.val_macc, r.seconds, r.input_wait_s
            ));
        }
    });
    bar.finish_and_clear();
    Ok(results?)
}

/// One line on stdout: the run's outcome.
pub fn print_results(run: &Path, r: &Results) {
    match (r.status, &r.test) {
        (RunStatus::Ok, Some(t)) => println!(
            "{}: ok, best epoch {} of {}{}; val mAcc {:.3}; test mAcc {:.3} (top-1 {:.3})",
            run.display(),
            r.best_epoch.unwrap_or(0),
            r.epochs_done,
            r.max_steps.map(|m| format!(" (stopped after {m} steps)")).unwrap_or_default(),
            r.val.as_ref().map(|v| v.macc).unwrap_or(0.0),
            t.macc,
            t.top1
        ),
        _ => println!("{}: {}: {}", run.display(), r.status, r.message.as_deref().unwrap_or("")),
    }
}

pub fn run(a: TrainArgs) -> Result<ExitCode> {
    let (cfg, out, resume) = match &a.resume {
        Some(run) => {
            let mut cfg = RunDir::new(run).read_config()?;
            if let Some(d) = a.device {
                cfg.device = d;
            }
            (cfg, run.clone(), true)
        }
        None => {
            let path = a.config.as_ref().expect("clap requires --config without --resume");
            let mut cfg = TrainConfig::from_toml(path)?;
            if let Some(d) = &a.data {
                cfg.data.dir = d.clone();
            }
            if let Some(e) = a.epochs {
                cfg.optim.epochs = e;
            }
            if let Some(lr) = a.max_lr {
                cfg.optim.schedule.max_lr = lr;
            }
            if let Some(m) = a.max_steps {
                cfg.optim.max_steps = Some(usize::try_from(m)?);
            }
            if let Some(s) = a.seed {
                cfg.seed = s;
            }
            if let Some(d) = a.device {
                cfg.device = d;
            }
            if let Some(i) = a.init {
                cfg.model.init = i;
            }
            if let Some(w) = &a.weights {
                cfg.model.weights = Some(w.clone());
            }
            if let Some(p) = a.precision {
                cfg.precision = p;
            }
            if let Some(f) = a.memory_format {
                cfg.memory_format = f;
            }
            let out = a.out.clone().unwrap_or_else(|| PathBuf::from("runs").join(&cfg.name));
            (cfg, out, false)
        }
    };
    cfg.validate()?;
    let r = run_training(&cfg, &out, resume, a.quiet)?;
    print_results(&out, &r);
    if r.status == RunStatus::Diverged {
        eprintln!("the run diverged: {}", r.message.as_deref().unwrap_or(""));
        return Ok(ExitCode::from(EXIT_DIVERGED));
    }
    Ok(ExitCode::SUCCESS)
}
