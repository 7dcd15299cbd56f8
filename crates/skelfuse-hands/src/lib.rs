//! Hand skeletons from images, as the paper makes them for datasets that ship only body
//! skeletons: MediaPipe's palm detector and hand landmark model (converted to ONNX, run with
//! ONNX Runtime or tract-onnx, cargo features `ort` and `tract`), on patches around the body skeleton's wrists, with the paper's selection rules.
//!
//! - [`palm`]: anchors, decoding, weighted NMS, letterbox removal;
//! - [`roi`]: hand rectangles from palms, landmark projection, world landmark rotation;
//! - [`warp`]: model inputs (letterbox, rotated crops);
//! - [`runtime`]: the models;
//! - [`pipeline`]: palms and landmarks of one image region, and tracking (video mode);
//! - [`frame`]: reading frames (JPEG through libjpeg-turbo's decoder, as OpenCV);
//! - [`select`]: wrist matching, at most one hand per wrist, filling, the body's frame;
//! - [`recordings`]: a recording's frames, decoded ahead or several at a time, and sets of
//!   recordings, shared by every estimation command and the Python package;
//! - [`holistic`]: MediaPipe Holistic's body and hands (hands from the pose, `hand_recrop`);
//! - [`pose`]: MediaPipe Pose (detection, landmarks, world landmarks, tracking) and
//!   [`smoothing`], its temporal filters.

pub mod error;
pub mod estimator;
pub mod frame;
pub mod holistic;
pub mod palm;
pub mod pipeline;
pub mod pose;
pub mod recordings;
pub mod roi;
pub mod runtime;
pub mod select;
pub mod smoothing;
pub mod warp;

pub use error::{HandsError, Result};
