//! Rectification against OpenCV: maps and `cv2.remap` outputs made by
//! `tests/fixtures/make_rectify_fixture.py` (a 640x480 rig, maps and images at 160x120 with K
//! and P scaled by 0.25).

use camera::calib::{EyeCalibration, StereoRig};
use camera::rectify::{RectifyMap, Weights, undistort_rectify_map};
use std::path::{Path, PathBuf};

const W: u32 = 160;
const H: u32 = 120;

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/rectify")
        .join(name)
}

fn f32s(name: &str) -> Vec<f32> {
    std::fs::read(fixture(name))
        .expect("fixture")
        .chunks_exact(4)
        .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        .collect()
}

fn png(name: &str, channels: usize) -> Vec<u8> {
    let img = image::open(fixture(name)).expect("png");
    assert_eq!((img.width(), img.height()), (W, H), "{name}");
    if channels == 3 {
        img.to_rgb8().into_raw()
    } else {
        img.to_luma8().into_raw()
    }
}

/// The fixture rig scaled to 160x120 as the Python side did (rows 0 and 1 of K and P times
/// 0.25, exact in binary).
fn small(e: &EyeCalibration) -> EyeCalibration {
    let mut e = e.clone();
    for r in 0..2 {
        for v in &mut e.k[r] {
            *v *= 0.25;
        }
        for v in &mut e.p[r] {
            *v *= 0.25;
        }
    }
    e.width = W;
    e.height = H;
    e
}

fn rig() -> StereoRig {
    StereoRig::from_opencv_files(&[fixture("stereo_opencv.yml")]).expect("rig")
}

fn eyes() -> [(&'static str, EyeCalibration); 2] {
    let r = rig();
    [("left", small(&r.left)), ("right", small(&r.right))]
}

#[test]
fn maps_match_opencv() {
    for (name, eye) in eyes() {
        let (mx, my) = undistort_rectify_map(&eye, W, H);
        let (cx, cy) = (
            f32s(&format!("{name}_mapx.f32")),
            f32s(&format!("{name}_mapy.f32")),
        );
        assert_eq!(mx.len(), cx.len());
        let mut max = 0.0f32;
        let mut same = 0;
        for i in 0..mx.len() {
            for (a, b) in [(mx[i], cx[i]), (my[i], cy[i])] {
                if a.is_finite() && b.is_finite() {
                    max = max.max((a - b).abs());
                    same += usize::from(a == b);
                } else {
                    assert_eq!(a.is_finite(), b.is_finite(), "{name} {i}");
                }
            }
        }
        println!(
            "{name}: map max |ours - OpenCV| {max:e} px, {same} of {} values identical",
            2 * mx.len()
        );
        assert!(max <= 1e-3, "{name}: {max}");
    }
}

struct Diff {
    mad: f64,
    max: u8,
    differing: usize,
}

fn diff(a: &[u8], b: &[u8]) -> Diff {
    assert_eq!(a.len(), b.len());
    let mut sum = 0u64;
    let (mut max, mut differing) = (0u8, 0);
    for (x, y) in a.iter().zip(b) {
        let d = x.abs_diff(*y);
        sum += u64::from(d);
        max = max.max(d);
        differing += usize::from(d != 0);
    }
    Diff {
        mad: sum as f64 / a.len() as f64,
        max,
        differing,
    }
}

fn check_remap(weights: Weights, tag: &str, use_cv_maps: bool) -> Vec<Diff> {
    let mut out = Vec::new();
    for (name, eye) in eyes() {
        let map = if use_cv_maps {
            RectifyMap::from_maps(
                &f32s(&format!("{name}_mapx.f32")),
                &f32s(&format!("{name}_mapy.f32")),
                W,
                H,
                W,
                H,
                weights,
            )
        } else {
            RectifyMap::with_weights(&eye, W, H, W, H, weights)
        };
        assert_eq!((map.out_width(), map.out_height()), (W, H));
        for (kind, cn) in [("rgb", 3usize), ("grey", 1)] {
            let src = png(
                &if cn == 3 {
                    format!("{name}_src.png")
                } else {
                    format!("{name}_src_grey.png")
                },
                cn,
            );
            let want = png(&format!("{name}_{tag}_{kind}.png"), cn);
            let mut dst = vec![0u8; (W * H) as usize * cn];
            map.remap(&src, cn, &mut dst);
            let d = diff(&dst, &want);
            println!(
                "{name} {kind} {weights:?} ({} maps) vs cv2.remap {tag}: MAD {:.6}, max {}, {} of {} samples differ",
                if use_cv_maps { "OpenCV" } else { "our" },
                d.mad,
                d.max,
                d.differing,
                dst.len()
            );
            out.push(d);
        }
    }
    out
}

#[test]
fn remap_matches_opencv_float_maps() {
    // OpenCV >= 4.11 interpolates CV_32FC1 maps in f32: near-exact
    for use_cv_maps in [true, false] {
        for d in check_remap(Weights::PerPixel, "remap", use_cv_maps) {
            assert!(d.mad <= 0.01, "MAD {}", d.mad);
            assert!(d.max <= 1, "max {}", d.max);
        }
    }
}

#[test]
fn remap_inter_tab_matches_opencv_16sc2() {
    // OpenCV's fixed-point path (CV_16SC2 maps from cv2.convertMaps): exact with OpenCV's maps
    for d in check_remap(Weights::InterTab, "remap16", true) {
        assert_eq!(d.differing, 0, "MAD {} max {}", d.mad, d.max);
    }
    for d in check_remap(Weights::InterTab, "remap16", false) {
        assert!(d.mad <= 0.01 && d.max <= 1, "MAD {} max {}", d.mad, d.max);
    }
    // and within 0.5 of the float path
    for d in check_remap(Weights::InterTab, "remap", true) {
        assert!(d.mad <= 0.5, "MAD {}", d.mad);
    }
}

#[test]
fn both_formats_same_rig_same_maps() {
    let ros = StereoRig::from_ros_files(&fixture("ros_left.yaml"), &fixture("ros_right.yaml"))
        .expect("ros");
    let cv = rig();
    assert_eq!(ros, cv);
    let e: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(fixture("expected.json")).expect("json"))
            .expect("json");
    let c = ros.rectified();
    assert_eq!(c.fx, e["rectified"]["fx"].as_f64().expect("fx"));
    assert_eq!(c.cy, e["rectified"]["cy"].as_f64().expect("cy"));
    assert!((c.baseline_m - e["rectified"]["baseline_m"].as_f64().expect("b")).abs() < 1e-15);
    let a = undistort_rectify_map(&small(&ros.left), W, H);
    let b = undistort_rectify_map(&small(&cv.left), W, H);
    assert_eq!(a, b);
}

#[test]
fn border_and_degenerate_inputs() {
    // identity map shifted by half the image: the left half samples outside
    let (w, h) = (8u32, 6u32);
    let src: Vec<u8> = (0..w * h).map(|i| (i * 5) as u8).collect();
    let mut mx = Vec::new();
    let mut my = Vec::new();
    for y in 0..h {
        for x in 0..w {
            mx.push(x as f32 - 4.5);
            my.push(y as f32 + 0.25);
        }
    }
    mx[0] = f32::NAN;
    my[1] = f32::INFINITY;
    mx[2] = 1e30;
    for weights in [Weights::PerPixel, Weights::InterTab] {
        let m = RectifyMap::from_maps(&mx, &my, w, h, w, h, weights);
        let mut dst = vec![7u8; (w * h) as usize];
        m.remap(&src, 1, &mut dst);
        assert_eq!(&dst[..3], &[0, 0, 0]);
        // x = 3 samples -1.5: outside; x = 4 samples -0.5: half of column 0 blended with 0
        assert_eq!(dst[3], 0);
        let (p0, p1) = (f64::from(src[0]), f64::from(src[(w) as usize]));
        let want = 0.5 * (0.75 * p0 + 0.25 * p1);
        assert!(
            (f64::from(dst[4]) - want).abs() <= 1.0,
            "{} vs {want}",
            dst[4]
        );
        // last row samples y = h - 1 + 0.25: the row below is outside
        let i = ((h - 1) * w + 6) as usize;
        let want = 0.75
            * (0.5 * f64::from(src[((h - 1) * w + 1) as usize])
                + 0.5 * f64::from(src[((h - 1) * w + 2) as usize]));
        assert!(
            (f64::from(dst[i]) - want).abs() <= 1.0,
            "{} vs {want}",
            dst[i]
        );
    }
    // a 1x1 source: black, no panic
    let m = RectifyMap::from_maps(&[0.0; 4], &[0.0; 4], 2, 2, 1, 1, Weights::PerPixel);
    let mut d = [9u8; 12];
    m.remap(&[200, 100, 50], 3, &mut d);
    assert_eq!(d, [0; 12]);
}

#[test]
#[should_panic(expected = "src length")]
fn wrong_src_size_panics() {
    let m = RectifyMap::from_maps(&[0.0; 4], &[0.0; 4], 2, 2, 2, 2, Weights::PerPixel);
    let mut d = [0u8; 4];
    m.remap(&[0u8; 3], 1, &mut d);
}

#[test]
fn map_building_on_exact_and_half_positions() {
    // integer and half-pixel positions, negative ones: the fast floor / round-to-even agree
    // with the reference (exact copies at integer positions, OpenCV's ties-to-even at 1/64)
    let (w, h) = (6u32, 4u32);
    let src: Vec<u8> = (0..w * h).map(|i| (i * 11) as u8).collect();
    let pos = [0.0f32, 1.0, 2.5, -0.5, 3.0 + 1.0 / 64.0, 4.0 - 1.0 / 64.0];
    let mx: Vec<f32> = (0..w * h).map(|i| pos[(i % w) as usize]).collect();
    let my: Vec<f32> = (0..w * h).map(|i| (i / w) as f32).collect();
    for weights in [Weights::PerPixel, Weights::InterTab] {
        let m = RectifyMap::from_maps(&mx, &my, w, h, w, h, weights);
        let mut d = vec![0u8; (w * h) as usize];
        m.remap(&src, 1, &mut d);
        for y in 0..h as usize {
            let row = &src[y * w as usize..];
            assert_eq!(d[y * w as usize], row[0], "{weights:?}");
            assert_eq!(d[y * w as usize + 1], row[1]);
            let half = (u32::from(row[2]) + u32::from(row[3])).div_ceil(2);
            assert_eq!(u32::from(d[y * w as usize + 2]), half);
        }
        // 3 + 1/64 is X = 96.5 in 1/32 pixel, which OpenCV rounds to even (96): position 3
        // exactly for InterTab
        if weights == Weights::InterTab {
            assert_eq!(d[4], src[3]);
        }
    }
}

#[test]
fn rgb_equals_three_grey_planes() {
    // the rgb kernel (SSE2 on x86_64) against the scalar one-channel kernel, plane by plane, on
    // a map that leaves the image on every side, with NaNs and random sub-pixel positions
    let (sw, sh, w, h) = (37u32, 23u32, 41u32, 29u32);
    let mut state = 12345u64;
    let mut rnd = move || {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (state >> 40) as f32 / (1u64 << 24) as f32
    };
    let src: Vec<u8> = (0..sw * sh * 3).map(|_| (rnd() * 256.0) as u8).collect();
    let mut mx = Vec::new();
    let mut my = Vec::new();
    for y in 0..h {
        for x in 0..w {
            mx.push(x as f32 * 1.05 - 3.0 + rnd());
            my.push(y as f32 * 1.1 - 2.5 + rnd());
        }
    }
    mx[7] = f32::NAN;
    for weights in [Weights::PerPixel, Weights::InterTab] {
        let m = RectifyMap::from_maps(&mx, &my, w, h, sw, sh, weights);
        let mut rgb = vec![0u8; (w * h * 3) as usize];
        m.remap(&src, 3, &mut rgb);
        for c in 0..3 {
            let plane: Vec<u8> = src.iter().skip(c).step_by(3).copied().collect();
            let mut grey = vec![0u8; (w * h) as usize];
            m.remap(&plane, 1, &mut grey);
            let got: Vec<u8> = rgb.iter().skip(c).step_by(3).copied().collect();
            assert_eq!(got, grey, "{weights:?} channel {c}");
        }
    }
}

/// A small LCG in [0, 1).
fn lcg(seed: u64) -> impl FnMut() -> f64 {
    let mut state = seed;
    move || {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (state >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// `out_w` x `out_h` maps of random positions on the 1/32 grid, from `lo` to `hi` (so some
/// windows are inside, some straddle each edge, some are outside), with NaN and infinities.
fn grid_maps(out_w: u32, out_h: u32, lo: f64, hi: [f64; 2], seed: u64) -> (Vec<f32>, Vec<f32>) {
    let mut rnd = lcg(seed);
    let n = (out_w * out_h) as usize;
    let mut q = |hi: f64| ((lo + rnd() * (hi - lo)) * 32.0).round() as f32 / 32.0;
    let (mut mx, mut my): (Vec<f32>, Vec<f32>) = (0..n).map(|_| (q(hi[0]), q(hi[1]))).unzip();
    mx[3] = f32::NAN;
    my[5] = f32::INFINITY;
    mx[8] = f32::NEG_INFINITY;
    (mx, my)
}

/// Every channel count: `a` and `b` give the same image of random samples.
fn same_output(a: &RectifyMap, b: &RectifyMap, seed: u64) {
    let mut rnd = lcg(seed);
    let (sw, sh) = (a.src_width() as usize, a.src_height() as usize);
    let n = (a.out_width() * a.out_height()) as usize;
    for cn in 1..=4 {
        let src: Vec<u8> = (0..sw * sh * cn).map(|_| (rnd() * 256.0) as u8).collect();
        let (mut da, mut db) = (vec![1u8; n * cn], vec![2u8; n * cn]);
        a.remap(&src, cn, &mut da);
        b.remap(&src, cn, &mut db);
        assert_eq!(da, db, "{cn} channel(s)");
    }
}

#[test]
fn compact_taps_agree_with_the_per_pixel_taps() {
    // On the 1/32 grid both weight sets are the exact products (multiples of 2^-10), so the
    // compact InterTab map (table weights, border list, 4-pixel rgb kernel) must give what
    // the 12-byte PerPixel map gives, sample for sample, borders and NaN included. 41x29 is
    // not a multiple of 4 pixels; the source is smaller and larger than the output.
    for (k, (sw, sh)) in [(37u32, 23u32), (64, 48), (2, 2), (3, 7)]
        .into_iter()
        .enumerate()
    {
        let (w, h) = (41, 29);
        let (mx, my) = grid_maps(w, h, -2.0, [sw as f64 + 1.0, sh as f64 + 1.0], k as u64);
        let compact = RectifyMap::from_maps(&mx, &my, w, h, sw, sh, Weights::InterTab);
        let full = RectifyMap::from_maps(&mx, &my, w, h, sw, sh, Weights::PerPixel);
        assert!(compact.is_compact() && !full.is_compact());
        assert!(
            compact.border_pixels() > 0,
            "{sw}x{sh}: no border pixel tested"
        );
        same_output(&compact, &full, 100 + k as u64);
    }
    // windows in the last rows and columns only: the SIMD loads' end-of-source fallback
    let (mx, my) = grid_maps(16, 16, 34.0, [36.0, 22.0], 9);
    let compact = RectifyMap::from_maps(&mx, &my, 16, 16, 37, 23, Weights::InterTab);
    let full = RectifyMap::from_maps(&mx, &my, 16, 16, 37, 23, Weights::PerPixel);
    same_output(&compact, &full, 9);
}

#[test]
fn compact_taps_fall_back_when_an_offset_does_not_fit() {
    // a 1100x1000 source (over 2^20 pixels): output pixel 0 reading the bottom-right corner
    // is a delta beyond ±2^20, so the map keeps 12-byte taps, and still gives the same image
    let (sw, sh) = (1100u32, 1000u32);
    let (w, h) = (8u32, 4u32);
    let (mut mx, mut my) = grid_maps(w, h, 0.0, [8.0, 4.0], 3);
    mx[0] = 1090.25;
    my[0] = 995.5;
    let far = RectifyMap::from_maps(&mx, &my, w, h, sw, sh, Weights::InterTab);
    assert!(!far.is_compact());
    let full = RectifyMap::from_maps(&mx, &my, w, h, sw, sh, Weights::PerPixel);
    same_output(&far, &full, 4);
    // the same map without that pixel fits
    mx[0] = 1.0;
    my[0] = 1.0;
    let near = RectifyMap::from_maps(&mx, &my, w, h, sw, sh, Weights::InterTab);
    assert!(near.is_compact());
    let full = RectifyMap::from_maps(&mx, &my, w, h, sw, sh, Weights::PerPixel);
    same_output(&near, &full, 5);
}

/// `a` rectified in bands of `band` rows, each from only the source rows it needs, gives the
/// whole-image remap, for every channel count.
fn bands_equal_whole(a: &RectifyMap, band: usize, seed: u64) {
    let mut rnd = lcg(seed);
    let (sw, sh) = (a.src_width() as usize, a.src_height() as usize);
    let (ow, oh) = (a.out_width() as usize, a.out_height() as usize);
    for cn in 1..=4 {
        let src: Vec<u8> = (0..sw * sh * cn).map(|_| (rnd() * 256.0) as u8).collect();
        let mut whole = vec![1u8; ow * oh * cn];
        a.remap(&src, cn, &mut whole);
        let mut banded = vec![2u8; ow * oh * cn];
        for (k, d) in banded.chunks_mut(band * ow * cn).enumerate() {
            let rows = k * band..(k * band + band).min(oh);
            let need = a.src_rows(rows.clone());
            assert!(need <= sh, "{need} rows of {sh}");
            a.remap_rows(&src[..need * sw * cn], cn, rows, d);
        }
        assert_eq!(banded, whole, "{cn} channel(s), bands of {band}");
    }
}

#[test]
fn row_bands_from_partial_sources_equal_the_whole_image() {
    // the fixture rig at full size, both weight sets, bands that do and do not divide it
    let r = rig();
    for eye in [&r.left, &r.right] {
        for weights in [Weights::InterTab, Weights::PerPixel] {
            let m = RectifyMap::with_weights(eye, 640, 480, 640, 480, weights);
            // a rectified row reads around its own row: far less than the whole image
            assert!(m.src_rows(0..16) < 240, "{}", m.src_rows(0..16));
            assert_eq!(
                m.src_rows(0..480),
                m.src_rows(464..480).max(m.src_rows(0..464))
            );
            for band in [16, 7] {
                bands_equal_whole(&m, band, band as u64);
            }
        }
    }
    // borders, NaN, outside pixels and the SIMD end-of-source fallback
    for (k, (sw, sh)) in [(37u32, 23u32), (64, 48), (3, 7)].into_iter().enumerate() {
        let (mx, my) = grid_maps(41, 29, -2.0, [sw as f64 + 1.0, sh as f64 + 1.0], k as u64);
        for weights in [Weights::InterTab, Weights::PerPixel] {
            let m = RectifyMap::from_maps(&mx, &my, 41, 29, sw, sh, weights);
            bands_equal_whole(&m, 3, k as u64);
        }
    }
}

#[test]
#[should_panic(expected = "at least")]
fn too_few_source_rows_panics() {
    let r = rig();
    let m = RectifyMap::new(&r.left, 640, 480, 640, 480);
    let need = m.src_rows(100..116);
    let src = vec![0u8; (need - 1) * 640 * 3];
    m.remap_rows(&src, 3, 100..116, &mut vec![0u8; 16 * 640 * 3]);
}

#[test]
fn maps_moved_into_a_wider_frame_read_their_window_only() {
    // each eye's window of a side-by-side frame, rectified in place, equals its copy's
    // rectification; borders stay the eye's own (random maps reach past every edge)
    let r = rig();
    let mut rnd = lcg(11);
    for weights in [Weights::InterTab, Weights::PerPixel] {
        let (mx, my) = grid_maps(41, 29, -2.0, [38.0, 24.0], 5);
        let small = RectifyMap::from_maps(&mx, &my, 41, 29, 37, 23, weights);
        let eye = RectifyMap::with_weights(&r.left, 640, 480, 640, 480, weights);
        for (m, fw, x0s) in [(&small, 80u32, [0u32, 37, 43]), (&eye, 1280, [0, 640, 320])] {
            let (sw, sh) = (m.src_width() as usize, m.src_height() as usize);
            for cn in [1, 3] {
                let frame: Vec<u8> = (0..fw as usize * sh * cn)
                    .map(|_| (rnd() * 256.0) as u8)
                    .collect();
                for x0 in x0s {
                    let moved = m.in_frame(fw, x0).expect("fits");
                    assert_eq!(moved.frame_width(), fw);
                    let window: Vec<u8> = frame
                        .chunks_exact(fw as usize * cn)
                        .flat_map(|row| &row[x0 as usize * cn..(x0 as usize + sw) * cn])
                        .copied()
                        .collect();
                    let n = (m.out_width() * m.out_height()) as usize * cn;
                    let (mut want, mut got) = (vec![1u8; n], vec![2u8; n]);
                    m.remap(&window, cn, &mut want);
                    moved.remap(&frame, cn, &mut got);
                    assert!(want == got, "{weights:?} {fw} {x0} {cn}");
                    // and in bands from the rows decoded so far
                    let oh = m.out_height() as usize;
                    let row = m.out_width() as usize * cn;
                    for (k, d) in got.chunks_mut(5 * row).enumerate() {
                        let rows = 5 * k..(5 * k + 5).min(oh);
                        let need = moved.src_rows(rows.clone()) * fw as usize * cn;
                        moved.remap_rows(&frame[..need], cn, rows, d);
                    }
                    assert!(want == got, "bands {weights:?} {fw} {x0} {cn}");
                }
            }
        }
    }
}
