//! `skelfuse demo`: the main job on the built-in default: the synthetic dataset, every fusion
//! variant encoded (preview PNGs), ResNet-18 trained with `body` and with stacked fusion, both
//! test results side by side; `OUT/summary.json` holds them for a program to check.

use super::encode::write_pngs;
use super::synth::SynthParams;
use super::train::{print_results, run_training};
use crate::cli::RangeArg;
use anyhow::{bail, Context, Result};
use clap::Args;
use skelfuse_core::encode::{encode, EncodeConfig, Fusion};
use skelfuse_core::synth::FINGER_ONLY_CLASSES;
use skelfuse_data::summary::summarize;
use skelfuse_data::Dataset;
use skelfuse_nn::run::config::TrainConfig;
use skelfuse_nn::run::dir::Results;
use std::path::{Path, PathBuf};
use std::time::Instant;

#[derive(Debug, Args)]
pub struct DemoArgs {
    /// Output directory: the dataset goes to OUT/dataset (replaced), previews to OUT/previews.
    #[arg(long, default_value = "out/demo")]
    pub out: PathBuf,
    #[command(flatten)]
    pub params: SynthParams,
    /// Model input size N of the encoding preview.
    #[arg(long, default_value_t = 224)]
    pub size: usize,
    #[arg(long, value_enum, default_value_t = RangeArg::Byte)]
    pub range: RangeArg,
    /// Training config of the two demo runs (body and stacked fusion); default: the built-in
    /// copy of configs/demo.toml (about 4 minutes on 2 cores), or of configs/synthetic-small.toml
    /// with --full.
    #[arg(long, conflicts_with = "full")]
    pub config: Option<PathBuf>,
    /// The longer demo: configs/synthetic-small.toml (stacked-s4 at 64 x 64, 24 epochs; about
    /// 12 minutes on 2 cores).
    #[arg(long)]
    pub full: bool,
    /// Epochs of each demo run (default: the config's).
    #[arg(long)]
    pub epochs: Option<usize>,
    /// Seed of the models' initialization and of the training order (default: the config's
    /// `seed`); the dataset's is --seed.
    #[arg(long, value_name = "N")]
    pub model_seed: Option<u64>,
    /// Skip training (only generate and encode).
    #[arg(long)]
    pub no_train: bool,
}

pub fn run(a: DemoArgs) -> Result<()> {
    let t_all = Instant::now();
    let cfg = super::synth::config(&a.params)?;
    let data_dir = a.out.join("dataset");
    super::synth::make(&data_dir, &cfg, true)?;
    // Read back what was written, as every later stage does.
    let ds = super::open(&data_dir)?;
    let s = summarize(&ds);
    let preview_dir = a.out.join("previews");
    std::fs::create_dir_all(&preview_dir).with_context(|| format!("creating {}", preview_dir.display()))?;
    // Preview clip: the first clip of the test split.
    let preview = ds.manifest.clips.iter().position(|c| c.split == "test").unwrap_or(0);
    println!("skelfuse demo: synthetic assembly dataset in {}", data_dir.display());
    println!("  {} clips, {} classes, {} persons, frames {}..{}", s.clips, s.classes.len(), s.persons.len(), s.frames.min, s.frames.max);
    for (split, persons) in &s.splits {
        println!("  {split:5} {:4} clips  persons {}", s.split_clips[split], persons.join(" "));
    }
    println!();
    println!("encoding every clip at {0}x{0} ({1} range), statistics fitted on train:", a.size, a.range.name());
    println!("  {:12} {:15} {:>22} {:>10} {:>10}", "fusion", "selection", "images (H x W x C)", "clips/s", "preview");
    for fusion in Fusion::all() {
        let ecfg = EncodeConfig::new(fusion, a.size, a.range.into())?;
        let sel = ds.default_selection(fusion.uses_hands())?;
        let stats = ds.stats(sel)?;
        let t0 = Instant::now();
        let mut shapes = String::new();
        let mut preview_images = Vec::new();
        for i in 0..ds.len() {
            let clip = ds.clip(i, sel)?;
            let images = encode(&clip, stats, &ecfg).with_context(|| format!("encoding clip {} with {fusion}", clip.id))?;
            if i == 0 {
                shapes = images.iter().map(|m| format!("{}x{}x{}", m.height, m.width, m.channels)).collect::<Vec<_>>().join(" ");
            }
            if i == preview {
                preview_images = images;
            }
        }
        let rate = ds.len() as f64 / t0.elapsed().as_secs_f64();
        let file = preview_dir.join(format!("{fusion}.png"));
        let written = write_pngs(&file, &preview_images, ecfg.range.max())?;
        let name = written.first().and_then(|p| p.file_name()).map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        println!("  {:12} {:15} {:>22} {:>10.0} {:>10}", fusion.to_string(), sel.to_string(), shapes, rate, name);
    }
    println!();
    println!("previews of clip {} in {}", ds.manifest.clips[preview].id, preview_dir.display());
    if !a.no_train {
        training(&a, &data_dir, &ds)?;
    }
    println!("done in {:.1}s", t_all.elapsed().as_secs_f64());
    Ok(())
}

/// Trains the demo config once with `body` and once with stacked fusion (the config's scale,
/// else s = 4), prints the test results side by side with the per-class recall, and writes
/// them to `OUT/summary.json`.
fn training(a: &DemoArgs, data_dir: &Path, ds: &Dataset) -> Result<()> {
    let base = match &a.config {
        Some(path) => TrainConfig::from_toml(path)?,
        None if a.full => super::builtin_config(),
        None => super::demo_config(),
    };
    let stacked = match base.encoding.fusion {
        f @ Fusion::Stacked { .. } => f,
        _ => Fusion::Stacked { scale: 4 },
    };
    let mut runs = Vec::new();
    for fusion in [Fusion::Body, stacked] {
        let mut cfg = base.clone();
        cfg.data.dir = data_dir.to_path_buf();
        cfg.encoding.fusion = fusion;
        // The config's views (the dataset's default where it names none); the body run reads
        // the same body view without the hands.
        cfg.data.select = base.data.select.map(|sel| if fusion.uses_hands() { sel } else { sel.body_only() });
        if let Some(e) = a.epochs {
            cfg.optim.epochs = e;
        }
        if let Some(seed) = a.model_seed {
            cfg.seed = seed;
        }
        cfg.name = format!("{}_{fusion}", cfg.model.arch);
        let out = a.out.join("runs").join(&cfg.name);
        let _ = std::fs::remove_dir_all(&out);
        eprintln!("training {} ({} epochs, {}x{}) into {}", cfg.name, cfg.optim.epochs, cfg.encoding.size, cfg.encoding.size, out.display());
        let r = run_training(&cfg, &out, false, false)?;
        print_results(&out, &r);
        runs.push((cfg.name.clone(), fusion, r));
    }
    println!();
    println!("test results on the synthetic data (best validation epoch):");
    print!("  {:24}", "class");
    for (name, _, _) in &runs {
        print!(" {name:>22}");
    }
    println!();
    let row = |label: &str, f: &dyn Fn(&Results) -> Option<f64>| {
        print!("  {label:24}");
        for (_, _, r) in &runs {
            print!(" {:>22}", f(r).map(|v| format!("{v:.3}")).unwrap_or_else(|| "-".into()));
        }
        println!();
    };
    row("mAcc", &|r| r.test.as_ref().map(|t| t.macc));
    row("top-1", &|r| r.test.as_ref().map(|t| t.top1));
    for (k, c) in ds.manifest.classes.iter().enumerate() {
        row(&format!("  {c}"), &|r| r.test.as_ref().and_then(|t| t.per_class.as_ref()).and_then(|p| p[k]));
    }
    let finger: Vec<usize> = FINGER_ONLY_CLASSES.iter().filter_map(|c| ds.manifest.classes.iter().position(|n| n == c)).collect();
    if finger.len() != FINGER_ONLY_CLASSES.len() {
        bail!("the dataset lacks the finger-only classes {}", FINGER_ONLY_CLASSES.join(", "));
    }
    let finger_recall = |r: &Results| -> Option<f64> {
        let per = r.test.as_ref()?.per_class.as_ref()?;
        let v: Vec<f64> = finger.iter().filter_map(|&k| per[k]).collect();
        (v.len() == finger.len()).then(|| v.iter().sum::<f64>() / v.len() as f64)
    };
    row(&format!("finger-only mean ({})", finger.len()), &finger_recall);
    let summary: Vec<serde_json::Value> = runs
        .iter()
        .map(|(name, fusion, r)| {
            serde_json::json!({
                "run": name, "fusion": fusion, "status": r.status,
                "test_macc": r.test.as_ref().map(|t| t.macc), "test_top1": r.test.as_ref().map(|t| t.top1),
                "finger_only_mean_recall": finger_recall(r),
            })
        })
        .collect();
    let json = serde_json::json!({"finger_only_classes": FINGER_ONLY_CLASSES, "runs": summary});
    super::write_atomic(&a.out.join("summary.json"), serde_json::to_string_pretty(&json)?.as_bytes())?;
    Ok(())
}
