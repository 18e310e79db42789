//! Image files of datasets and exports: PNG (RGB8, gray8). Middlebury PFM (little-endian float32,
//! bottom row first, `inf` = unknown) is written with `recording::middlebury::pfm`.

use crate::error::{Result, SynthError};
use std::path::Path;

fn image_err(path: &Path, e: impl std::fmt::Display) -> SynthError {
    SynthError::Image {
        path: path.to_path_buf(),
        message: e.to_string(),
    }
}

pub fn save_rgb_png(path: &Path, w: usize, h: usize, rgb: &[u8]) -> Result<()> {
    image::save_buffer(
        path,
        rgb,
        w as u32,
        h as u32,
        image::ExtendedColorType::Rgb8,
    )
    .map_err(|e| image_err(path, e))
}

pub fn save_gray_png(path: &Path, w: usize, h: usize, gray: &[u8]) -> Result<()> {
    image::save_buffer(path, gray, w as u32, h as u32, image::ExtendedColorType::L8)
        .map_err(|e| image_err(path, e))
}
