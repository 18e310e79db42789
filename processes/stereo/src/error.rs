//! Errors of the matcher.

use thiserror::Error;

/// Errors reported by [`crate::SgmMatcher`].
#[derive(Debug, Error)]
pub enum StereoError {
    /// Left and right images differ in size.
    #[error(
        "left image is {left_width}x{left_height} but right image is {right_width}x{right_height}; a rectified pair must have the same size"
    )]
    SizeMismatch {
        left_width: usize,
        left_height: usize,
        right_width: usize,
        right_height: usize,
    },
    /// An image buffer has neither `width*height` (gray) nor `3*width*height` (RGB) bytes.
    #[error(
        "{which} image buffer has {got} bytes; expected {gray} (gray) or {rgb} (RGB) for {width}x{height}"
    )]
    BufferSize {
        which: &'static str,
        got: usize,
        gray: usize,
        rgb: usize,
        width: usize,
        height: usize,
    },
    /// Left and right buffers have different channel counts.
    #[error("left image has {left} channel(s) but right image has {right}")]
    ChannelMismatch { left: usize, right: usize },
    /// The output disparity buffer has the wrong length.
    #[error("output buffer has {got} elements; expected {expected} (width*height)")]
    OutputSize { got: usize, expected: usize },
    /// Number of disparities out of range.
    #[error(
        "invalid number of disparities {got}: must be in 1..={max} (at most {hard_max} and less than the image width {width})"
    )]
    BadDisparities {
        got: usize,
        max: usize,
        hard_max: usize,
        width: usize,
    },
    /// Image too small for the matcher.
    #[error("image {width}x{height} is too small: need at least {min_width}x{min_height}")]
    ImageTooSmall {
        width: usize,
        height: usize,
        min_width: usize,
        min_height: usize,
    },
    /// A matcher parameter is out of range.
    #[error("invalid parameter `{name}`: {reason}")]
    BadParam { name: &'static str, reason: String },
}
