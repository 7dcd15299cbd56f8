//! A run directory: its files by name, and the records written into them.
//!
//! ```text
//! RUN/config.toml            the resolved config
//! RUN/normalization.json     the selection, encoding and normalization statistics used
//! RUN/metrics.jsonl          one line per finished epoch (loss, lr, val metrics, seconds)
//! RUN/checkpoint.safetensors model + Adam state after the last finished epoch
//! RUN/best.safetensors       model of the best validation epoch
//! RUN/state.json             progress (epochs done, best epoch and its val metrics)
//! RUN/results.json           the outcome: status ok|diverged, best epoch, val and test metrics
//! ```
//! Every file is written to a temporary name and renamed.

use crate::error::{NnError, Result};
use crate::run::config::TrainConfig;
use crate::run::encoder::EncoderState;
use crate::run::metrics::Metrics;
use serde::{Deserialize, Serialize};
#[cfg(feature = "torch")]
use skelfuse_core::io::write_atomic;
use std::fmt;
use std::path::{Path, PathBuf};

/// A run directory's paths.
#[derive(Debug, Clone)]
pub struct RunDir(PathBuf);

impl RunDir {
    pub fn new(dir: impl Into<PathBuf>) -> Self {
        Self(dir.into())
    }

    pub fn dir(&self) -> &Path {
        &self.0
    }

    pub fn config(&self) -> PathBuf {
        self.0.join("config.toml")
    }

    pub fn normalization(&self) -> PathBuf {
        self.0.join("normalization.json")
    }

    pub fn metrics(&self) -> PathBuf {
        self.0.join("metrics.jsonl")
    }

    pub fn checkpoint(&self) -> PathBuf {
        self.0.join("checkpoint.safetensors")
    }

    pub fn best(&self) -> PathBuf {
        self.0.join("best.safetensors")
    }

    pub fn state(&self) -> PathBuf {
        self.0.join("state.json")
    }

    pub fn results(&self) -> PathBuf {
        self.0.join("results.json")
    }

    /// The run exported as ONNX (`skelfuse export --format onnx`).
    pub fn model_onnx(&self) -> PathBuf {
        self.0.join("model.onnx")
    }

    /// The refinement stage's weights and settings (`skelfuse refine`).
    pub fn refinement(&self) -> (PathBuf, PathBuf) {
        (self.0.join("refine.safetensors"), self.0.join("refine.json"))
    }

    /// The resolved config (`config.toml`).
    pub fn read_config(&self) -> Result<TrainConfig> {
        TrainConfig::from_toml(&self.config())
    }

    /// The encoder the run used (`normalization.json`).
    pub fn read_encoder(&self) -> Result<EncoderState> {
        read_json(&self.normalization())
    }

    /// The outcome (`results.json`), `None` while the run has not ended.
    pub fn read_results(&self) -> Result<Option<Results>> {
        if !self.results().exists() {
            return Ok(None);
        }
        read_json(&self.results()).map(Some)
    }

    /// The epoch records of `metrics.jsonl` (none where the file is absent).
    pub fn read_history(&self) -> Result<Vec<EpochRecord>> {
        let path = self.metrics();
        let text = match std::fs::read_to_string(&path) {
            Ok(t) => t,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
            Err(e) => return Err(NnError::Io { path, source: e }),
        };
        text.lines()
            .enumerate()
            .filter(|(_, l)| !l.trim().is_empty())
            .map(|(i, l)| serde_json::from_str(l).map_err(|e| NnError::File { path: path.clone(), msg: format!("line {}: {e}", i + 1) }))
            .collect()
    }
}

/// Per-epoch record (`metrics.jsonl`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpochRecord {
    pub epoch: usize,
    pub train_loss: f64,
    pub lr: f64,
    pub val_top1: f64,
    pub val_macc: f64,
    /// The whole epoch: training steps and validation.
    pub seconds: f64,
    /// The training steps alone (from the epoch's start to its last step).
    #[serde(default)]
    pub train_s: f64,
    /// Seconds the training steps waited for the loader's next batch (input-bound share:
    /// `input_wait_s / train_s`).
    #[serde(default)]
    pub input_wait_s: f64,
    /// Optimizer steps of this epoch where fewer than a full epoch's (a run cut by `max_steps`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub steps: Option<usize>,
}

/// `state.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunState {
    pub epochs_done: usize,
    pub best_epoch: Option<usize>,
    pub best_val: Option<Metrics>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SplitResult {
    pub top1: f64,
    pub macc: f64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub per_class: Option<Vec<Option<f64>>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub confusion: Option<Vec<Vec<u64>>>,
}

impl SplitResult {
    /// The split's metrics; per-class recall and confusion only where `full`.
    pub fn from_metrics(m: &Metrics, full: bool) -> Self {
        Self { top1: m.top1, macc: m.macc, per_class: full.then(|| m.per_class.clone()), confusion: full.then(|| m.confusion.clone()) }
    }
}

/// How a run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum RunStatus {
    /// Trained every epoch; the best validation epoch was evaluated on test.
    Ok,
    /// Stopped by a training loss that was not finite or exceeded the limit.
    Diverged,
}

impl fmt::Display for RunStatus {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            RunStatus::Ok => "ok",
            RunStatus::Diverged => "diverged",
        })
    }
}

/// `results.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Results {
    pub status: RunStatus,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub message: Option<String>,
    pub best_epoch: Option<usize>,
    pub epochs_done: usize,
    pub val: Option<SplitResult>,
    pub test: Option<SplitResult>,
    pub classes: Vec<String>,
    /// The step limit that ended the run early (`optim.max_steps`), where it did.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_steps: Option<usize>,
}

#[cfg(feature = "torch")]
pub(crate) fn write_json<T: Serialize>(path: &Path, v: &T) -> Result<()> {
    write_atomic(path, serde_json::to_string_pretty(v).expect("serializes").as_bytes()).map_err(|e| NnError::Io { path: path.to_path_buf(), source: e })
}

pub(crate) fn read_json<T: for<'de> Deserialize<'de>>(path: &Path) -> Result<T> {
    let text = std::fs::read_to_string(path).map_err(|e| NnError::Io { path: path.to_path_buf(), source: e })?;
    serde_json::from_str(&text).map_err(|e| NnError::File { path: path.to_path_buf(), msg: format!("invalid JSON: {e}") })
}

/// Writes named tensors as safetensors through a temporary file.
#[cfg(feature = "torch")]
pub(crate) fn save_tensors(path: &Path, tensors: &[(String, tch::Tensor)]) -> Result<()> {
    let tmp = path.with_extension("safetensors.tmp");
    let refs: Vec<(&str, &tch::Tensor)> = tensors.iter().map(|(k, t)| (k.as_str(), t)).collect();
    tch::Tensor::write_safetensors(&refs, &tmp)?;
    std::fs::rename(&tmp, path).map_err(|e| NnError::Io { path: path.to_path_buf(), source: e })
}

/// The sha256 of a file's bytes, in hex (what an exported model records of the weights it was
/// written from).
pub fn sha256_file(path: &Path) -> Result<String> {
    use sha2::Digest;
    let bytes = std::fs::read(path).map_err(|e| NnError::Io { path: path.to_path_buf(), source: e })?;
    Ok(sha2::Sha256::digest(&bytes).iter().map(|b| format!("{b:02x}")).collect())
}
