//! Errors of the data crate; each names the file, clip or setting it is about.

use skelfuse_core::CoreError;
use std::path::{Path, PathBuf};
use thiserror::Error;

#[derive(Debug, Error)]
pub enum DataError {
    #[error("{path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("{path}: invalid JSON: {source}")]
    Json { path: PathBuf, source: serde_json::Error },
    #[error("{path}: {msg}")]
    Format { path: PathBuf, msg: String },
    /// The output directory of a save or import is taken (the caller may allow replacing it).
    #[error("{0} already holds a dataset")]
    Exists(PathBuf),
    #[error("unknown clip {0}")]
    UnknownClip(String),
    #[error("{0}")]
    Selection(String),
    /// An encoding with hands asked for a selection without hand views.
    #[error("the encoding needs hands; the selection {0} has none")]
    SelectionWithoutHands(crate::manifest::Selection),
    /// A selection whose views the dataset does not store.
    #[error("this dataset cannot serve the selection {selection}; it has {available}")]
    SelectionUnavailable { selection: crate::manifest::Selection, available: String },
    /// Files that did not parse; nothing was written (the caller may import the rest).
    #[error("{} bad file(s); nothing was written:\n{}", .0.len(), .0.iter().map(|r| format!("  {r}")).collect::<Vec<_>>().join("\n"))]
    BadFiles(Vec<String>),
    /// An import that cannot go ahead (bad files without --skip-bad, inconsistent clips).
    #[error("import failed: {0}")]
    Import(String),
    /// A joint count that no built-in layout has, so the import's layout setting must name one
    /// (a built-in layout or a layout TOML file).
    #[error(
        "{path}: {place}: {joints} joints: no built-in layout has this joint count, so the layout must be named (a built-in layout or a layout TOML file)"
    )]
    UnnamedLayout { path: PathBuf, place: String, joints: usize },
    #[error("{context}: {source}")]
    Core { context: String, source: CoreError },
    /// A dataset without continuous recordings where recordings are needed (window training,
    /// segmentation).
    #[error("{0}")]
    NoRecordings(String),
}

impl From<crate::manifest::ParseNameError> for DataError {
    fn from(e: crate::manifest::ParseNameError) -> Self {
        DataError::Selection(e.0)
    }
}

impl DataError {
    pub fn io(path: &Path, source: std::io::Error) -> Self {
        DataError::Io { path: path.to_path_buf(), source }
    }

    pub fn clip(id: &str, source: CoreError) -> Self {
        DataError::Core { context: format!("clip {id}"), source }
    }
}

pub type Result<T, E = DataError> = std::result::Result<T, E>;
