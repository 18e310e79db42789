//! Device pixels into the pipeline's: YUYV and MJPEG frames into one rgb8 or mono8 image per
//! eye, a side-by-side frame split down the middle on the way.
//!
//! YUYV is converted with BT.601 limited-range coefficients in 20-bit fixed point, the ones
//! OpenCV's `cvtColor(COLOR_YUV2RGB_YUYV)` uses (UVC cameras send BT.601), so a frame decoded here
//! and there gives the same bytes. Mono8 is the Y plane as it is (OpenCV's `COLOR_YUV2GRAY_YUYV`).

use crate::config::PixelFormat;
use shared_types::ImageEncoding;
use zune_jpeg::JpegDecoder;
use zune_jpeg::zune_core::bytestream::ZCursor;
use zune_jpeg::zune_core::colorspace::ColorSpace;
use zune_jpeg::zune_core::options::DecoderOptions;

/// Why a frame was dropped instead of published.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum DecodeError {
    /// The buffer holds fewer bytes than the format needs (a half-written buffer).
    #[error("{format} frame of {got} bytes, expected {expected} for {width}x{height}")]
    Short {
        /// The format.
        format: PixelFormat,
        /// Bytes received.
        got: usize,
        /// Bytes a whole frame has.
        expected: usize,
        /// Frame width.
        width: u32,
        /// Frame height.
        height: u32,
    },
    /// Not a whole JPEG (no SOI or EOI marker): a truncated transfer.
    #[error("MJPEG frame of {len} bytes is truncated (no {marker} marker)")]
    Truncated {
        /// Bytes received.
        len: usize,
        /// The missing marker.
        marker: &'static str,
    },
    /// The JPEG decoder refused it.
    #[error("MJPEG frame does not decode: {0}")]
    Jpeg(String),
    /// A JPEG of another size than the configured one.
    #[error("MJPEG frame is {got_w}x{got_h}, the camera is configured for {width}x{height}")]
    Size {
        /// Decoded width.
        got_w: u32,
        /// Decoded height.
        got_h: u32,
        /// Configured width.
        width: u32,
        /// Configured height.
        height: u32,
    },
}

// BT.601 limited range, 2^20 fixed point (OpenCV's ITUR_BT_601_* constants).
const SHIFT: i32 = 20;
const CY: i32 = 1_220_542; // 1.164 * 2^20
const CVR: i32 = 1_673_527; // 1.596
const CVG: i32 = -852_492; // -0.813
const CUG: i32 = -409_993; // -0.391
const CUB: i32 = 2_116_026; // 2.018
const HALF: i32 = 1 << (SHIFT - 1);

#[inline(always)]
fn clamp_u8(v: i32) -> u8 {
    v.clamp(0, 255) as u8
}

/// Converts columns `x0 .. x0 + w` of a packed YUYV image (`stride` bytes per row, `h` rows) to
/// `encoding` in `dst` (`w * h * channels` bytes). `x0` and `w` must be even.
pub fn yuyv_window(
    src: &[u8],
    stride: usize,
    x0: usize,
    w: usize,
    h: usize,
    encoding: ImageEncoding,
    dst: &mut [u8],
) {
    debug_assert!(x0.is_multiple_of(2) && w.is_multiple_of(2));
    let ch = encoding.channels();
    for (row, out) in dst.chunks_exact_mut(w * ch).take(h).enumerate() {
        let line = &src[row * stride + 2 * x0..row * stride + 2 * (x0 + w)];
        match encoding {
            ImageEncoding::Mono8 => {
                for (o, q) in out.chunks_exact_mut(2).zip(line.chunks_exact(4)) {
                    o[0] = q[0];
                    o[1] = q[2];
                }
            }
            ImageEncoding::Rgb8 => yuyv_row_to_rgb(line, out),
        }
    }
}

/// One row of YUYV (`4 * n` bytes) into `6 * n` bytes of RGB, with AVX2 where the CPU has it.
fn yuyv_row_to_rgb(line: &[u8], out: &mut [u8]) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2 (detected just above), all the function asks for.
        return unsafe { yuyv_row_to_rgb_avx2(line, out) };
    }
    yuyv_row_to_rgb_any(line, out)
}

/// [`yuyv_row_to_rgb_any`] with AVX2, 8 pixels (16 bytes of YUYV) at a time: the same i32
/// arithmetic in 8 lanes (so the same bytes), Y and the duplicated U V of each pair gathered
/// with one `pshufb` each, and the clamped R G B bytes interleaved with one more. The
/// compiler's vectorisation of the portable loop is held back by its byte-wise interleaving
/// stores (3 per pixel); here a block is two 16-byte stores. Blocks whose second store would
/// pass the end of `out` (the row's last 2 or 3) go through the portable loop.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn yuyv_row_to_rgb_avx2(line: &[u8], out: &mut [u8]) {
    use std::arch::x86_64::*;
    // bytes of 4 YUYV pairs: Y at 0 2 4 .., U at 1 5 9 13, V at 3 7 11 15; -1 = zero
    let pick_y = _mm_setr_epi8(0, 2, 4, 6, 8, 10, 12, 14, -1, -1, -1, -1, -1, -1, -1, -1);
    let pick_u = _mm_setr_epi8(1, 1, 5, 5, 9, 9, 13, 13, -1, -1, -1, -1, -1, -1, -1, -1);
    let pick_v = _mm_setr_epi8(3, 3, 7, 7, 11, 11, 15, 15, -1, -1, -1, -1, -1, -1, -1, -1);
    // after the packs each 128-bit lane is r0..3 g0..3 b0..3 b0..3 of its 4 pixels
    let interleave = _mm256_setr_epi8(
        0, 4, 8, 1, 5, 9, 2, 6, 10, 3, 7, 11, -1, -1, -1, -1, 0, 4, 8, 1, 5, 9, 2, 6, 10, 3, 7, 11,
        -1, -1, -1, -1,
    );
    let c = |v: i32| _mm256_set1_epi32(v);
    let (cy, cvr, cvg, cug, cub) = (c(CY), c(CVR), c(CVG), c(CUG), c(CUB));
    let (k16, k128, half, zero) = (c(16), c(128), c(HALF), _mm256_setzero_si256());
    let blocks = line.len() / 16;
    let mut done = 0;
    for k in 0..blocks {
        // the second 16-byte store ends at 24 * k + 28
        let (Some(q), Some(o)) = (
            line.get(16 * k..16 * k + 16),
            out.get_mut(24 * k..24 * k + 28),
        ) else {
            break;
        };
        // SAFETY: `q` is 16 bytes, all `_mm_loadu_si128` reads (unaligned).
        let q = unsafe { _mm_loadu_si128(q.as_ptr() as *const __m128i) };
        let widen = |m: __m128i| _mm256_cvtepu8_epi32(_mm_shuffle_epi8(q, m));
        let y = _mm256_mullo_epi32(
            _mm256_max_epi32(_mm256_sub_epi32(widen(pick_y), k16), zero),
            cy,
        );
        let y = _mm256_add_epi32(y, half);
        let u = _mm256_sub_epi32(widen(pick_u), k128);
        let v = _mm256_sub_epi32(widen(pick_v), k128);
        let shift = |x: __m256i| _mm256_srai_epi32::<SHIFT>(x);
        let r = shift(_mm256_add_epi32(y, _mm256_mullo_epi32(cvr, v)));
        let g = shift(_mm256_add_epi32(
            _mm256_add_epi32(y, _mm256_mullo_epi32(cvg, v)),
            _mm256_mullo_epi32(cug, u),
        ));
        let b = shift(_mm256_add_epi32(y, _mm256_mullo_epi32(cub, u)));
        // saturating packs: the values fit i16, then clamp to 0..=255 as `clamp_u8`
        let rgb = _mm256_packus_epi16(_mm256_packs_epi32(r, g), _mm256_packs_epi32(b, b));
        let rgb = _mm256_shuffle_epi8(rgb, interleave);
        // SAFETY: `o` is 28 bytes: the stores write o[0..16] and o[12..28] (unaligned); the
        // second overwrites the first's 4 spare bytes.
        unsafe {
            _mm_storeu_si128(o.as_mut_ptr() as *mut __m128i, _mm256_castsi256_si128(rgb));
            _mm_storeu_si128(
                o.as_mut_ptr().add(12) as *mut __m128i,
                _mm256_extracti128_si256::<1>(rgb),
            );
        }
        done = k + 1;
    }
    yuyv_row_to_rgb_any(&line[16 * done..], &mut out[24 * done..])
}

/// Pairs of pixels this many at a time: the components are first gathered into arrays so the
/// arithmetic runs over whole lanes, then interleaved on the way out.
const BLOCK: usize = 8;

#[inline(always)]
fn yuyv_row_to_rgb_any(line: &[u8], out: &mut [u8]) {
    let mut blocks_in = line.chunks_exact(4 * BLOCK);
    let mut blocks_out = out.chunks_exact_mut(6 * BLOCK);
    for (q, o) in (&mut blocks_in).zip(&mut blocks_out) {
        let (mut y, mut u, mut v) = ([0i32; 2 * BLOCK], [0i32; BLOCK], [0i32; BLOCK]);
        for i in 0..BLOCK {
            y[2 * i] = i32::from(q[4 * i]);
            u[i] = i32::from(q[4 * i + 1]) - 128;
            y[2 * i + 1] = i32::from(q[4 * i + 2]);
            v[i] = i32::from(q[4 * i + 3]) - 128;
        }
        let mut rgb = [0u8; 6 * BLOCK];
        for k in 0..2 * BLOCK {
            let (u, v) = (u[k / 2], v[k / 2]);
            let y = (y[k] - 16).max(0) * CY;
            rgb[3 * k] = clamp_u8((y + HALF + CVR * v) >> SHIFT);
            rgb[3 * k + 1] = clamp_u8((y + HALF + CVG * v + CUG * u) >> SHIFT);
            rgb[3 * k + 2] = clamp_u8((y + HALF + CUB * u) >> SHIFT);
        }
        o.copy_from_slice(&rgb);
    }
    for (q, o) in blocks_in
        .remainder()
        .chunks_exact(4)
        .zip(blocks_out.into_remainder().chunks_exact_mut(6))
    {
        let u = i32::from(q[1]) - 128;
        let v = i32::from(q[3]) - 128;
        for (k, y) in [q[0], q[2]].into_iter().enumerate() {
            let y = (i32::from(y) - 16).max(0) * CY;
            o[3 * k] = clamp_u8((y + HALF + CVR * v) >> SHIFT);
            o[3 * k + 1] = clamp_u8((y + HALF + CVG * v + CUG * u) >> SHIFT);
            o[3 * k + 2] = clamp_u8((y + HALF + CUB * u) >> SHIFT);
        }
    }
}

/// Copies columns `x0 .. x0 + w` of an interleaved image with `ch` bytes per pixel.
fn copy_window(src: &[u8], stride: usize, x0: usize, w: usize, ch: usize, dst: &mut [u8]) {
    for (row, out) in dst.chunks_exact_mut(w * ch).enumerate() {
        let start = row * stride + x0 * ch;
        out.copy_from_slice(&src[start..start + w * ch]);
    }
}

/// Decodes device frames of one size and format into per-eye images, reusing its buffers.
#[derive(Debug)]
pub struct Decoder {
    format: PixelFormat,
    width: u32,
    height: u32,
    encoding: ImageEncoding,
    /// A whole decoded frame, before the split (MJPEG, and YUYV for `decode_frame`).
    jpeg: Vec<u8>,
    /// A table-less MJPEG frame with the AVI1 marker added.
    marked: Vec<u8>,
}

/// Whether the JPEG `frame` has no Huffman table (DHT) before its scan and no AVI1 marker:
/// UVC cameras often send such frames, meaning the standard tables of ITU-T T.81 Annex K.
fn lacks_huffman_tables(frame: &[u8]) -> bool {
    let mut i = 2;
    while i + 4 <= frame.len() && frame[i] == 0xFF {
        let marker = frame[i + 1];
        let len = u16::from_be_bytes([frame[i + 2], frame[i + 3]]) as usize;
        match marker {
            0xC4 => return false,
            0xDA => return true,
            0xE0 if frame[i + 4..].starts_with(b"AVI1") => return false,
            _ => {}
        }
        i += 2 + len;
    }
    false
}

/// APP0 "AVI1": the Motion-JPEG-in-AVI marker that tells the decoder to use the standard
/// Huffman tables for a frame that carries none.
const AVI1_APP0: [u8; 9] = [0xFF, 0xE0, 0x00, 0x07, b'A', b'V', b'I', b'1', 0x00];

impl Decoder {
    /// A decoder of `width x height` frames of `format` into `encoding`.
    pub fn new(format: PixelFormat, width: u32, height: u32, encoding: ImageEncoding) -> Decoder {
        Decoder {
            format,
            width,
            height,
            encoding,
            jpeg: Vec::new(),
            marked: Vec::new(),
        }
    }

    /// Bytes of one eye's image of `w x h` pixels.
    pub fn eye_len(&self, w: u32, h: u32) -> usize {
        w as usize * h as usize * self.encoding.channels()
    }

    /// Decodes a whole frame into one image (two-devices layout): `out` holds
    /// `width * height * channels` bytes.
    pub fn decode(&mut self, frame: &[u8], out: &mut [u8]) -> Result<(), DecodeError> {
        let w = self.width as usize;
        self.decode_windows(frame, &mut [(0, w, out)])
    }

    /// Decodes columns `x0 .. x0 + w` of a frame into `out` (one eye of a side-by-side frame).
    pub fn decode_window(
        &mut self,
        frame: &[u8],
        x0: usize,
        w: usize,
        out: &mut [u8],
    ) -> Result<(), DecodeError> {
        self.decode_windows(frame, &mut [(x0, w, out)])
    }

    /// Decodes a side-by-side frame into its two halves, the left half into `left`.
    pub fn decode_split(
        &mut self,
        frame: &[u8],
        left: &mut [u8],
        right: &mut [u8],
    ) -> Result<(), DecodeError> {
        let half = self.width as usize / 2;
        self.decode_windows(frame, &mut [(0, half, left), (half, half, right)])
    }

    /// Decodes a whole frame into the decoder's own image and returns it (whole frame width,
    /// `width * height * channels` bytes): for taking the eyes from it where they are rather
    /// than from copies.
    pub fn decode_frame(&mut self, frame: &[u8]) -> Result<&[u8], DecodeError> {
        match self.format {
            PixelFormat::Mjpg => self.decode_jpeg(frame)?,
            PixelFormat::Yuyv => {
                let (w, h) = (self.width as usize, self.height as usize);
                let mut image = std::mem::take(&mut self.jpeg);
                image.resize(w * h * self.encoding.channels(), 0);
                let res = self.decode(frame, &mut image);
                self.jpeg = image;
                res?;
            }
        }
        Ok(&self.jpeg)
    }

    fn decode_windows(
        &mut self,
        frame: &[u8],
        windows: &mut [(usize, usize, &mut [u8])],
    ) -> Result<(), DecodeError> {
        let (w, h) = (self.width as usize, self.height as usize);
        match self.format {
            PixelFormat::Yuyv => {
                let expected = w * h * 2;
                if frame.len() < expected {
                    return Err(DecodeError::Short {
                        format: self.format,
                        got: frame.len(),
                        expected,
                        width: self.width,
                        height: self.height,
                    });
                }
                for (x0, ww, out) in windows.iter_mut() {
                    yuyv_window(frame, 2 * w, *x0, *ww, h, self.encoding, out);
                }
            }
            PixelFormat::Mjpg => {
                self.decode_jpeg(frame)?;
                let ch = self.encoding.channels();
                for (x0, ww, out) in windows.iter_mut() {
                    copy_window(&self.jpeg, w * ch, *x0, *ww, ch, out);
                }
            }
        }
        Ok(())
    }

    /// One JPEG into `self.jpeg`; every failure is an error, never a panic.
    fn decode_jpeg(&mut self, frame: &[u8]) -> Result<(), DecodeError> {
        if !frame.starts_with(&[0xFF, 0xD8]) {
            return Err(DecodeError::Truncated {
                len: frame.len(),
                marker: "SOI",
            });
        }
        // Drivers pad the buffer after EOI; a transfer cut short has none.
        let tail = &frame[frame.len().saturating_sub(4096)..];
        if !tail.windows(2).any(|p| p == [0xFF, 0xD9]) {
            return Err(DecodeError::Truncated {
                len: frame.len(),
                marker: "EOI",
            });
        }
        let space = match self.encoding {
            ImageEncoding::Rgb8 => ColorSpace::RGB,
            ImageEncoding::Mono8 => ColorSpace::Luma,
        };
        let options = DecoderOptions::default()
            .jpeg_set_out_colorspace(space)
            .set_strict_mode(true);
        let frame = if lacks_huffman_tables(frame) {
            self.marked.clear();
            self.marked.extend_from_slice(&frame[..2]);
            self.marked.extend_from_slice(&AVI1_APP0);
            self.marked.extend_from_slice(&frame[2..]);
            &self.marked[..]
        } else {
            frame
        };
        let (width, height) = (self.width, self.height);
        let out = &mut self.jpeg;
        let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            let mut d = JpegDecoder::new_with_options(ZCursor::new(frame), options);
            d.decode_headers()
                .map_err(|e| DecodeError::Jpeg(format!("{e:?}")))?;
            let info = d
                .info()
                .ok_or_else(|| DecodeError::Jpeg("no header".into()))?;
            if u32::from(info.width) != width || u32::from(info.height) != height {
                return Err(DecodeError::Size {
                    got_w: info.width.into(),
                    got_h: info.height.into(),
                    width,
                    height,
                });
            }
            let n = d
                .output_buffer_size()
                .ok_or_else(|| DecodeError::Jpeg("no size".into()))?;
            out.resize(n, 0);
            d.decode_into(out)
                .map_err(|e| DecodeError::Jpeg(format!("{e:?}")))
        }));
        match result {
            Ok(r) => r,
            Err(_) => Err(DecodeError::Jpeg("the decoder failed on this frame".into())),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn yuyv_greys_and_primaries() {
        // Y 16 = black, 235 = white; U = V = 128: grey.
        let src = [16, 128, 235, 128, 82, 90, 82, 240];
        let mut rgb = [0u8; 12];
        yuyv_window(&src, 8, 0, 4, 1, ImageEncoding::Rgb8, &mut rgb);
        assert_eq!(&rgb[..6], &[0, 0, 0, 255, 255, 255]);
        // BT.601 red: Y 82, U 90, V 240.
        assert!(
            rgb[6] >= 250 && rgb[7] <= 3 && rgb[8] <= 3,
            "{:?}",
            &rgb[6..9]
        );
        let mut grey = [0u8; 4];
        yuyv_window(&src, 8, 0, 4, 1, ImageEncoding::Mono8, &mut grey);
        assert_eq!(grey, [16, 235, 82, 82]);
    }

    #[test]
    fn simd_rows_equal_the_portable_loop() {
        // every Y, U and V value, rows of every length from 0 to 40 pixel pairs
        let mut state = 7u32;
        let mut rnd = move || {
            state = state.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            (state >> 24) as u8
        };
        let mut line: Vec<u8> = (0..=255u8).flat_map(|v| [v, v, 255 - v, v]).collect();
        line.extend((0..4 * 40).map(|_| rnd()));
        for pairs in (0..=40).chain([64, 104, line.len() / 4]) {
            let q = &line[..4 * pairs];
            let (mut a, mut b) = (vec![1u8; 6 * pairs], vec![2u8; 6 * pairs]);
            yuyv_row_to_rgb(q, &mut a);
            yuyv_row_to_rgb_any(q, &mut b);
            assert_eq!(a, b, "{pairs} pairs");
        }
    }

    #[test]
    fn side_by_side_split() {
        // 8x2 YUYV, grey levels = column index * 10 + row.
        let (w, h) = (8usize, 2usize);
        let mut src = vec![128u8; w * h * 2];
        for r in 0..h {
            for c in 0..w {
                src[r * 2 * w + 2 * c] = (c * 10 + r) as u8 + 16;
            }
        }
        let mut d = Decoder::new(PixelFormat::Yuyv, 8, 2, ImageEncoding::Mono8);
        let (mut l, mut rt) = (vec![0u8; 8], vec![0u8; 8]);
        d.decode_split(&src, &mut l, &mut rt).unwrap();
        assert_eq!(l, [16, 26, 36, 46, 17, 27, 37, 47]);
        assert_eq!(rt, [56, 66, 76, 86, 57, 67, 77, 87]);
        let e = d.decode_split(&src[..20], &mut l, &mut rt).unwrap_err();
        assert!(matches!(e, DecodeError::Short { got: 20, .. }), "{e}");
    }

    #[test]
    fn broken_jpegs_are_errors() {
        let mut d = Decoder::new(PixelFormat::Mjpg, 8, 8, ImageEncoding::Rgb8);
        let mut out = vec![0u8; 8 * 8 * 3];
        for bad in [
            &[][..],
            &[0xFF, 0xD8, 0, 1, 2][..],
            &[1, 2, 3, 0xFF, 0xD9][..],
            &[0xFF, 0xD8, 0xFF, 0xDB, 0, 3, 0xFF, 0xD9][..],
        ] {
            assert!(d.decode(bad, &mut out).is_err(), "{bad:?}");
        }
    }
}
