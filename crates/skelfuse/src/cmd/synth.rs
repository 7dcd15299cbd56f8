//! `skelfuse synth`: the synthetic assembly dataset.

use anyhow::Result;
use clap::Args;
use skelfuse_core::synth::SynthConfig;
use skelfuse_data::summary::summarize;
use skelfuse_data::synth::synthetic_dataset;
use skelfuse_data::Dataset;
use std::path::Path;
use std::path::PathBuf;
use std::time::Instant;

/// What the synthetic dataset is made of.
#[derive(Debug, Args)]
pub struct SynthParams {
    /// Seed of everything random (motions, persons, noise, occlusion, split).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Number of persons (at least 3; 6 or more for useful splits).
    #[arg(long, default_value_t = 8)]
    pub persons: usize,
    /// Clips per class and person.
    #[arg(long, default_value_t = 6)]
    pub clips_per_class: usize,
    /// Continuous recordings per person (each every class once, about 25 s; 0: none).
    #[arg(long, default_value_t = 2)]
    pub recordings_per_person: usize,
}

#[derive(Debug, Args)]
pub struct SynthArgs {
    /// Output dataset directory (created if missing).
    #[arg(long)]
    pub out: PathBuf,
    #[command(flatten)]
    pub params: SynthParams,
    /// Replace a dataset already in --out.
    #[arg(long)]
    pub force: bool,
}

/// The generator's config from the command line's parameters.
pub fn config(p: &SynthParams) -> Result<SynthConfig> {
    if p.persons < 6 {
        eprintln!("note: {} persons; the splits will hold very few persons each", p.persons);
    }
    let cfg = skelfuse_data::synth::checked_config(p.seed, p.persons, p.clips_per_class)
        .map_err(|e| anyhow::anyhow!("synthetic data: {e} (--persons, --clips-per-class)"))?;
    Ok(SynthConfig { recordings_per_person: p.recordings_per_person, ..cfg })
}

/// Generates the dataset and saves it to `out` (replacing one there only with `force`).
pub fn make(out: &Path, cfg: &SynthConfig, force: bool) -> Result<Dataset> {
    eprintln!("generating the synthetic assembly dataset: seed {}, {} persons, {} clips per class and person", cfg.seed, cfg.persons, cfg.clips_per_class);
    let t0 = Instant::now();
    let ds = synthetic_dataset(cfg)?;
    eprintln!("  {} clips and {} recordings in {:.2}s; writing {}", ds.len(), ds.manifest.recordings.len(), t0.elapsed().as_secs_f64(), out.display());
    ds.save(out, force)?;
    Ok(ds)
}

pub fn run(a: SynthArgs) -> Result<()> {
    let cfg = config(&a.params)?;
    let ds = make(&a.out, &cfg, a.force)?;
    let s = summarize(&ds);
    println!(
        "wrote {} clips, {} recordings, {} classes, {} persons to {}",
        s.clips,
        s.recordings.as_ref().map_or(0, |r| r.count),
        s.classes.len(),
        s.persons.len(),
        a.out.display()
    );
    for (split, persons) in &s.splits {
        println!("  {split:5} {:4} clips  persons {}", s.split_clips[split], persons.join(" "));
    }
    Ok(())
}
