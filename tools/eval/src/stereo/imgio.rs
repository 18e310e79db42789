//! PNG (and PGM/PPM) files to and from plain row-major buffers: the scene images, ground
//! truth and masks of the evaluation, and its pictures.

use std::path::Path;
use thiserror::Error;

/// An image file that cannot be read, decoded or written; names the file.
#[derive(Debug, Error)]
pub enum ImageError {
    #[error("cannot read image {path}: {source}")]
    Read {
        path: String,
        source: image::ImageError,
    },
    #[error("cannot write image {path}: {source}")]
    Write {
        path: String,
        source: image::ImageError,
    },
}

/// An 8-bit image, row-major, origin top-left, `channels` interleaved bytes per pixel (1 or 3).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Image8 {
    pub width: usize,
    pub height: usize,
    pub channels: usize,
    pub data: Vec<u8>,
}

impl Image8 {
    /// The image converted to one gray channel (the matcher's weights, [`::stereo::census::rgb_to_gray`]).
    pub fn to_gray(&self) -> Image8 {
        if self.channels == 1 {
            return self.clone();
        }
        let mut data = vec![0u8; self.width * self.height];
        ::stereo::census::rgb_to_gray(&self.data, &mut data);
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

fn read_dynamic(path: &Path) -> Result<image::DynamicImage, ImageError> {
    let err = |source| ImageError::Read {
        path: path.display().to_string(),
        source,
    };
    image::ImageReader::open(path)
        .map_err(|e| err(image::ImageError::IoError(e)))?
        .with_guessed_format()
        .map_err(|e| err(image::ImageError::IoError(e)))?
        .decode()
        .map_err(err)
}

/// Load an image (PNG, PGM/PPM) as 8-bit gray.
pub fn load_gray(path: &Path) -> Result<Image8, ImageError> {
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
pub fn load_rgb(path: &Path) -> Result<Image8, ImageError> {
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
pub fn load_raw_u8(path: &Path) -> Result<Image8, ImageError> {
    load_gray(path)
}

/// Write an 8-bit gray or RGB image as PNG.
pub fn save_png(path: &Path, img: &Image8) -> Result<(), ImageError> {
    let color = if img.channels == 3 {
        image::ExtendedColorType::Rgb8
    } else {
        image::ExtendedColorType::L8
    };
    image::save_buffer(path, &img.data, img.width as u32, img.height as u32, color).map_err(|e| {
        ImageError::Write {
            path: path.display().to_string(),
            source: e,
        }
    })
}
