//! skelfuse-data: the dataset directory format, splits and dataset summaries.
//!
//! - [`dataset`]: manifest + sharded clip store, selections of views, normalization fitting.
//! - [`import`]: readers of the field's recording formats.
//! - [`split`]: seeded person-disjoint splits.
//! - [`store`]: the clip store: memory-mapped safetensors shards, written a clip at a time.
//! - [`synth`]: the synthetic assembly dataset as a [`Dataset`].
//! - [`summary`]: what `skelfuse inspect` prints.
//! - [`windows`]: windows cut from the continuous recordings, as a dataset to train on.

pub mod dataset;
pub mod encoding;
pub mod error;
pub mod import;
pub mod manifest;
pub mod split;
pub mod store;
pub mod summary;
pub mod synth;
pub mod windows;

pub use dataset::{ClipData, ClipInfo, Dataset, Manifest, Selection, ViewInfo, ViewKey};
pub use error::{DataError, Result};
