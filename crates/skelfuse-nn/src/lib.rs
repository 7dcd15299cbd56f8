//! skelfuse-nn: models, weight import, training and inference on tch (libtorch), and inference
//! of exported runs without it.
//!
//! The crate in rooms by purpose:
//!
//! - [`models`]: the networks (ResNet, SwinV2-T, the graph models, the refinement stage), their
//!   initialization, weight files and the Hub.
//! - [`run`]: what training writes and inference reads: the config, the run folder, the
//!   encoder state, the metrics.
//! - [`train`]: the training loop, input pipeline, Adam, schedule, sweeps, refinement
//!   training, step benchmarks.
//! - [`infer`]: a run's model on libtorch, ONNX Runtime or tract; streams, videos, recordings
//!   segmented. It never imports [`train`].
//! - [`compute`] (torch): devices, bf16 autocast, channels-last, pinned host batches.
//! - [`error`]: the crate's error type.
//!
//! Without the `torch` feature (the deploy build) the modules marked "(torch)" are left out;
//! [`infer::classifier`] then runs a run's `model.onnx` on ONNX Runtime or tract.

#[cfg(feature = "torch")]
pub mod compute;
pub mod error;
pub mod infer;
pub mod models;
pub mod run;
pub mod train;

pub use error::{NnError, Result};
