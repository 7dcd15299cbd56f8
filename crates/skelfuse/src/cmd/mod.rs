//! One module per command; each exposes `run(args)`. Helpers used by several commands live
//! here.

#[cfg(feature = "torch")]
pub mod bench;
pub mod bench_model;
pub mod classifier;
#[cfg(feature = "torch")]
pub mod demo;
pub mod encode;
pub mod eval;
pub mod export;
#[cfg(feature = "torch")]
pub mod forward;
pub mod hands;
pub mod import;
pub mod inspect;
pub mod layouts;
#[cfg(not(feature = "torch"))]
mod needs_torch;
#[cfg(not(feature = "torch"))]
pub use needs_torch::{bench, demo, forward, refine, sweep, train};
pub mod pose;
pub mod predict;
pub mod recognize;
pub mod recordings;
#[cfg(feature = "torch")]
pub mod refine;
pub mod replay;
pub mod report;
pub mod segment;
pub mod stream;
#[cfg(feature = "torch")]
pub mod sweep;
pub mod synth;
#[cfg(feature = "torch")]
pub mod train;

use anyhow::{Context, Result};
use skelfuse_data::Dataset;
use std::path::Path;

/// Opens a dataset directory, naming it in the error.
pub fn open(dir: &Path) -> Result<Dataset> {
    Dataset::open(dir).with_context(|| format!("cannot read the dataset in {}", dir.display()))
}

/// [`skelfuse_core::io::write_atomic`], naming the path in the error.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    skelfuse_core::io::write_atomic(path, bytes).with_context(|| format!("writing {}", path.display()))
}

/// `items` as JSON lines (one object per line, each ending in a newline).
pub fn json_lines<T: serde::Serialize>(items: &[T]) -> Result<String> {
    let mut text = String::new();
    for item in items {
        text += &serde_json::to_string(item)?;
        text.push('\n');
    }
    Ok(text)
}

#[cfg(feature = "torch")]
/// The demo's training config, `configs/demo.toml`, built in.
pub fn demo_config() -> skelfuse_nn::run::config::TrainConfig {
    skelfuse_nn::run::config::TrainConfig::from_toml_str(include_str!("../../../../configs/demo.toml")).expect("the built-in config parses")
}

#[cfg(feature = "torch")]
/// `configs/synthetic-small.toml` (the longer `demo --full`, and the benchmarks'), built in.
pub fn builtin_config() -> skelfuse_nn::run::config::TrainConfig {
    skelfuse_nn::run::config::TrainConfig::from_toml_str(include_str!("../../../../configs/synthetic-small.toml")).expect("the built-in config parses")
}
