//! The models and their weights: ResNet-18/50 in torchvision's layout, SwinV2-T in timm's, the
//! graph models (ST-GCN, ST-GCN++, AAGCN) and their skeleton graphs in MMAction2's, MS-TCN's
//! refinement stages; fresh weights by the references' rules, checkpoint import, weights by
//! name from the Hub. Modules marked (torch) need the `torch` feature.
//!
//! - [`resnet`] (torch), [`swin`] (torch), [`gcn`] (torch) with [`graph`]: the networks.
//! - [`model`] (torch): a run's model, built by architecture name from its encoder.
//! - [`refine`] (torch): the refinement stage's network, saved in and loaded from a run.
//! - [`settings`]: the names a config gives (architectures, Adam, precision, memory format).
//! - [`init`] (torch): fresh weights; [`weights`] (torch): state-dict import from safetensors
//!   and [`pth`] (torch) files; [`hub`]: weights by name into their caches.

#[cfg(feature = "torch")]
pub mod gcn;
pub mod graph;
pub mod hub;
#[cfg(feature = "torch")]
pub mod init;
#[cfg(feature = "torch")]
pub mod model;
#[cfg(feature = "torch")]
pub mod pth;
#[cfg(feature = "torch")]
pub mod refine;
#[cfg(feature = "torch")]
pub mod resnet;
pub mod settings;
#[cfg(feature = "torch")]
pub mod swin;
#[cfg(feature = "torch")]
pub mod weights;
