//! `skelfuse inspect`: what a dataset holds.

use anyhow::Result;
use clap::Args;
use skelfuse_data::summary::summarize;
use std::path::PathBuf;

#[derive(Debug, Args)]
pub struct InspectArgs {
    /// Dataset directory.
    pub dir: PathBuf,
    /// Print one JSON object (clips, classes, persons, splits, layouts, ...).
    #[arg(long)]
    pub json: bool,
}

pub fn run(a: InspectArgs) -> Result<()> {
    let ds = super::open(&a.dir)?;
    let s = summarize(&ds);
    if a.json {
        println!("{}", serde_json::to_string(&s)?);
        return Ok(());
    }
    println!("{} (format version {}) in {}", s.name, s.format_version, a.dir.display());
    println!("clips: {}   frames per clip: {}..{} (mean {:.1}) at {} fps", s.clips, s.frames.min, s.frames.max, s.frames.mean, s.fps);
    println!("classes ({}):", s.classes.len());
    for (i, c) in s.class_counts.iter().enumerate() {
        println!("  {i:3} {:24} {:5} clips", c.name, c.clips);
    }
    println!("persons ({}): {}", s.persons.len(), s.persons.join(" "));
    println!("splits:");
    for (split, persons) in &s.splits {
        println!("  {split:6} {:5} clips  persons {}", s.split_clips[split], persons.join(" "));
    }
    println!("views:");
    for v in &s.views {
        println!("  {:14} {:18} {:2} joints  {}D  {}", v.view, v.layout, v.joints, v.dims, v.space);
    }
    println!("selections: {}", s.selections.join(", "));
    println!("normalization: {}", s.normalization.as_deref().unwrap_or("not fitted"));
    match &s.recordings {
        Some(r) => {
            let splits: Vec<String> = r.split_recordings.iter().map(|(k, n)| format!("{k} {n}")).collect();
            println!(
                "recordings: {} ({} frames, {:.1} min; {:.1}% {}), per split: {}",
                r.count,
                r.frames,
                r.frames as f64 / s.fps.max(1e-6) as f64 / 60.0,
                100.0 * r.background_fraction,
                r.background,
                splits.join(", ")
            );
        }
        None => println!("recordings: none (clips only)"),
    }
    Ok(())
}
