//! MJPEG frames as USB cameras send them: whole JPEGs decode into both eyes, frames without
//! Huffman tables (the MJPEG convention) decode with the standard ones, and truncated or
//! corrupt frames are errors, never a panic or a half image.

use camera::config::PixelFormat;
use camera::decode::{DecodeError, Decoder};
use shared_types::ImageEncoding;

const W: u16 = 128;
const H: u16 = 48;

fn test_image() -> Vec<u8> {
    let mut rgb = Vec::with_capacity(W as usize * H as usize * 3);
    for y in 0..H as usize {
        for x in 0..W as usize {
            // Smooth gradients (JPEG keeps them well), different per half.
            let half = if x < W as usize / 2 { 0 } else { 100 };
            rgb.extend_from_slice(&[(x * 2) as u8, (y * 4) as u8, half as u8 + 50]);
        }
    }
    rgb
}

fn jpeg(rgb: &[u8]) -> Vec<u8> {
    let mut out = Vec::new();
    let enc = jpeg_encoder::Encoder::new(&mut out, 95);
    enc.encode(rgb, W, H, jpeg_encoder::ColorType::Rgb).unwrap();
    out
}

/// Removes every DHT segment (FF C4): what many UVC cameras send.
fn strip_huffman_tables(j: &[u8]) -> Vec<u8> {
    let mut out = j[..2].to_vec();
    let mut i = 2;
    while i + 4 <= j.len() && j[i] == 0xFF {
        let marker = j[i + 1];
        let len = u16::from_be_bytes([j[i + 2], j[i + 3]]) as usize;
        if marker == 0xDA {
            break;
        }
        if marker != 0xC4 {
            out.extend_from_slice(&j[i..i + 2 + len]);
        }
        i += 2 + len;
    }
    out.extend_from_slice(&j[i..]);
    out
}

fn mean_abs_diff(a: &[u8], b: &[u8]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| x.abs_diff(*y) as f64)
        .sum::<f64>()
        / a.len() as f64
}

fn halves(rgb: &[u8]) -> (Vec<u8>, Vec<u8>) {
    let (w, half) = (W as usize * 3, W as usize / 2 * 3);
    let mut l = Vec::new();
    let mut r = Vec::new();
    for row in rgb.chunks_exact(w) {
        l.extend_from_slice(&row[..half]);
        r.extend_from_slice(&row[half..]);
    }
    (l, r)
}

#[test]
fn whole_and_table_less_jpegs_decode_into_both_eyes() {
    let rgb = test_image();
    let (want_l, want_r) = halves(&rgb);
    let mut d = Decoder::new(PixelFormat::Mjpg, W.into(), H.into(), ImageEncoding::Rgb8);
    let n = want_l.len();
    let (mut l, mut r) = (vec![0u8; n], vec![0u8; n]);
    let j = jpeg(&rgb);
    for frame in [j.clone(), strip_huffman_tables(&j)] {
        d.decode_split(&frame, &mut l, &mut r).unwrap();
        assert!(
            mean_abs_diff(&l, &want_l) < 3.0,
            "{}",
            mean_abs_diff(&l, &want_l)
        );
        assert!(mean_abs_diff(&r, &want_r) < 3.0);
    }
    assert!(strip_huffman_tables(&j).len() < j.len());
    // Mono: the luma of the same frame.
    let mut m = Decoder::new(PixelFormat::Mjpg, W.into(), H.into(), ImageEncoding::Mono8);
    let (mut l, mut r) = (vec![0u8; n / 3], vec![0u8; n / 3]);
    m.decode_split(&j, &mut l, &mut r).unwrap();
    assert!(l.iter().any(|&v| v > 0));
}

#[test]
fn a_whole_frame_decodes_into_the_decoders_own_image() {
    let rgb = test_image();
    let j = jpeg(&rgb);
    for (enc, ch) in [(ImageEncoding::Rgb8, 3), (ImageEncoding::Mono8, 1)] {
        let mut d = Decoder::new(PixelFormat::Mjpg, W.into(), H.into(), enc);
        let mut want = vec![0u8; W as usize * H as usize * ch];
        d.decode(&j, &mut want).unwrap();
        assert_eq!(d.decode_frame(&j).unwrap(), &want[..], "{enc:?}");
        assert!(d.decode_frame(&j[..j.len() / 2]).is_err());
    }
    let mut y = Decoder::new(PixelFormat::Yuyv, 4, 1, ImageEncoding::Mono8);
    let frame = [16u8, 128, 17, 128, 18, 128, 19, 128];
    assert_eq!(y.decode_frame(&frame).unwrap(), &[16u8, 17, 18, 19][..]);
    assert!(y.decode_frame(&frame[..6]).is_err());
}

#[test]
fn truncated_corrupt_and_wrong_size_frames_are_errors() {
    let rgb = test_image();
    let j = jpeg(&rgb);
    let mut d = Decoder::new(PixelFormat::Mjpg, W.into(), H.into(), ImageEncoding::Rgb8);
    let mut out = vec![0u8; rgb.len()];
    // Cut mid-scan: no EOI.
    let e = d.decode(&j[..j.len() / 2], &mut out).unwrap_err();
    assert!(
        matches!(e, DecodeError::Truncated { marker: "EOI", .. }),
        "{e}"
    );
    // Garbage in the header.
    let mut bad = j.clone();
    for b in bad.iter_mut().skip(2).take(40) {
        *b = 0x5A;
    }
    assert!(d.decode(&bad, &mut out).is_err());
    // Another size than configured.
    let mut other = Decoder::new(PixelFormat::Mjpg, 64, 48, ImageEncoding::Rgb8);
    let e = other.decode(&j, &mut vec![0u8; 64 * 48 * 3]).unwrap_err();
    assert!(matches!(e, DecodeError::Size { got_w: 128, .. }), "{e}");
    // Random bytes never panic.
    let mut x = 0x1234_5678u32;
    for len in [0usize, 1, 2, 3, 10, 100, 1000, 5000] {
        let mut noise: Vec<u8> = (0..len)
            .map(|_| {
                x ^= x << 13;
                x ^= x >> 17;
                x ^= x << 5;
                x as u8
            })
            .collect();
        if len >= 4 {
            noise[0] = 0xFF;
            noise[1] = 0xD8;
            noise[len - 2] = 0xFF;
            noise[len - 1] = 0xD9;
        }
        assert!(d.decode(&noise, &mut out).is_err());
    }
}

/// YUYV against OpenCV's `cvtColor(COLOR_YUV2RGB_YUYV)` and `COLOR_YUV2GRAY_YUYV` on a fixture
/// of random bytes (`tests/fixtures/yuyv/make_yuyv_fixture.py`): the same bytes, on whichever
/// path this CPU takes (AVX2 or not; 22 columns also exercise the tail of the blocked loop).
#[test]
fn yuyv_matches_opencv() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/yuyv");
    let read = |f: &str| std::fs::read(dir.join(f)).unwrap();
    let (yuyv, rgb, grey) = (read("yuyv.bin"), read("rgb.bin"), read("grey.bin"));
    let (w, h) = (22u32, 6u32);
    let mut d = Decoder::new(PixelFormat::Yuyv, w, h, ImageEncoding::Rgb8);
    let mut out = vec![0u8; (w * h * 3) as usize];
    d.decode(&yuyv, &mut out).unwrap();
    assert_eq!(out, rgb);
    let mut d = Decoder::new(PixelFormat::Yuyv, w, h, ImageEncoding::Mono8);
    let mut out = vec![0u8; (w * h) as usize];
    d.decode(&yuyv, &mut out).unwrap();
    assert_eq!(out, grey);
}
