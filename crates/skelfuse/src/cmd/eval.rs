//! `skelfuse eval`: a run's best model on a split.

#[cfg(feature = "torch")]
use super::classifier::RuntimeArg;
use anyhow::{Context, Result};
use clap::Args;
use skelfuse_nn::run::config::DeviceChoice;
use skelfuse_nn::run::dir::RunDir;
use std::path::PathBuf;

#[derive(Debug, Args)]
pub struct EvalArgs {
    /// Run directory.
    #[arg(long)]
    pub run: PathBuf,
    /// Split to evaluate.
    #[arg(long, default_value = "test")]
    pub split: String,
    /// Dataset directory (default: the run's data.dir); another dataset of the same views (one
    /// imported without a training split, for example) is evaluated with the run's own
    /// normalization, its classes matched by name.
    #[arg(long)]
    pub data: Option<PathBuf>,
    /// Print the metrics as JSON.
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub model: super::classifier::ModelRuntimeArgs,
}

pub fn run(a: EvalArgs) -> Result<()> {
    let rd = RunDir::new(&a.run);
    let cfg = rd.read_config()?;
    let classes = rd.read_encoder()?.classes;
    let data = a.data.clone().unwrap_or(cfg.data.dir.clone());
    let ds = skelfuse_nn::infer::classifier::open_data(&cfg.data, &data).with_context(|| format!("cannot read the dataset in {}", data.display()))?;
    let m = match a.model.model_runtime {
        // libtorch: through the training's input pipeline and compute settings.
        #[cfg(feature = "torch")]
        RuntimeArg::Auto | RuntimeArg::Torch => skelfuse_nn::train::evaluate_run_split(&a.run, &ds, &a.split, None)?,
        runtime => {
            let (enc, model) = super::classifier::load(&a.run, runtime, DeviceChoice::Cpu, None)?;
            model.evaluate_split(&ds, &enc, &a.split, cfg.optim.batch_size)?
        }
    };
    if a.json {
        println!(
            "{}",
            serde_json::json!({"split": a.split, "top1": m.top1, "macc": m.macc, "per_class": m.per_class, "confusion": m.confusion, "samples": m.samples})
        );
    } else {
        println!("{} on {} ({} clips): mAcc {:.4}  top-1 {:.4}", a.run.display(), a.split, m.samples, m.macc, m.top1);
        for (c, r) in classes.iter().zip(&m.per_class) {
            println!("  {c:24} {}", r.map(|v| format!("{v:.3}")).unwrap_or_else(|| "-".into()));
        }
    }
    Ok(())
}
