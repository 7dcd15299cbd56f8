//! skelfuse-nn: models, weight import, training and inference on tch (libtorch), and inference
//! of exported runs without it.
//!
//! Without the `torch` feature (the deploy build) the modules marked "(torch)" are left out;
//! [`classifier`] then runs a run's `model.onnx` on ONNX Runtime or tract.
//!
//! - [`resnet`] (torch): ResNet-18/50 in torchvision's layout; [`swin`] (torch): SwinV2-T in
//!   timm's.
//! - [`weights`] (torch): loading torchvision / timm state dicts (safetensors, [`pth`]:
//!   `torch.save` files); [`hub`]: weights by name (Hugging Face Hub, torchvision URLs)
//!   into their caches.
//! - [`model`] (torch): building a model by architecture name and running it; [`init`] (torch):
//!   its fresh weights drawn by torchvision's and timm's rules.
//! - [`settings`]: the architecture, Adam, precision and memory-format names of a config.
//! - [`schedule`]: PyTorch's one-cycle schedule; [`adam`] (torch): PyTorch's Adam with saveable
//!   state.
//! - [`metrics`]: top-1, mAcc, per-class recall, confusion.
//! - [`compute`] (torch): bf16 autocast, channels-last, pinned host batches.
//! - [`config`]: the typed training config (fusion, architecture, device, selection).
//! - [`encoder`]: the encoder state a run keeps, and encoding whole splits.
//! - [`run_dir`]: a run directory's named files and the records in them.
//! - [`classifier`]: a run's model for inference on libtorch, ONNX Runtime or tract, and
//!   evaluating it on a split.
//! - [`loader`] (torch): the streaming input pipeline (batches encoded ahead on worker threads).
//! - [`train`] (torch): the training loop, evaluation, resume, loading a run.
//! - [`refine`] (torch): the temporal refinement stage over a run's per-frame probabilities.
//! - [`recognizer`]: pose / holistic frames to classified windows (`recognize`, Python's
//!   `Recognizer`).
//! - [`stream`]: live frames, ring buffer, windows encoded as in training.
//! - [`segment`]: every frame of a continuous recording labelled from its windows, smoothed.
//! - [`sweep`]: grids of runs and their Table-1-style summary.

#[cfg(feature = "torch")]
pub mod adam;
#[cfg(feature = "torch")]
pub mod bench;
pub mod classifier;
#[cfg(feature = "torch")]
pub mod compute;
pub mod config;
pub mod encoder;
pub mod error;
#[cfg(feature = "torch")]
pub mod gcn;
pub mod graph;
pub mod hub;
#[cfg(feature = "torch")]
pub mod init;
#[cfg(feature = "torch")]
pub mod loader;
pub mod metrics;
#[cfg(feature = "torch")]
pub mod model;
#[cfg(feature = "torch")]
pub mod pth;
pub mod recognizer;
#[cfg(feature = "torch")]
pub mod refine;
#[cfg(feature = "torch")]
pub mod resnet;
pub mod run_dir;
pub mod schedule;
pub mod segment;
pub mod settings;
pub mod stream;
pub mod sweep;
#[cfg(feature = "torch")]
pub mod swin;
#[cfg(feature = "torch")]
pub mod train;
pub mod video;
#[cfg(feature = "torch")]
pub mod weights;

pub use error::{NnError, Result};
