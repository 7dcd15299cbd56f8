use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum HandsError {
    #[error("no hand model at {path}: fetch and convert MediaPipe's hand models once with `scripts/hand-models.sh` (or point SKELFUSE_HAND_MODELS / --models at a folder holding palm_detection_{{full,lite}}.onnx and hand_landmark_{{full,lite}}.onnx)")]
    MissingModels { path: PathBuf },
    #[error("{path}: {msg}")]
    Model { path: PathBuf, msg: String },
    #[error("{0}")]
    Inference(String),
    #[error("{path}: {msg}")]
    Input { path: PathBuf, msg: String },
}

pub type Result<T> = std::result::Result<T, HandsError>;
