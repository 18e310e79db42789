//! regrasp recordings.
//!
//! - MCAP files whose images use ROS 2 / Foxglove schemas (`sensor_msgs/msg/Image`, `CameraInfo`,
//!   `PointCloud2`, CDR-encoded), so a recording opens in Foxglove as it is; the stereo
//!   calibration is stored in the file (a metadata record and the camera_info channels).
//! - Folders of rectified pairs: the Middlebury 2014 layout (`im0.png`, `im1.png`, `calib.txt`)
//!   and numbered left/right pairs with one calibration file.
//! - Middlebury files ([`middlebury`]): `calib.txt` and PFM disparity maps, for every crate that
//!   reads or writes them (the stereo evaluation, the scene generator, the CLI).
//!
//! Every source streams: one pair in memory at a time, never the whole file.

pub mod calib;
pub mod cdr;
pub mod folder;
pub mod mcap_read;
pub mod mcap_write;
pub mod middlebury;
pub mod pair;
pub mod sample;
pub mod schemas;
pub mod source;

pub use pair::StereoPair;
pub use source::{FrameSource, SourceKind};

/// Errors of reading or writing recordings; each names the file.
#[derive(Debug, thiserror::Error)]
pub enum RecordingError {
    #[error("{path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
    #[error("{path}: corrupt recording: {message}")]
    Corrupt { path: String, message: String },
    #[error("{path}: {message}")]
    Calibration { path: String, message: String },
    #[error("{path}: {message}")]
    Invalid { path: String, message: String },
    #[error("{path}: cannot decode image: {message}")]
    Image { path: String, message: String },
    /// A Middlebury `calib.txt` that does not read or parse.
    #[error(transparent)]
    MiddleburyCalib(#[from] middlebury::CalibError),
}

pub type Result<T> = std::result::Result<T, RecordingError>;

pub(crate) fn io_err(path: &std::path::Path, source: std::io::Error) -> RecordingError {
    RecordingError::Io {
        path: path.display().to_string(),
        source,
    }
}
