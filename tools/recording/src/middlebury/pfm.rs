//! PFM disparity maps in the Middlebury convention: `Pf` (one channel), a negative scale for
//! little-endian float32, rows stored bottom to top, `inf` for unknown. In memory: row-major,
//! top row first, NaN for invalid.

use std::io::{BufRead, BufReader, Read, Write};
use std::path::Path;
use thiserror::Error;

/// Errors of PFM reading and writing.
#[derive(Debug, Error)]
pub enum PfmError {
    #[error("{path}: {reason}")]
    Io {
        path: String,
        reason: std::io::Error,
    },
    #[error("{path}: not a PFM file: {reason}")]
    Header { path: String, reason: String },
    #[error("{path}: truncated: expected {expected} bytes of pixel data, found {found}")]
    Truncated {
        path: String,
        expected: usize,
        found: usize,
    },
    #[error("data has {got} values, expected {expected} for {width}x{height}")]
    Size {
        got: usize,
        expected: usize,
        width: usize,
        height: usize,
    },
}

/// A one-channel float image, row-major, top row first; NaN = unknown.
#[derive(Debug, Clone, PartialEq)]
pub struct Pfm {
    pub width: usize,
    pub height: usize,
    pub data: Vec<f32>,
}

/// Encode a disparity map as PFM bytes (little-endian, bottom row first, NaN/inf → inf).
pub fn encode(width: usize, height: usize, data: &[f32]) -> Result<Vec<u8>, PfmError> {
    if data.len() != width * height {
        return Err(PfmError::Size {
            got: data.len(),
            expected: width * height,
            width,
            height,
        });
    }
    let mut out = format!("Pf\n{width} {height}\n-1.0\n").into_bytes();
    out.reserve(width * height * 4);
    for y in (0..height).rev() {
        for &v in &data[y * width..(y + 1) * width] {
            let v = if v.is_finite() { v } else { f32::INFINITY };
            out.extend_from_slice(&v.to_le_bytes());
        }
    }
    Ok(out)
}

/// Write a disparity map to `path` (see [`encode`]).
pub fn write(path: &Path, width: usize, height: usize, data: &[f32]) -> Result<(), PfmError> {
    let bytes = encode(width, height, data)?;
    let io = |reason| PfmError::Io {
        path: path.display().to_string(),
        reason,
    };
    let mut f = std::fs::File::create(path).map_err(io)?;
    f.write_all(&bytes).map_err(io)
}

fn header_token<R: BufRead>(r: &mut R, path: &str) -> Result<String, PfmError> {
    let mut tok = Vec::new();
    loop {
        let mut b = [0u8; 1];
        let n = r.read(&mut b).map_err(|reason| PfmError::Io {
            path: path.to_string(),
            reason,
        })?;
        if n == 0 {
            break;
        }
        if b[0].is_ascii_whitespace() {
            if tok.is_empty() {
                continue;
            }
            break;
        }
        tok.push(b[0]);
        if tok.len() > 64 {
            return Err(PfmError::Header {
                path: path.to_string(),
                reason: "header token too long".into(),
            });
        }
    }
    String::from_utf8(tok).map_err(|_| PfmError::Header {
        path: path.to_string(),
        reason: "header is not text".into(),
    })
}

/// Decode PFM bytes (`Pf`; `PF` colour files keep their first channel). `inf` and NaN → NaN.
pub fn decode<R: Read>(reader: R, path: &str) -> Result<Pfm, PfmError> {
    let mut r = BufReader::new(reader);
    let hdr = |reason: String| PfmError::Header {
        path: path.to_string(),
        reason,
    };
    let magic = header_token(&mut r, path)?;
    let channels = match magic.as_str() {
        "Pf" => 1,
        "PF" => 3,
        m => return Err(hdr(format!("magic is {m:?}, expected \"Pf\" or \"PF\""))),
    };
    let width: usize = header_token(&mut r, path)?
        .parse()
        .map_err(|_| hdr("bad width".into()))?;
    let height: usize = header_token(&mut r, path)?
        .parse()
        .map_err(|_| hdr("bad height".into()))?;
    let scale: f32 = header_token(&mut r, path)?
        .parse()
        .map_err(|_| hdr("bad scale".into()))?;
    if width == 0 || height == 0 || width > 1 << 16 || height > 1 << 16 {
        return Err(hdr(format!("implausible size {width}x{height}")));
    }
    if scale == 0.0 || !scale.is_finite() {
        return Err(hdr(format!("scale must be non-zero, got {scale}")));
    }
    let little = scale < 0.0;
    let expected = width * height * channels * 4;
    let mut raw = Vec::with_capacity(expected);
    r.take(expected as u64)
        .read_to_end(&mut raw)
        .map_err(|reason| PfmError::Io {
            path: path.to_string(),
            reason,
        })?;
    if raw.len() < expected {
        return Err(PfmError::Truncated {
            path: path.to_string(),
            expected,
            found: raw.len(),
        });
    }
    let mut data = vec![0f32; width * height];
    for (i, px) in raw.chunks_exact(4 * channels).enumerate() {
        let b = [px[0], px[1], px[2], px[3]];
        let v = if little {
            f32::from_le_bytes(b)
        } else {
            f32::from_be_bytes(b)
        };
        let (x, yb) = (i % width, i / width);
        data[(height - 1 - yb) * width + x] = if v.is_finite() { v } else { f32::NAN };
    }
    Ok(Pfm {
        width,
        height,
        data,
    })
}

/// Read a PFM file (see [`decode`]).
pub fn read(path: &Path) -> Result<Pfm, PfmError> {
    let p = path.display().to_string();
    let f = std::fs::File::open(path).map_err(|reason| PfmError::Io {
        path: p.clone(),
        reason,
    })?;
    decode(f, &p)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_keeps_values_orientation_and_invalid() {
        let (w, h) = (5, 3);
        let mut d: Vec<f32> = (0..w * h).map(|i| i as f32 * 0.25).collect();
        d[7] = f32::NAN;
        d[8] = f32::INFINITY;
        let bytes = encode(w, h, &d).unwrap();
        assert!(bytes.starts_with(b"Pf\n5 3\n-1.0\n"));
        // first stored row is the bottom row
        let first = f32::from_le_bytes(bytes[12..16].try_into().unwrap());
        assert_eq!(first, d[2 * w]);
        let back = decode(&bytes[..], "mem").unwrap();
        assert_eq!((back.width, back.height), (w, h));
        for (a, b) in d.iter().zip(&back.data) {
            if a.is_finite() {
                assert_eq!(a, b);
            } else {
                assert!(b.is_nan());
            }
        }
    }

    #[test]
    fn rejects_garbage_and_truncation() {
        assert!(matches!(
            decode(&b"P5\n2 2\n255\n"[..], "x"),
            Err(PfmError::Header { .. })
        ));
        assert!(matches!(
            decode(&b"Pf\n2 2\n-1.0\n\0\0\0\0"[..], "x"),
            Err(PfmError::Truncated { .. })
        ));
        assert!(matches!(
            encode(2, 2, &[0.0; 3]),
            Err(PfmError::Size { .. })
        ));
        // big-endian files are read too
        let mut be = b"Pf\n1 1\n1.0\n".to_vec();
        be.extend_from_slice(&3.5f32.to_be_bytes());
        assert_eq!(decode(&be[..], "x").unwrap().data, vec![3.5]);
    }

    #[test]
    fn pfm_round_trip_flips_rows() {
        let d = vec![1.0, 2.0, f32::INFINITY, 4.0, 5.0, f32::NAN];
        let b = encode(3, 2, &d).unwrap();
        let e = decode(&b[..], "x.pfm").unwrap();
        assert_eq!((e.width, e.height), (3, 2));
        assert_eq!(&e.data[..2], &d[..2]);
        assert_eq!(&e.data[3..5], &d[3..5]);
        // unknown (inf in the file) reads back as NaN
        assert!(e.data[2].is_nan() && e.data[5].is_nan());
        // Bottom row first in the file.
        let body = &b[b.len() - 24..];
        assert_eq!(f32::from_le_bytes(body[0..4].try_into().unwrap()), 4.0);
        assert!(f32::from_le_bytes(body[20..24].try_into().unwrap()).is_infinite());
    }
}
