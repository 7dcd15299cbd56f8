//! Inference with a run: its model on libtorch, ONNX Runtime or tract, the frames of a video
//! or a stream turned into the run's views and windows, and continuous recordings segmented.
//! Nothing here imports the training module.
//!
//! - [`load`] (torch): a finished run's config, encoder and best checkpoint.
//! - [`classifier`]: a run's model for inference on any runtime, and evaluation of a split.
//! - [`video`]: a pose / holistic estimate as the frame line of a run's views.
//! - [`stream`]: live frames, ring buffer, windows encoded as in training.
//! - [`recognizer`]: pose / holistic frames to classified windows.
//! - [`segment`]: every frame of a recording labelled from its windows, smoothed.

pub mod classifier;
#[cfg(feature = "torch")]
pub mod load;
pub mod recognizer;
pub mod segment;
pub mod stream;
pub mod video;
