//! Errors of the model crate.

use std::path::PathBuf;
use thiserror::Error;

#[derive(Debug, Error)]
pub enum NnError {
    #[error("{path}: {msg}")]
    File { path: PathBuf, msg: String },
    #[error("{path}: weights do not fit the model:{missing}{unexpected}")]
    Keys { path: PathBuf, missing: String, unexpected: String },
    #[error("{path}: {key} has shape {got:?}, the model needs {expected:?}")]
    Shape { path: PathBuf, key: String, expected: Vec<i64>, got: Vec<i64> },
    #[error("invalid setting: {0}")]
    Config(String),
    /// Named weights that could not be fetched (what failed, and what to do without network).
    #[error("{0}")]
    Download(String),
    /// `cuda` was asked for and libtorch sees no CUDA device.
    #[error("libtorch sees no CUDA device")]
    NoCuda,
    /// Training was asked of a dataset without training clips (its clips' splits): it can only be
    /// evaluated, by a run trained elsewhere that brings its own normalization.
    #[error("the dataset {} has no training split (its clips are {}): it can only be evaluated with a run trained elsewhere", dataset.display(), splits.join(", "))]
    NoTrainingSplit { dataset: PathBuf, splits: Vec<String> },
    /// A run directory that already holds a run was given to a fresh training.
    #[error("{0} already holds a run")]
    RunExists(PathBuf),
    #[cfg(feature = "torch")]
    #[error("libtorch: {0}")]
    Torch(#[from] tch::TchError),
    /// A run without its exported model (`model.onnx`), which the ONNX runtimes read.
    #[error("{0}: no such file: the run is not exported as ONNX")]
    NotExported(PathBuf),
    /// A run's `model.onnx` that is not the run's (what differs).
    #[error("{path}: {why}")]
    StaleExport { path: PathBuf, why: String },
    /// A GPU asked of the ONNX runtimes, which compute on the CPU here.
    #[error("the ONNX runtimes of exported runs compute on the CPU here")]
    OnnxOnCuda,
    /// An exported model (`model.onnx`) that did not load or run on its runtime.
    #[error("{what}: {source}")]
    Runtime { what: String, source: skelfuse_hands::HandsError },
    /// libtorch refused the fused Adam step (its message).
    #[error("fused Adam step (libtorch _fused_adam_): {0}")]
    FusedAdam(String),
    #[error("{0}")]
    Data(#[from] skelfuse_data::DataError),
    #[error("{0}")]
    Stream(#[from] crate::infer::stream::StreamError),
    #[error("{0}")]
    Core(#[from] skelfuse_core::CoreError),
    #[error("{path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
}

pub type Result<T, E = NnError> = std::result::Result<T, E>;
