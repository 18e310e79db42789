//! Errors of the scene generator. Every variant that comes from a file names the file, and
//! configuration errors name the offending field (`parts[2].radius`, `pose.look_at`, ...).

use std::path::{Path, PathBuf};

#[derive(Debug, thiserror::Error)]
pub enum SynthError {
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    /// TOML syntax or schema error (unknown key, wrong type); toml's message names the key.
    #[error("{}: {message}", path.display())]
    Parse { path: PathBuf, message: String },
    /// A value that parses but makes no sense.
    #[error("{}: `{field}`: {message}", path.display())]
    Invalid {
        path: PathBuf,
        field: String,
        message: String,
    },
    /// A malformed Wavefront OBJ.
    #[error("{}:{line}: {message}", path.display())]
    Obj {
        path: PathBuf,
        line: usize,
        message: String,
    },
    /// No scene satisfying the constraints could be drawn.
    #[error("scene sampling failed: {0}")]
    Sampling(String),
    #[error(transparent)]
    Recording(#[from] recording::RecordingError),
    /// A Middlebury PFM that cannot be written.
    #[error(transparent)]
    Pfm(#[from] recording::middlebury::PfmError),
    /// A ground-truth recording that does not read back.
    #[error("{}: ground truth: {message}", path.display())]
    GroundTruth { path: PathBuf, message: String },
    #[error("{}: cannot write image: {message}", path.display())]
    Image { path: PathBuf, message: String },
    #[error("{0}")]
    Usage(String),
}

pub type Result<T> = std::result::Result<T, SynthError>;

pub(crate) fn io_err(path: &Path, source: std::io::Error) -> SynthError {
    SynthError::Io {
        path: path.to_path_buf(),
        source,
    }
}

pub(crate) fn invalid(
    path: &Path,
    field: impl Into<String>,
    message: impl Into<String>,
) -> SynthError {
    SynthError::Invalid {
        path: path.to_path_buf(),
        field: field.into(),
        message: message.into(),
    }
}
