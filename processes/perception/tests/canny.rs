//! `perception::canny` against a plain reference (f64 Sobel, per-pixel suppression, flood-fill
//! hysteresis), against imageproc on a blurred disc, on bad input, and on a Middlebury image
//! when `../shared/data` is present.

use perception::canny::{CannyError, CannyParams, CannyScratch, canny, canny_owned, canny_strided};
use std::collections::VecDeque;

/// The textbook definition, written for clarity: Sobel with replicated borders, magnitude 0
/// outside the image, sectors by the tan 22.5° / 67.5° rule, strict thresholds, BFS hysteresis.
fn reference(img: &[u8], w: usize, h: usize, p: &CannyParams) -> Vec<u8> {
    let px = |x: isize, y: isize| -> f64 {
        let x = x.clamp(0, w as isize - 1) as usize;
        let y = y.clamp(0, h as isize - 1) as usize;
        f64::from(img[y * w + x])
    };
    let mut gx = vec![0f64; w * h];
    let mut gy = vec![0f64; w * h];
    let mut mag = vec![0f64; w * h];
    for y in 0..h as isize {
        for x in 0..w as isize {
            let dx = (px(x + 1, y - 1) + 2.0 * px(x + 1, y) + px(x + 1, y + 1))
                - (px(x - 1, y - 1) + 2.0 * px(x - 1, y) + px(x - 1, y + 1));
            let dy = (px(x - 1, y + 1) + 2.0 * px(x, y + 1) + px(x + 1, y + 1))
                - (px(x - 1, y - 1) + 2.0 * px(x, y - 1) + px(x + 1, y - 1));
            let i = y as usize * w + x as usize;
            gx[i] = dx;
            gy[i] = dy;
            mag[i] = if p.l2_gradient {
                (dx * dx + dy * dy).sqrt()
            } else {
                dx.abs() + dy.abs()
            };
        }
    }
    let m = |x: isize, y: isize| -> f64 {
        if x < 0 || y < 0 || x >= w as isize || y >= h as isize {
            0.0
        } else {
            mag[y as usize * w + x as usize]
        }
    };
    let t22 = (std::f64::consts::PI / 8.0).tan();
    let t67 = (3.0 * std::f64::consts::PI / 8.0).tan();
    let (low, high) = (f64::from(p.low), f64::from(p.high));
    // 0 none, 1 weak, 2 strong
    let mut class = vec![0u8; w * h];
    for y in 0..h as isize {
        for x in 0..w as isize {
            let i = y as usize * w + x as usize;
            let v = mag[i];
            if v <= low {
                continue;
            }
            let (ax, ay) = (gx[i].abs(), gy[i].abs());
            let is_max = if ay < ax * t22 {
                v > m(x - 1, y) && v >= m(x + 1, y)
            } else if ay > ax * t67 {
                v > m(x, y - 1) && v >= m(x, y + 1)
            } else if (gx[i] < 0.0) == (gy[i] < 0.0) {
                v > m(x - 1, y - 1) && v > m(x + 1, y + 1)
            } else {
                v > m(x + 1, y - 1) && v > m(x - 1, y + 1)
            };
            if is_max {
                class[i] = if v > high { 2 } else { 1 };
            }
        }
    }
    let mut out = vec![0u8; w * h];
    let mut queue: VecDeque<(usize, usize)> = VecDeque::new();
    for y in 0..h {
        for x in 0..w {
            if class[y * w + x] == 2 {
                out[y * w + x] = 255;
                queue.push_back((x, y));
            }
        }
    }
    while let Some((x, y)) = queue.pop_front() {
        for ny in y.saturating_sub(1)..=(y + 1).min(h - 1) {
            for nx in x.saturating_sub(1)..=(x + 1).min(w - 1) {
                let j = ny * w + nx;
                if class[j] == 1 && out[j] == 0 {
                    out[j] = 255;
                    queue.push_back((nx, ny));
                }
            }
        }
    }
    out
}

/// xorshift64*, so the tests need no rand crate.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
    }
    fn byte(&mut self) -> u8 {
        (self.next() >> 56) as u8
    }
}

fn rects(w: usize, h: usize) -> Vec<u8> {
    let mut v = vec![30u8; w * h];
    for y in 0..h {
        for x in 0..w {
            if (w / 5..w / 2).contains(&x) && (h / 4..3 * h / 4).contains(&y) {
                v[y * w + x] = 200;
            }
            if (w / 3..4 * w / 5).contains(&x) && (h / 2..h - 2).contains(&y) {
                v[y * w + x] = 120;
            }
        }
    }
    v
}

/// Anti-aliased disc: every gradient direction, many magnitude ties broken by the sectors.
fn disc(w: usize, h: usize, r: f64, fg: f64, bg: f64) -> Vec<u8> {
    let (cx, cy) = (w as f64 / 2.0 - 0.3, h as f64 / 2.0 + 0.2);
    (0..w * h)
        .map(|i| {
            let (x, y) = ((i % w) as f64, (i / w) as f64);
            let d = ((x - cx).powi(2) + (y - cy).powi(2)).sqrt() - r;
            let t = (0.5 - d).clamp(0.0, 1.0);
            (bg + (fg - bg) * t).round() as u8
        })
        .collect()
}

fn ramp(w: usize, h: usize) -> Vec<u8> {
    (0..w * h)
        .map(|i| {
            let (x, y) = (i % w, i / w);
            ((x * 7 + y * 3 + (x * y) / 5) % 256) as u8
        })
        .collect()
}

fn noise(w: usize, h: usize, seed: u64) -> Vec<u8> {
    let mut r = Rng(seed);
    (0..w * h).map(|_| r.byte()).collect()
}

/// Noise in blocks: plateaus (ties in the magnitude) and strong steps.
fn blocky(w: usize, h: usize, seed: u64) -> Vec<u8> {
    let mut r = Rng(seed);
    let cells: Vec<u8> = (0..(w / 3 + 1) * (h / 3 + 1))
        .map(|_| r.byte() & 0xC0)
        .collect();
    (0..w * h)
        .map(|i| cells[(i / w / 3) * (w / 3 + 1) + (i % w) / 3])
        .collect()
}

fn params() -> Vec<CannyParams> {
    let mut v = Vec::new();
    for l2 in [false, true] {
        for (low, high) in [
            (50.0, 150.0),
            (20.0, 60.0),
            (100.0, 100.0),
            (0.0, 300.0),
            (-1.0, 10.5),
        ] {
            v.push(CannyParams {
                low,
                high,
                l2_gradient: l2,
            });
        }
    }
    v
}

fn check(name: &str, img: &[u8], w: usize, h: usize) {
    let mut sc = CannyScratch::default();
    let mut out = vec![7u8; w * h];
    for p in params() {
        canny(img, w, h, &p, &mut sc, &mut out).expect("canny");
        let want = reference(img, w, h, &p);
        if out != want {
            let diff: Vec<(usize, usize, u8, u8)> = (0..w * h)
                .filter(|&i| out[i] != want[i])
                .map(|i| (i % w, i / w, out[i], want[i]))
                .take(10)
                .collect();
            panic!(
                "{name} {w}x{h} {p:?}: differs from the reference at (x, y, ours, ref) {diff:?}"
            );
        }
    }
}

#[test]
fn matches_reference_on_synthetic_images() {
    check("rects", &rects(40, 30), 40, 30);
    check("disc", &disc(48, 40, 13.0, 220.0, 20.0), 48, 40);
    check("faint disc", &disc(33, 31, 9.5, 90.0, 60.0), 33, 31);
    check("ramp", &ramp(37, 23), 37, 23);
    check("blocky", &blocky(45, 29, 3), 45, 29);
    for (s, (w, h)) in [(40, 32), (17, 9), (64, 3), (3, 64)]
        .into_iter()
        .enumerate()
    {
        check("noise", &noise(w, h, s as u64 + 11), w, h);
    }
}

#[test]
fn matches_reference_on_tiny_and_degenerate_images() {
    let mut seed = 100;
    for (w, h) in [
        (1, 1),
        (1, 2),
        (2, 1),
        (2, 2),
        (1, 17),
        (23, 1),
        (3, 3),
        (5, 2),
        (2, 7),
        (1, 300),
        (300, 1),
    ] {
        seed += 1;
        check("noise", &noise(w, h, seed), w, h);
        check("blocky", &blocky(w, h, seed), w, h);
        check("flat", &vec![77u8; w * h], w, h);
    }
}

#[test]
fn scratch_reuse_across_sizes_is_clean() {
    // a large image first leaves stale map rows behind; a smaller one must not see them
    let mut sc = CannyScratch::default();
    let p = CannyParams::default();
    let big = noise(50, 40, 5);
    let mut out = vec![0u8; 50 * 40];
    canny(&big, 50, 40, &p, &mut sc, &mut out).unwrap();
    for (w, h) in [(20, 10), (50, 40), (7, 60), (60, 7)] {
        let img = blocky(w, h, (w * h) as u64);
        let mut out = vec![0u8; w * h];
        canny(&img, w, h, &p, &mut sc, &mut out).unwrap();
        assert_eq!(out, reference(&img, w, h, &p), "{w}x{h}");
    }
}

#[test]
fn strided_window_equals_copied_crop() {
    let (fw, fh) = (61, 47);
    let frame = disc(fw, fh, 15.0, 240.0, 10.0);
    let (x0, y0, w, h) = (9, 6, 37, 29);
    let crop: Vec<u8> = (0..h)
        .flat_map(|y| {
            frame[(y0 + y) * fw + x0..(y0 + y) * fw + x0 + w]
                .iter()
                .copied()
        })
        .collect();
    let p = CannyParams::default();
    let mut sc = CannyScratch::default();
    let mut out = vec![0u8; w * h];
    canny_strided(&frame[y0 * fw + x0..], w, h, fw, &p, &mut sc, &mut out).unwrap();
    assert_eq!(out, canny_owned(&crop, w, h, &p).unwrap());
    assert!(out.contains(&255));
}

#[test]
fn edges_of_a_rectangle_are_closed_and_thin() {
    let (w, h) = (30, 20);
    let mut img = vec![0u8; w * h];
    for y in 5..15 {
        for x in 8..22 {
            img[y * w + x] = 255;
        }
    }
    let e = canny_owned(&img, w, h, &CannyParams::default()).unwrap();
    let on = |x: usize, y: usize| e[y * w + x] == 255;
    // the step lies between columns 7|8 and 21|22, rows 4|5 and 14|15: one line on each
    for y in 6..14 {
        assert_eq!(
            (7..=8).filter(|&x| on(x, y)).count(),
            1,
            "left side row {y}"
        );
        assert_eq!(
            (21..=22).filter(|&x| on(x, y)).count(),
            1,
            "right side row {y}"
        );
    }
    for x in 9..21 {
        assert_eq!((4..=5).filter(|&y| on(x, y)).count(), 1, "top side col {x}");
    }
    assert!(!on(0, 0) && !on(15, 10));
}

#[test]
fn bad_input_is_an_error() {
    let img = vec![0u8; 12];
    let mut out = vec![0u8; 12];
    let mut sc = CannyScratch::default();
    let ok = CannyParams::default();
    assert!(canny(&img, 4, 3, &ok, &mut sc, &mut out).is_ok());
    assert!(matches!(
        canny(&img[..11], 4, 3, &ok, &mut sc, &mut out),
        Err(CannyError::InputSize { got: 11, need: 12 })
    ));
    assert!(matches!(
        canny(&[&img[..], &[0]].concat(), 4, 3, &ok, &mut sc, &mut out),
        Err(CannyError::InputSize { got: 13, need: 12 })
    ));
    assert!(matches!(
        canny_owned(&img, 1 << 40, 1 << 40, &ok),
        Err(CannyError::TooLarge { .. })
    ));
    assert!(matches!(
        canny_owned(&img, 1 << 20, 1 << 20, &ok),
        Err(CannyError::InputSize { .. })
    ));
    assert!(matches!(
        canny_owned(&img, 0, 12, &ok),
        Err(CannyError::InputSize { .. })
    ));
    assert!(matches!(
        canny_owned(&[], 0, 12, &ok),
        Err(CannyError::Empty { .. })
    ));
    assert!(matches!(
        canny(&img, 4, 3, &ok, &mut sc, &mut out[..11]),
        Err(CannyError::OutputSize { .. })
    ));
    assert!(matches!(
        canny_strided(&img, 3, 3, 4, &ok, &mut sc, &mut out),
        Err(CannyError::OutputSize { got: 12, need: 9 })
    ));
    assert!(matches!(
        canny(&[], 0, 3, &ok, &mut sc, &mut out[..0]),
        Err(CannyError::Empty { .. })
    ));
    assert!(matches!(
        canny(&[], 4, 0, &ok, &mut sc, &mut out[..0]),
        Err(CannyError::Empty { .. })
    ));
    assert!(matches!(
        canny(&img, usize::MAX, 2, &ok, &mut sc, &mut out),
        Err(CannyError::TooLarge { .. })
    ));
    assert!(matches!(
        canny(&img, 1 << 40, 1 << 40, &ok, &mut sc, &mut out),
        Err(CannyError::TooLarge { .. })
    ));
    assert!(matches!(
        canny_strided(&img, 4, 3, 3, &ok, &mut sc, &mut out),
        Err(CannyError::Stride { .. })
    ));
    // stride 5: needs 2 * 5 + 4 = 14 bytes
    assert!(matches!(
        canny_strided(&img, 4, 3, 5, &ok, &mut sc, &mut out),
        Err(CannyError::InputSize { got: 12, need: 14 })
    ));
    let bad = |low: f32, high: f32| CannyParams {
        low,
        high,
        l2_gradient: true,
    };
    for p in [
        bad(100.0, 50.0),
        bad(f32::NAN, 50.0),
        bad(10.0, f32::NAN),
        bad(10.0, f32::INFINITY),
        bad(f32::NEG_INFINITY, 10.0),
    ] {
        let r = canny(&img, 4, 3, &p, &mut sc, &mut out);
        assert!(
            matches!(
                r,
                Err(CannyError::LowAboveHigh { .. } | CannyError::NonFinite { .. })
            ),
            "{p:?}: {r:?}"
        );
    }
    // the scratch still works after the refusals
    let disc = disc(20, 20, 6.0, 200.0, 0.0);
    let mut out = vec![0u8; 400];
    canny(&disc, 20, 20, &ok, &mut sc, &mut out).unwrap();
    assert_eq!(out, reference(&disc, 20, 20, &ok));
}

/// Precision and recall of `ours` against `theirs` (255 = edge), ignoring a `margin` px frame.
fn f_measure(ours: &[u8], theirs: &[u8], w: usize, h: usize, margin: usize) -> f64 {
    let (mut tp, mut n_ours, mut n_theirs) = (0usize, 0usize, 0usize);
    for y in margin..h - margin {
        for x in margin..w - margin {
            let (a, b) = (ours[y * w + x] != 0, theirs[y * w + x] != 0);
            tp += usize::from(a && b);
            n_ours += usize::from(a);
            n_theirs += usize::from(b);
        }
    }
    2.0 * tp as f64 / (n_ours + n_theirs).max(1) as f64
}

/// imageproc blurs (σ 1.4) before its Sobel; given the same blurred image with L2 magnitudes
/// and the same thresholds, ours finds nearly the same edge pixels on a disc. (imageproc keeps
/// magnitude ties on both sides, uses `>=` thresholds and only six neighbours in its hysteresis,
/// so the maps are not identical.)
#[test]
fn agrees_with_imageproc_on_a_blurred_disc() {
    let (w, h) = (64, 56);
    let img = image::GrayImage::from_raw(w, h, disc(64, 56, 19.0, 210.0, 40.0)).unwrap();
    let theirs = imageproc::edges::canny(&img, 40.0, 100.0);
    let blurred = imageproc::filter::gaussian_blur_f32(&img, 1.4);
    let p = CannyParams {
        low: 40.0,
        high: 100.0,
        l2_gradient: true,
    };
    let ours = canny_owned(blurred.as_raw(), w as usize, h as usize, &p).unwrap();
    let n_edges = ours.iter().filter(|&&v| v != 0).count();
    // a ring of circumference 2π·19 ≈ 119
    assert!((100..=160).contains(&n_edges), "{n_edges} edge pixels");
    let f = f_measure(&ours, theirs.as_raw(), w as usize, h as usize, 1);
    assert!(f > 0.9, "F-measure against imageproc {f:.3}");
}

/// A Middlebury left image (crop of 160x120 from the centre), when the data set is present:
/// the reference and ours agree there too.
#[test]
fn matches_reference_on_a_real_image() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../../shared/data/stereo/middlebury2014_Q/Adirondack/im0.png");
    let Ok(img) = image::open(&root) else {
        println!("skipping: no image at {}", root.display());
        return;
    };
    let g = img.to_luma8();
    let (fw, fh) = (g.width() as usize, g.height() as usize);
    let (w, h) = (160.min(fw), 120.min(fh));
    let (x0, y0) = ((fw - w) / 2, (fh - h) / 2);
    let crop: Vec<u8> = (0..h)
        .flat_map(|y| {
            g.as_raw()[(y0 + y) * fw + x0..(y0 + y) * fw + x0 + w]
                .iter()
                .copied()
        })
        .collect();
    check("Adirondack crop", &crop, w, h);
}
