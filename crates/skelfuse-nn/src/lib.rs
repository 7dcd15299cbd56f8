//! skelfuse-nn: models, weight import, training and inference on tch (libtorch).
//!
//! - [`resnet`]: ResNet-18/50 in torchvision's layout; [`swin`]: SwinV2-T in timm's.
//! - [`weights`]: loading torchvision / timm state dicts (safetensors, [`pth`]: `torch.save`
//!   files); [`hub`]: weights by name (Hugging Face Hub, torchvision URLs) into their caches.
//! - [`model`]: building a model by architecture name and running it; [`init`]: its fresh
//!   weights drawn by torchvision's and timm's rules.
//! - [`schedule`]: PyTorch's one-cycle schedule; [`adam`]: PyTorch's Adam with saveable state.
//! - [`metrics`]: top-1, mAcc, per-class recall, confusion.
//! - [`compute`]: bf16 autocast, channels-last, pinned host batches.
//! - [`config`]: the typed training config (fusion, architecture, device, selection).
//! - [`encoder`]: the encoder state a run keeps, and encoding whole splits.
//! - [`run_dir`]: a run directory's named files and the records in them.
//! - [`loader`]: the streaming input pipeline (batches encoded ahead on worker threads).
//! - [`train`]: the training loop, evaluation, resume, loading a run.
//! - [`stream`]: live frames, ring buffer, windows encoded as in training.
//! - [`segment`]: every frame of a continuous recording labelled from its windows, smoothed.
//! - [`sweep`]: grids of runs and their Table-1-style summary.

pub mod adam;
pub mod bench;
pub mod compute;
pub mod config;
pub mod encoder;
pub mod error;
pub mod hub;
pub mod init;
pub mod loader;
pub mod metrics;
pub mod model;
pub mod pth;
pub mod refine;
pub mod resnet;
pub mod run_dir;
pub mod schedule;
pub mod segment;
pub mod stream;
pub mod sweep;
pub mod swin;
pub mod train;
pub mod video;
pub mod weights;

pub use error::{NnError, Result};
