//! Typed errors shared by the modules of the robot crate.

use std::path::PathBuf;

use crate::arm::Side;

/// Errors while reading `config/robot.toml`.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("cannot read robot config {path}: {source}")]
    Read {
        /// File that was read.
        path: PathBuf,
        /// Underlying I/O error.
        #[source]
        source: std::io::Error,
    },
    /// The file is not valid TOML or does not match the schema (toml's message names the key
    /// and the line).
    #[error("invalid robot config {path}: {message}")]
    Parse {
        /// File that was parsed (`<string>` for in-memory text).
        path: PathBuf,
        /// toml's error message (key, line, what was expected).
        message: String,
    },
    /// The values parse but are not a valid robot model.
    #[error("invalid robot config {path}: key `{}`: {}", .source.key, .source.message)]
    Invalid {
        /// File that was parsed.
        path: PathBuf,
        /// What is wrong, and where.
        #[source]
        source: ModelError,
    },
}

/// A value of the robot description that is not acceptable (key path as in the TOML file).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("key `{key}`: {message}")]
pub struct ModelError {
    /// Key path, e.g. `right.lower[3]`.
    pub key: String,
    /// What was expected.
    pub message: String,
}

impl ModelError {
    pub(crate) fn new(key: impl Into<String>, message: impl Into<String>) -> Self {
        Self {
            key: key.into(),
            message: message.into(),
        }
    }
}

/// A joint configuration that cannot be used (joint numbers are 1-based like the WAM manual).
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum JointError {
    /// A joint value is NaN or infinite.
    #[error("{side} arm joint {joint}: value {value} is not finite")]
    NotFinite {
        /// Arm.
        side: Side,
        /// Joint number, 1..=7.
        joint: usize,
        /// Offending value.
        value: f64,
    },
    /// A joint value lies outside the joint limits.
    #[error(
        "{side} arm joint {joint}: {value:.6} rad is outside the limits [{lower}, {upper}] rad"
    )]
    OutOfLimits {
        /// Arm.
        side: Side,
        /// Joint number, 1..=7.
        joint: usize,
        /// Offending value.
        value: f64,
        /// Lower limit (rad).
        lower: f64,
        /// Upper limit (rad).
        upper: f64,
    },
}
