//! Loading images from disk into plain row-major buffers.

use crate::error::StereoError;
use std::path::Path;

/// An 8-bit image, row-major, origin top-left, `channels` interleaved bytes per pixel (1 or 3).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Image8 {
    pub width: usize,
    pub height: usize,
    pub channels: usize,
    pub data: Vec<u8>,
}

impl Image8 {
    /// The image converted to one gray channel (same weights as [`crate::census::rgb_to_gray`]).
    pub fn to_gray(&self) -> Image8 {
        if self.channels == 1 {
            return self.clone();
        }
        let mut data = vec![0u8; self.width * self.height];
        crate::census::rgb_to_gray(&self.data, &mut data);
        Image8 {
            width: self.width,
            height: self.height,
            channels: 1,
            data,
        }
    }

    /// Crop the rectangle `[x0, x0+w) x [y0, y0+h)`; `None` if it does not fit.
    pub fn crop(&self, x0: usize, y0: usize, w: usize, h: usize) -> Option<Image8> {
        if x0 + w > self.width || y0 + h > self.height {
            return None;
        }
        let c = self.channels;
        let mut data = Vec::with_capacity(w * h * c);
        for y in y0..y0 + h {
            let row = (y * self.width + x0) * c;
            data.extend_from_slice(&self.data[row..row + w * c]);
        }
        Some(Image8 {
            width: w,
            height: h,
            channels: c,
            data,
        })
    }
}

fn read_dynamic(path: &Path) -> Result<image::DynamicImage, StereoError> {
    image::ImageReader::open(path)
        .map_err(|e| StereoError::ImageRead {
            path: path.display().to_string(),
            reason: image::ImageError::IoError(e),
        })?
        .with_guessed_format()
        .map_err(|e| StereoError::ImageRead {
            path: path.display().to_string(),
            reason: image::ImageError::IoError(e),
        })?
        .decode()
        .map_err(|e| StereoError::ImageRead {
            path: path.display().to_string(),
            reason: e,
        })
}

/// Load an image (PNG, PGM/PPM) as 8-bit gray.
pub fn load_gray(path: &Path) -> Result<Image8, StereoError> {
    let img = read_dynamic(path)?.to_luma8();
    let (w, h) = img.dimensions();
    Ok(Image8 {
        width: w as usize,
        height: h as usize,
        channels: 1,
        data: img.into_raw(),
    })
}

/// Load an image (PNG, PGM/PPM) as 8-bit RGB.
pub fn load_rgb(path: &Path) -> Result<Image8, StereoError> {
    let img = read_dynamic(path)?.to_rgb8();
    let (w, h) = img.dimensions();
    Ok(Image8 {
        width: w as usize,
        height: h as usize,
        channels: 3,
        data: img.into_raw(),
    })
}

/// Load a single-channel 8-bit image keeping raw values (PGM ground truth, masks).
/// Palette / RGB images are converted to luma.
pub fn load_raw_u8(path: &Path) -> Result<Image8, StereoError> {
    load_gray(path)
}

/// Write an 8-bit gray or RGB image as PNG.
pub fn save_png(path: &Path, img: &Image8) -> Result<(), StereoError> {
    let color = if img.channels == 3 {
        image::ExtendedColorType::Rgb8
    } else {
        image::ExtendedColorType::L8
    };
    image::save_buffer(path, &img.data, img.width as u32, img.height as u32, color).map_err(|e| {
        StereoError::ImageRead {
            path: path.display().to_string(),
            reason: e,
        }
    })
}

/// Quantise a floating-point intensity image in `[0, 1]` to 8 bits.
/// NaN maps to 0, values outside `[0, 1]` saturate. Lets callers holding f32 images
/// (possibly with NaN holes) use the matcher; such regions come out invalid, never a panic.
pub fn quantize_unit_f32(src: &[f32], dst: &mut [u8]) {
    for (d, &s) in dst.iter_mut().zip(src) {
        // `as u8` saturates and maps NaN to 0.
        *d = (s * 255.0 + 0.5) as u8;
    }
}
