//! What training writes and inference reads: the typed config of a run, its folder with named
//! paths and records, the encoder state it keeps, and the metrics.
//!
//! - [`config`]: the typed training config (fusion, architecture, device, selection).
//! - [`dir`]: a run folder's named files and the records in them.
//! - [`encoder`]: the encoder state a run keeps, and encoding whole splits.
//! - [`metrics`]: top-1, mAcc, per-class recall, confusion.

pub mod config;
pub mod dir;
pub mod encoder;
pub mod metrics;
