use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum HandsError {
    #[error("no MediaPipe model at {path}: fetch and convert MediaPipe's hand and pose models once with `scripts/hand-models.sh` (or point SKELFUSE_HAND_MODELS at a folder holding palm_detection_{{full,lite}}.onnx, hand_landmark_{{full,lite}}.onnx, pose_detection.onnx, pose_landmark_full.onnx and hand_recrop.onnx)")]
    MissingModels { path: PathBuf },
    /// The ONNX Runtime library was asked for and ORT_DYLIB_PATH does not name it.
    #[error("ONNX Runtime needs ORT_DYLIB_PATH naming libonnxruntime.so (e.g. pip install onnxruntime; it is in onnxruntime/capi/)")]
    NoOrtLibrary,
    /// The ONNX Runtime was asked for in a build without it.
    #[error("this build has no ONNX Runtime support (the `ort` cargo feature)")]
    OrtNotBuilt,
    /// tract was asked for in a build without it.
    #[error("this build has no tract support (the `tract` cargo feature)")]
    TractNotBuilt,
    #[error("{path}: {msg}")]
    Model { path: PathBuf, msg: String },
    #[error("{0}")]
    Inference(String),
    #[error("{path}: {msg}")]
    Input { path: PathBuf, msg: String },
    /// A frame of a recording that cannot be read or estimated (`frame` 1-based).
    #[error("{recording}: frame {frame} ({}): {msg}", place.display())]
    Frame { recording: String, frame: usize, place: PathBuf, msg: String },
    /// An image file that cannot be read or decoded.
    #[error("{path}: {msg}")]
    Image { path: PathBuf, msg: String },
}

pub type Result<T> = std::result::Result<T, HandsError>;
