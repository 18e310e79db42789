//! Image files of datasets and exports: PNG (RGB8, gray8) and Middlebury PFM (little-endian
//! float32, bottom row first, `inf` = unknown), the format the stereo crate and OpenCV script read.

use crate::error::{Result, SynthError, io_err};
use std::io::Write;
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

/// Encodes a PFM (`Pf`, scale −1 = little-endian, rows bottom to top); NaN is written as inf.
pub fn encode_pfm(w: usize, h: usize, data: &[f32]) -> Vec<u8> {
    let mut out = format!("Pf\n{w} {h}\n-1.0\n").into_bytes();
    out.reserve(w * h * 4);
    for y in (0..h).rev() {
        for &v in &data[y * w..(y + 1) * w] {
            let v = if v.is_nan() { f32::INFINITY } else { v };
            out.extend_from_slice(&v.to_le_bytes());
        }
    }
    out
}

pub fn save_pfm(path: &Path, w: usize, h: usize, data: &[f32]) -> Result<()> {
    let mut f = std::fs::File::create(path).map_err(|e| io_err(path, e))?;
    f.write_all(&encode_pfm(w, h, data))
        .map_err(|e| io_err(path, e))
}

/// Decodes a little-endian gray PFM written by [`encode_pfm`] (rows returned top to bottom).
pub fn decode_pfm(bytes: &[u8], path: &Path) -> Result<(usize, usize, Vec<f32>)> {
    let bad = |m: &str| image_err(path, format!("not a gray little-endian PFM: {m}"));
    let mut fields = Vec::new();
    let mut pos = 0;
    while fields.len() < 4 && pos < bytes.len() {
        while pos < bytes.len() && bytes[pos].is_ascii_whitespace() {
            pos += 1;
        }
        let start = pos;
        while pos < bytes.len() && !bytes[pos].is_ascii_whitespace() {
            pos += 1;
        }
        fields.push(String::from_utf8_lossy(&bytes[start..pos]).to_string());
    }
    pos += 1; // the single whitespace byte after the scale
    if fields.len() < 4 || fields[0] != "Pf" {
        return Err(bad("header"));
    }
    let w: usize = fields[1].parse().map_err(|_| bad("width"))?;
    let h: usize = fields[2].parse().map_err(|_| bad("height"))?;
    let scale: f32 = fields[3].parse().map_err(|_| bad("scale"))?;
    if scale >= 0.0 {
        return Err(bad("big-endian"));
    }
    let body = bytes
        .get(pos..pos + w * h * 4)
        .ok_or_else(|| bad("truncated"))?;
    let mut data = vec![0f32; w * h];
    for y in 0..h {
        for x in 0..w {
            let i = ((h - 1 - y) * w + x) * 4;
            data[y * w + x] = f32::from_le_bytes([body[i], body[i + 1], body[i + 2], body[i + 3]]);
        }
    }
    Ok((w, h, data))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pfm_round_trip_flips_rows() {
        let d = vec![1.0, 2.0, f32::INFINITY, 4.0, 5.0, f32::NAN];
        let b = encode_pfm(3, 2, &d);
        let (w, h, e) = decode_pfm(&b, Path::new("x.pfm")).unwrap();
        assert_eq!((w, h), (3, 2));
        assert_eq!(&e[..5], &d[..5]);
        assert!(e[5].is_infinite());
        // Bottom row first in the file.
        let body = &b[b.len() - 24..];
        assert_eq!(f32::from_le_bytes(body[0..4].try_into().unwrap()), 4.0);
    }
}
