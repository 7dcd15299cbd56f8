//! Training: the loop (one-cycle Adam, validation every epoch, best-epoch selection, resume),
//! its streaming input pipeline, Adam and the schedule, sweeps of runs, the refinement stage's
//! training, and the step benchmarks. Inference never imports this module.
//!
//! - the loop (torch): [`train`], [`evaluate`], [`evaluate_run_split`], [`Progress`].
//! - [`loader`] (torch): batches encoded ahead on worker threads.
//! - [`adam`] (torch): PyTorch's Adam with saveable state; [`schedule`]: the one-cycle schedule.
//! - [`sweep`]: grids of runs and their Table-1-style summary.
//! - the refinement stage's loss and training (torch): `Refiner::train`.
//! - [`bench`](mod@bench) (torch): timing of training steps, windows and the input pipeline.

#[cfg(feature = "torch")]
pub mod adam;
#[cfg(feature = "torch")]
pub mod bench;
#[cfg(feature = "torch")]
mod fit;
#[cfg(feature = "torch")]
pub mod loader;
#[cfg(feature = "torch")]
mod refine;
pub mod schedule;
pub mod sweep;

#[cfg(feature = "torch")]
pub use fit::*;
