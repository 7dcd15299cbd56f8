//! `skelfuse predict`: a run's best model on one clip (or a window of it).

use super::classifier::Classifier;
use anyhow::{bail, Result};
use clap::Args;
use skelfuse_core::encode::EncodedImage;
use std::path::PathBuf;

#[derive(Debug, Args)]
pub struct PredictArgs {
    /// Run directory.
    #[arg(long)]
    pub run: PathBuf,
    /// Dataset directory holding the clip.
    #[arg(long)]
    pub data: PathBuf,
    /// Clip id, or #N.
    #[arg(long)]
    pub clip: String,
    /// How many classes to list.
    #[arg(long, default_value_t = 3)]
    pub top: usize,
    /// Predict on frames START.. of the clip only (a window, as `stream` sees it).
    #[arg(long)]
    pub start: Option<usize>,
    /// Number of frames of that window (default: to the end of the clip).
    #[arg(long)]
    pub frames: Option<usize>,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub model: crate::cmd::classifier::ModelRuntimeArgs,
}

/// The `top` most probable classes (at least one) for one sample's images.
pub fn ranked(model: &Classifier, classes: &[String], images: &[EncodedImage], top: usize) -> Result<Vec<(String, f32)>> {
    Ok(top_of(&model.probabilities_of(images)?, classes, top))
}

pub use skelfuse_nn::infer::classifier::top_of;

pub fn run(a: PredictArgs) -> Result<()> {
    let (enc, model) = super::classifier::load(&a.run, a.model.model_runtime, skelfuse_nn::run::config::DeviceChoice::Cpu, None)?;
    let ds = super::open(&a.data)?;
    skelfuse_nn::infer::classifier::check_views(&ds, &enc)?;
    let i = ds.find_clip(&a.clip)?;
    let images = match a.start {
        Some(start) => {
            let n = ds.manifest.clips[i].frames;
            let len = a.frames.unwrap_or(n.saturating_sub(start));
            if start + len > n || len == 0 {
                bail!("--start {start} --frames {len}: clip {} has {n} frames", ds.manifest.clips[i].id);
            }
            enc.encode_window(&ds, i, start, len)?
        }
        None => enc.encode_clip(&ds, i)?,
    };
    let top = ranked(&model, &enc.classes, &images, a.top)?;
    let id = &ds.manifest.clips[i].id;
    if a.json {
        let t: Vec<_> = top.iter().map(|(c, p)| serde_json::json!({"class": c, "probability": p})).collect();
        println!("{}", serde_json::json!({"clip": id, "top": t}));
    } else {
        println!("clip {id} (labelled {}):", ds.manifest.classes[ds.manifest.clips[i].label]);
        for (c, p) in &top {
            println!("  {p:.4}  {c}");
        }
    }
    Ok(())
}
