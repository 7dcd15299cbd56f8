//! `skelfuse bench-model`: a run's model on one of its runtimes, timed at batch 1 on one encoded
//! window of the run's views (encoding is the same on every runtime and is not timed); in both
//! builds, so that the deploy build's figures come from the deploy build.

use super::classifier::ModelRuntimeArgs;
use anyhow::Result;
use clap::Args;
use serde_json::json;
use skelfuse_nn::run::config::DeviceChoice;
use std::path::PathBuf;
use std::time::Instant;

#[derive(Debug, Args)]
pub struct BenchModelArgs {
    /// Run directory (for ort and tract: exported, with its model.onnx).
    #[arg(long)]
    pub run: PathBuf,
    #[command(flatten)]
    pub model: ModelRuntimeArgs,
    /// Windows timed (after one untimed warm-up window).
    #[arg(long, default_value_t = 50, value_parser = clap::value_parser!(u64).range(1..))]
    pub windows: u64,
    /// ONNX Runtime's threads (default: its own, every core; libtorch uses every core).
    #[arg(long)]
    pub threads: Option<usize>,
}

pub fn run(a: BenchModelArgs) -> Result<()> {
    let t0 = Instant::now();
    let (enc, model) = super::classifier::load(&a.run, a.model.model_runtime, DeviceChoice::Cpu, a.threads)?;
    let load_s = t0.elapsed().as_secs_f64();
    let images = enc.example_window()?;
    let t1 = Instant::now();
    let first = model.probabilities_of(&images)?;
    let first_ms = t1.elapsed().as_secs_f64() * 1e3;
    let mut ms = Vec::with_capacity(a.windows as usize);
    for _ in 0..a.windows {
        let t = Instant::now();
        std::hint::black_box(model.probabilities_of(&images)?);
        ms.push(t.elapsed().as_secs_f64() * 1e3);
    }
    let mut sorted = ms.clone();
    sorted.sort_by(f64::total_cmp);
    let q = |f: f64| sorted[((sorted.len() - 1) as f64 * f).round() as usize];
    let cfg = skelfuse_nn::run::dir::RunDir::new(&a.run).read_config()?;
    println!(
        "{}",
        json!({
            "run": a.run, "runtime": model.runtime_name(), "arch": cfg.model.arch.name(), "fusion": enc.encode.fusion.to_string(),
            "inputs": images.iter().map(|im| [im.channels, im.height, im.width]).collect::<Vec<_>>(),
            "windows": ms.len(), "load_s": load_s, "first_ms": first_ms,
            "median_ms": q(0.5), "p10_ms": q(0.1), "p90_ms": q(0.9), "mean_ms": ms.iter().sum::<f64>() / ms.len() as f64,
            "classes": first.len(), "allocator": crate::alloc::allocator(), "peak_rss_mb": crate::alloc::peak_rss_mb(),
        })
    );
    Ok(())
}
