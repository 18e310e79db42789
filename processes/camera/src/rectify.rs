//! Rectification maps and bilinear remap.
//!
//! [`undistort_rectify_map`] is OpenCV's `initUndistortRectifyMap(K, D, R, P, size, CV_32FC1)`
//! (the formula and order of operations of its scalar loop, in f64, stored f32; OpenCV's SIMD
//! loop differs by fused multiply-adds, ~1e-13 px, so the f32 maps agree to the last bit
//! almost everywhere): for each rectified pixel the distorted source position. [`RectifyMap`]
//! turns such a map, once at start-up, into what
//! `cv2.remap(src, mapx, mapy, INTER_LINEAR, BORDER_CONSTANT, 0)` needs per output pixel: the
//! source offset of the 2x2 neighbourhood and its four weights in OpenCV's fixed point
//! (`INTER_REMAP_COEF_BITS` = 15: weights summing to 32768, result `(Σ p·w + 2^14) >> 15`).
//! Per frame [`RectifyMap::remap`] is then only loads, four multiply-adds per channel and a
//! rounding shift: the constant border is folded into the weights at build time (see
//! [`RectifyMap`]). rgb8 on x86_64 uses `pmaddwd` (AVX2 where the CPU has it, else SSE2),
//! bit-identical to the scalar loop, which the other channel counts and architectures use.
//!
//! Why fixed point at all when OpenCV ≥ 4.11 interpolates float maps in f32: the 8-bit sum of
//! four 16-bit products is exact integer arithmetic, a quarter of the per-frame work of four
//! int-to-float conversions and three f32 lerps, and with weights rounded from the exact
//! positions it lands on the same integer as the f32 lerp except within ~1e-4 of a tie.
//!
//! Two weight sets ([`Weights`]), because OpenCV has two bilinear remaps for 8-bit images:
//! - [`Weights::InterTab`] (the default): OpenCV's classic fixed-point remap, used for
//!   `CV_16SC2` maps (`cv2.convertMaps`, OpenCV's fastest path) and, before 4.11, for float
//!   maps too: the position is quantised to 1/32 pixel (`INTER_BITS` = 5) and the weights
//!   come from the same 32x32 table as OpenCV's `initInterTab2D`, so the output is
//!   bit-identical to that path (and within 0.13–0.23 grey levels mean absolute difference of
//!   the float path on the fixtures, `tests/rectify.rs`).
//! - [`Weights::PerPixel`]: OpenCV ≥ 4.11 (and 5.x; checked against 5.1) interpolates float
//!   maps (`CV_32FC1`) in f32 from the exact fractional position, without the 1/32
//!   quantisation. The weights here are that position's, rounded to 2^-15, which reproduces
//!   its output up to rare ±1 where the f32 result is within ~1e-4 of a half level (measured
//!   on the fixtures: mean absolute difference ~1e-4, see `tests/rectify.rs`).
//!
//! Why InterTab is the default: its weights are one of 1024 table entries, so a tap is 4
//! bytes (an offset delta and a table index, see [`RectifyMap`]) instead of PerPixel's 12,
//! and a frame streams 2.4 MB of taps for both 640x480 eyes instead of 7.4 MB. Hot in cache
//! the two run alike (rgb8 both eyes ~1.2–1.3 ms, `benches/rectify.rs`), but the camera
//! process rectifies once per frame with cold caches, where that stream is what costs:
//! `benches/capture.rs` measures ~1.9 ms cold for InterTab against ~3.4 ms for PerPixel
//! (2-core VM, ~5 GB/s memcpy). Both are well within 0.5 grey levels of either OpenCV path;
//! PerPixel stays available ([`RectifyMap::with_weights`]) where the closest match to
//! OpenCV ≥ 4.11's float maps matters more than the time.
//!
//! A map can also rectify part of an image: [`RectifyMap::remap_rows`] makes a band of output
//! rows from only the camera rows it reads ([`RectifyMap::src_rows`]: the top of the image,
//! so a band can run while the rows below it are still being decoded), and
//! [`RectifyMap::in_frame`] reads the camera image as a column window of a wider frame (one
//! eye of a side-by-side frame, without copying it out); both give the same bytes as
//! [`RectifyMap::remap`] of the whole image.
//!
//! ```no_run
//! use camera::calib::StereoRig;
//! use camera::rectify::RectifyMap;
//! use std::path::Path;
//!
//! let rig = StereoRig::from_ros_files(Path::new("calib/left.yaml"), Path::new("calib/right.yaml"))?;
//! rig.validate(640, 480)?;
//! // once at start-up
//! let maps = [&rig.left, &rig.right].map(|eye| RectifyMap::new(eye, 640, 480, 640, 480));
//! let calibration = rig.rectified(); // published with each pair
//! // per frame: rgb8 in, rgb8 out
//! let (left_in, right_in) = (vec![0u8; 640 * 480 * 3], vec![0u8; 640 * 480 * 3]);
//! let (mut left_out, mut right_out) = (vec![0u8; 640 * 480 * 3], vec![0u8; 640 * 480 * 3]);
//! maps[0].remap(&left_in, 3, &mut left_out);
//! maps[1].remap(&right_in, 3, &mut right_out);
//! # let _ = calibration;
//! # Ok::<(), camera::calib::CalibrationError>(())
//! ```

use crate::calib::EyeCalibration;

/// OpenCV's `INTER_BITS`: sub-pixel positions in 1/32 pixel for [`Weights::InterTab`].
pub const INTER_BITS: u32 = 5;
/// OpenCV's `INTER_REMAP_COEF_BITS`: the weights are fixed point with 15 fractional bits.
pub const INTER_REMAP_COEF_BITS: u32 = 15;
const TAB: i64 = 1 << INTER_BITS;
const ONE: u32 = 1 << INTER_REMAP_COEF_BITS;

/// `initUndistortRectifyMap(K, D, R, P, (out_width, out_height), CV_32FC1)`: for each output
/// pixel (row-major) the source `(x, y)` in the distorted image.
///
/// As OpenCV: the inverse of `P[:, 0..3] · R` takes the rectified pixel to a ray, then the
/// distortion `k1 k2 p1 p2 k3 k4 k5 k6` (missing ones 0) and K's `fx fy cx cy` (its skew is
/// ignored, as OpenCV does) give the source pixel; all in f64, the result stored as f32. A
/// singular `P[:, 0..3] · R` gives NaN maps (which [`RectifyMap`] treats as outside).
pub fn undistort_rectify_map(
    eye: &EyeCalibration,
    out_width: u32,
    out_height: u32,
) -> (Vec<f32>, Vec<f32>) {
    let (w, h) = (out_width as usize, out_height as usize);
    let mut mx = Vec::with_capacity(w * h);
    let mut my = Vec::with_capacity(w * h);
    let mut ar = [[0.0f64; 3]; 3];
    for (i, row) in ar.iter_mut().enumerate() {
        for (j, v) in row.iter_mut().enumerate() {
            *v = (0..3).map(|c| eye.p[i][c] * eye.r[c][j]).sum();
        }
    }
    let ir = inverse3(&ar).unwrap_or([f64::NAN; 9]);
    let d = |i: usize| eye.distortion.get(i).copied().unwrap_or(0.0);
    let (k1, k2, p1, p2, k3, k4, k5, k6) = (d(0), d(1), d(2), d(3), d(4), d(5), d(6), d(7));
    let (fx, fy, u0, v0) = (eye.k[0][0], eye.k[1][1], eye.k[0][2], eye.k[1][2]);
    for i in 0..h {
        let fi = i as f64;
        let (mut x_, mut y_, mut w_) = (fi * ir[1] + ir[2], fi * ir[4] + ir[5], fi * ir[7] + ir[8]);
        for _ in 0..w {
            let ww = 1.0 / w_;
            let (x, y) = (x_ * ww, y_ * ww);
            let (x2, y2) = (x * x, y * y);
            let r2 = x2 + y2;
            let xy2 = 2.0 * x * y;
            let kr =
                (1.0 + ((k3 * r2 + k2) * r2 + k1) * r2) / (1.0 + ((k6 * r2 + k5) * r2 + k4) * r2);
            let xd = x * kr + p1 * xy2 + p2 * (r2 + 2.0 * x2);
            let yd = y * kr + p1 * (r2 + 2.0 * y2) + p2 * xy2;
            mx.push((fx * xd + u0) as f32);
            my.push((fy * yd + v0) as f32);
            x_ += ir[0];
            y_ += ir[3];
            w_ += ir[6];
        }
    }
    (mx, my)
}

/// Row-major inverse of a 3x3 matrix (adjugate / determinant), `None` when singular.
fn inverse3(m: &[[f64; 3]; 3]) -> Option<[f64; 9]> {
    let c =
        |r0: usize, c0: usize, r1: usize, c1: usize| m[r0][c0] * m[r1][c1] - m[r0][c1] * m[r1][c0];
    let a = [
        c(1, 1, 2, 2),
        -c(0, 1, 2, 2),
        c(0, 1, 1, 2),
        -c(1, 0, 2, 2),
        c(0, 0, 2, 2),
        -c(0, 0, 1, 2),
        c(1, 0, 2, 1),
        -c(0, 0, 2, 1),
        c(0, 0, 1, 1),
    ];
    let det = m[0][0] * a[0] + m[0][1] * a[3] + m[0][2] * a[6];
    if det == 0.0 || !det.is_finite() {
        return None;
    }
    let inv = 1.0 / det;
    Some(a.map(|v| v * inv))
}

/// Which of OpenCV's bilinear remaps [`RectifyMap::remap`] reproduces (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Weights {
    /// `cv2.remap` with `CV_32FC1` maps in OpenCV ≥ 4.11: weights from the exact fractional
    /// position, rounded to 2^-15 (near-exact: rare ±1).
    PerPixel,
    /// `cv2.remap` with `CV_16SC2` maps (and float maps before OpenCV 4.11): position
    /// quantised to 1/32 pixel, weights from OpenCV's `initInterTab2D` table (exact).
    #[default]
    InterTab,
}

/// One output pixel: the source pixel index of the top-left of its 2x2 neighbourhood and the
/// weights of (x, y), (x, y+1), (x+1, y), (x+1, y+1) (column-major, the order the SSE2 kernel
/// pairs them in), each at most 32767 and summing to at most 32768.
#[derive(Debug, Clone, Copy, Default)]
#[repr(C)]
struct Tap {
    off: u32,
    w: [u16; 4],
}

/// Low bits of a compact tap: the source window's pixel offset minus the output pixel's own
/// index, signed (±2^20 pixels, ±1638 rows of 640: far more than any lens displaces).
const DELTA_BITS: u32 = 21;
/// The table entry of compact taps whose pixel is entirely outside (all weights 0); the
/// entries below it are OpenCV's 32x32 `INTER_TAB`.
const ZERO_ENTRY: u32 = (TAB * TAB) as u32;
/// Entries a compact tap's high bits can name (the unused ones are zero too, so the table
/// look-up needs no bounds check).
const ENTRIES: usize = 1 << (32 - DELTA_BITS);

/// A table entry of compact taps, in the two forms the rgb8 AVX2 kernel multiplies by: the
/// column-major weights `[w00 w10 w01 w11]` (each at most 32767) as the i16 pairs
/// `(w00 w10) x3, (w01 w11)` then `(w01 w11) x2, 0, 0` (see [`remap_rgb_compact_avx2`]).
#[derive(Debug, Clone, Copy, Default)]
#[repr(C, align(32))]
struct Entry([i16; 16]);

impl Entry {
    fn new(w: [u16; 4]) -> Entry {
        let [a, b, c, d] = w.map(|v| v.min(i16::MAX as u16) as i16);
        Entry([a, b, a, b, a, b, c, d, c, d, c, d, 0, 0, 0, 0])
    }

    /// The column-major weights.
    #[inline(always)]
    fn weights(&self) -> [u16; 4] {
        [self.0[0], self.0[1], self.0[6], self.0[7]].map(|v| v as u16)
    }
}

/// The per-pixel data of a map.
#[derive(Debug, Clone)]
enum Taps {
    /// 12 bytes per pixel: offset and the pixel's own weights (any [`Weights`]).
    Full(Vec<Tap>),
    /// 4 bytes per pixel ([`Weights::InterTab`]): `entry << DELTA_BITS | delta`, the weights
    /// being `tab[entry]`, a table of which 33 KB are ever read (it fits in L1), so a frame
    /// streams a third of the bytes of [`Taps::Full`]. Pixels whose window straddles the
    /// border (folded weights, not in the table) carry [`ZERO_ENTRY`] there and are redone
    /// from `border` afterwards.
    Compact {
        taps: Vec<u32>,
        tab: Box<[Entry; ENTRIES]>,
        border: Vec<(u32, Tap)>,
    },
}

/// The signed source-minus-output offset of a compact tap.
#[inline(always)]
fn delta(t: u32) -> isize {
    ((t << (32 - DELTA_BITS)) as i32 >> (32 - DELTA_BITS)) as isize
}

/// Where a pixel's 2x2 window lies in the source ([`fold_border`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Place {
    /// Whole window inside: the weights are the unfolded ones.
    Inside,
    /// Straddles the edge: weights moved into the clamped window.
    Folded,
    /// Entirely outside: zero weights.
    Outside,
}

/// A rectification map built once (at start-up) for one eye: per output pixel the source
/// offset and the fixed-point weights of its 2x2 neighbourhood.
///
/// The border (`BORDER_CONSTANT`, 0) costs nothing per frame: a pixel whose neighbourhood is
/// entirely outside the source gets zero weights; one that straddles the edge gets its
/// neighbourhood moved inside (the 2x2 window clamped to the image) with each inside sample's
/// weight moved along and the outside samples' weights dropped, which is OpenCV's constant
/// border (outside samples are 0). With [`Weights::PerPixel`] every pixel is then on the same
/// branch-free path; with [`Weights::InterTab`] the taps are compact (4 bytes: the offset as
/// a delta from the pixel's own index and an index into OpenCV's weight table) and the
/// straddling pixels, whose folded weights are not in the table, are redone afterwards from
/// a list (a thin band along the image's edge where the view leaves it; none on the fixture
/// rig, whose rectified view lies inside the camera image). A map that cannot be encoded so
/// (a delta beyond ±2^20 pixels, as with a source far larger than the output) keeps the
/// 12-byte taps. Every stored offset, whichever the form, is such that the whole 2x2 window
/// lies in a `src_width` x `src_height` image, which is what makes the unchecked loads in
/// [`RectifyMap::remap`] sound.
#[derive(Debug, Clone)]
pub struct RectifyMap {
    out_width: u32,
    out_height: u32,
    src_width: u32,
    src_height: u32,
    /// Pixels per row of the image the map reads: `src_width`, or more when the camera image
    /// is a column window of a wider frame ([`RectifyMap::in_frame`]).
    frame_width: u32,
    weights: Weights,
    taps: Taps,
    /// Per output row, the source rows from the top its taps read ([`RectifyMap::src_rows`]).
    src_rows: Vec<u32>,
}

impl RectifyMap {
    /// The map of `eye` ([`undistort_rectify_map`]) for `out_width` x `out_height` rectified
    /// images from `src_width` x `src_height` camera images, default [`Weights`].
    pub fn new(
        eye: &EyeCalibration,
        out_width: u32,
        out_height: u32,
        src_width: u32,
        src_height: u32,
    ) -> RectifyMap {
        Self::with_weights(
            eye,
            out_width,
            out_height,
            src_width,
            src_height,
            Weights::default(),
        )
    }

    /// [`RectifyMap::new`] with the chosen [`Weights`].
    pub fn with_weights(
        eye: &EyeCalibration,
        out_width: u32,
        out_height: u32,
        src_width: u32,
        src_height: u32,
        weights: Weights,
    ) -> RectifyMap {
        let (mx, my) = undistort_rectify_map(eye, out_width, out_height);
        Self::from_maps(
            &mx, &my, out_width, out_height, src_width, src_height, weights,
        )
    }

    /// From `CV_32FC1` maps (row-major, `out_width * out_height` each), e.g. OpenCV's own.
    /// Non-finite positions are outside (black). A source smaller than 2x2 gives black images.
    ///
    /// # Panics
    /// When a map is not `out_width * out_height` long, or the source has more than 2^32
    /// pixels.
    pub fn from_maps(
        mapx: &[f32],
        mapy: &[f32],
        out_width: u32,
        out_height: u32,
        src_width: u32,
        src_height: u32,
        weights: Weights,
    ) -> RectifyMap {
        let n = out_width as usize * out_height as usize;
        assert_eq!(mapx.len(), n, "mapx length");
        assert_eq!(mapy.len(), n, "mapy length");
        assert!(
            u64::from(src_width) * u64::from(src_height) <= u64::from(u32::MAX),
            "source {src_width}x{src_height} too large"
        );
        let tab = inter_tab();
        let (sw, sh) = (src_width as i64, src_height as i64);
        // per pixel: the folded tap, where it lies, its INTER_TAB entry (InterTab only)
        let built: Vec<(Tap, Place, u32)> = mapx
            .iter()
            .zip(mapy)
            .map(|(&sx, &sy)| {
                if !(sx.is_finite() && sy.is_finite()) || sw < 2 || sh < 2 {
                    return (Tap::default(), Place::Outside, ZERO_ENTRY);
                }
                let (ix, iy, w, entry) = match weights {
                    Weights::PerPixel => {
                        let (fx, fy) = (floor_f32(sx), floor_f32(sy));
                        // exact in f32, as OpenCV's `sx -= ix`
                        let (a, b) = ((sx - fx) as f64, (sy - fy) as f64);
                        (fx as i64, fy as i64, per_pixel_weights(a, b), ZERO_ENTRY)
                    }
                    Weights::InterTab => {
                        // OpenCV: X = cvRound(sx * INTER_TAB_SIZE) (f32 product, exact; ties
                        // to even), cell X >> INTER_BITS, table index from the low bits
                        let qx = (round_even_f32(sx * TAB as f32) as f64).clamp(-2e9, 2e9) as i64;
                        let qy = (round_even_f32(sy * TAB as f32) as f64).clamp(-2e9, 2e9) as i64;
                        let idx = ((qy & (TAB - 1)) * TAB + (qx & (TAB - 1))) as usize;
                        (qx >> INTER_BITS, qy >> INTER_BITS, tab[idx], idx as u32)
                    }
                };
                let (t, place) = fold_border(ix, iy, w, sw, sh);
                (t, place, entry)
            })
            .collect();
        let compact = match weights {
            Weights::InterTab if sw >= 2 && sh >= 2 => compact(&built, &tab, sw, sh),
            _ => None,
        };
        let taps = compact.unwrap_or_else(|| Taps::Full(built.iter().map(|b| b.0).collect()));
        RectifyMap {
            out_width,
            out_height,
            src_width,
            src_height,
            frame_width: src_width,
            weights,
            // a source smaller than 2x2 is never read (see `remap_rows`)
            src_rows: if sw < 2 || sh < 2 {
                vec![0; out_height as usize]
            } else {
                rows_read(&taps, out_width as usize, src_width as usize)
            },
            taps,
        }
    }

    /// Rectified image width.
    pub fn out_width(&self) -> u32 {
        self.out_width
    }

    /// Rectified image height.
    pub fn out_height(&self) -> u32 {
        self.out_height
    }

    /// Camera image width the map reads.
    pub fn src_width(&self) -> u32 {
        self.src_width
    }

    /// Camera image height the map reads.
    pub fn src_height(&self) -> u32 {
        self.src_height
    }

    /// Pixels per row of the image [`RectifyMap::remap`] reads: [`RectifyMap::src_width`]
    /// unless the map is [`RectifyMap::in_frame`].
    pub fn frame_width(&self) -> u32 {
        self.frame_width
    }

    /// The same map reading its camera image as columns `x0 .. x0 + src_width` of a frame
    /// `frame_width` pixels wide (one eye of a side-by-side frame, rectified where it was
    /// decoded rather than from a copy): the same output, the border still the eye's own.
    /// `None` when the offsets no longer fit (compact deltas beyond ±2^20 pixels, or a frame
    /// over 2^32 pixels).
    ///
    /// # Panics
    /// When the window is not inside the frame.
    pub fn in_frame(&self, frame_width: u32, x0: u32) -> Option<RectifyMap> {
        assert!(
            u64::from(x0) + u64::from(self.src_width) <= u64::from(frame_width),
            "columns {x0}..+{} outside a frame {frame_width} wide",
            self.src_width
        );
        if u64::from(frame_width) * u64::from(self.src_height) > u64::from(u32::MAX) {
            return None;
        }
        let (sw, fw, x0) = (
            self.frame_width.max(1) as usize,
            frame_width as usize,
            x0 as usize,
        );
        // a window offset in this map's image to the same pixel in the frame
        let moved = |off: usize| off / sw * fw + x0 + off % sw;
        let taps = match &self.taps {
            Taps::Full(t) => Taps::Full(
                t.iter()
                    .map(|t| Tap {
                        off: moved(t.off as usize) as u32,
                        w: t.w,
                    })
                    .collect(),
            ),
            Taps::Compact { taps, tab, border } => {
                let range = -(1isize << (DELTA_BITS - 1))..(1isize << (DELTA_BITS - 1));
                let mask = (1u32 << DELTA_BITS) - 1;
                let taps = taps
                    .iter()
                    .enumerate()
                    .map(|(i, &t)| {
                        let d = moved(i.wrapping_add_signed(delta(t))) as isize - i as isize;
                        range
                            .contains(&d)
                            .then_some((t & !mask) | (d as u32 & mask))
                    })
                    .collect::<Option<Vec<u32>>>()?;
                let border = border
                    .iter()
                    .map(|&(i, t)| {
                        let off = moved(t.off as usize) as u32;
                        (i, Tap { off, w: t.w })
                    })
                    .collect();
                Taps::Compact {
                    taps,
                    tab: tab.clone(),
                    border,
                }
            }
        };
        let small = self.src_width < 2 || self.src_height < 2;
        Some(RectifyMap {
            frame_width,
            src_rows: if small {
                self.src_rows.clone()
            } else {
                rows_read(&taps, self.out_width as usize, fw)
            },
            taps,
            ..*self
        })
    }

    /// The weight set the map was built with.
    pub fn weights(&self) -> Weights {
        self.weights
    }

    /// Whether the map has the compact 4-byte taps (a [`Weights::InterTab`] map whose offsets
    /// fit, see [`RectifyMap`]) rather than the 12-byte ones.
    pub fn is_compact(&self) -> bool {
        matches!(self.taps, Taps::Compact { .. })
    }

    /// Pixels redone after the main loop (compact maps: those straddling the border).
    pub fn border_pixels(&self) -> usize {
        match &self.taps {
            Taps::Full(_) => 0,
            Taps::Compact { border, .. } => border.len(),
        }
    }

    /// Rectifies one image: `src` is `frame_width * src_height * channels` bytes (channels
    /// interleaved, rows packed; [`RectifyMap::frame_width`] is `src_width` unless the map is
    /// [`RectifyMap::in_frame`]), `dst` `out_width * out_height * channels`. Any channel count
    /// from 1 to 4 (rgb8 = 3, mono8 = 1); each output sample is
    /// `(p00·w0 + p01·w1 + p10·w2 + p11·w3 + 2^14) >> 15`, OpenCV's fixed-point form.
    ///
    /// # Panics
    /// When `channels` is not 1..=4 or a buffer has the wrong length (checked once per call;
    /// the loop itself then reads without bounds checks).
    pub fn remap(&self, src: &[u8], channels: usize, dst: &mut [u8]) {
        assert!(
            (1..=4).contains(&channels),
            "channels {channels}: expected 1 to 4"
        );
        let src_len = self.frame_width as usize * self.src_height as usize * channels;
        assert_eq!(
            src.len(),
            src_len,
            "src length for {}x{}x{channels}",
            self.frame_width,
            self.src_height
        );
        self.remap_rows(src, channels, 0..self.out_height as usize, dst);
    }

    /// Source rows, from the top, that rectifying output rows `rows` reads: those rows can be
    /// rectified as soon as that many rows of the camera image are decoded.
    pub fn src_rows(&self, rows: std::ops::Range<usize>) -> usize {
        self.src_rows[rows].iter().max().map_or(0, |&r| r as usize)
    }

    /// [`RectifyMap::remap`] of output rows `rows` only, into `dst` (those rows'
    /// `rows.len() * out_width * channels` bytes), from a source of which only the top rows
    /// need to be there: `src` holds at least [`RectifyMap::src_rows`] whole rows (and at
    /// most the whole image). The same bytes as the rows of a whole-image remap.
    ///
    /// # Panics
    /// When `channels` is not 1..=4, `rows` is not within the image, `src` is not whole rows
    /// or too few of them, or `dst` has the wrong length.
    pub fn remap_rows(
        &self,
        src: &[u8],
        channels: usize,
        rows: std::ops::Range<usize>,
        dst: &mut [u8],
    ) {
        assert!(
            (1..=4).contains(&channels),
            "channels {channels}: expected 1 to 4"
        );
        let (ow, oh) = (self.out_width as usize, self.out_height as usize);
        assert!(
            rows.start <= rows.end && rows.end <= oh,
            "rows {rows:?} of {oh}"
        );
        let stride = self.frame_width as usize * channels;
        let src_len = stride * self.src_height as usize;
        let need = self.src_rows(rows.clone()) * stride;
        assert!(
            src.len() <= src_len && src.len() >= need && src.len().is_multiple_of(stride.max(1)),
            "src of {} bytes for rows {rows:?}: expected whole rows of {stride}, at least {need} bytes and at most {src_len}",
            src.len()
        );
        let n = rows.len() * ow;
        assert_eq!(
            dst.len(),
            n * channels,
            "dst length for {} rows of {ow}x{channels}",
            rows.len()
        );
        if self.src_width < 2 || self.src_height < 2 {
            // no 2x2 window fits: every tap is zero-weight (black), and the loop's loads
            // would not be in bounds
            dst.fill(0);
            return;
        }
        // the pixel index of the first output pixel
        let base = rows.start * ow;
        let pixels = base..base + n;
        match &self.taps {
            Taps::Full(taps) => {
                let it = taps[pixels].iter().map(|t| (t.off as usize, t.w));
                // SAFETY: `from_maps` stores only window offsets (see `fold_border`) of an
                // image `frame_width` pixels wide (`in_frame` moves them into the wider frame,
                // staying windows), those of these rows lie in their `src_rows`, and `src` is
                // whole rows of that width, at least that many (asserted above).
                unsafe { remap_any(it, src, channels, stride, dst) }
            }
            Taps::Compact { taps, tab, border } => {
                let taps = &taps[pixels.clone()];
                #[cfg(target_arch = "x86_64")]
                let simd = channels == 3 && std::arch::is_x86_feature_detected!("avx2");
                #[cfg(not(target_arch = "x86_64"))]
                let simd = false;
                if simd {
                    #[cfg(target_arch = "x86_64")]
                    // SAFETY: the CPU has AVX2 (detected just above), all it asks for.
                    unsafe {
                        remap_rgb_compact_avx2(taps, base, tab, src, stride, dst)
                    }
                } else {
                    let it = taps.iter().enumerate().map(|(i, &t)| {
                        // `tab` has an entry for every value of the high bits
                        let e = &tab[(t >> DELTA_BITS) as usize];
                        ((base + i).wrapping_add_signed(delta(t)), e.weights())
                    });
                    // SAFETY: `compact` (and `in_frame`) store only taps whose i + delta is a
                    // window offset of an image `frame_width` pixels wide, those of these rows
                    // lie in their `src_rows`, and `src` is whole rows of that width, at least
                    // that many (asserted above).
                    unsafe { remap_any(it, src, channels, stride, dst) }
                }
                // `border` is in pixel order
                let from = border.partition_point(|&(i, _)| (i as usize) < pixels.start);
                let to = border.partition_point(|&(i, _)| (i as usize) < pixels.end);
                for &(i, t) in &border[from..to] {
                    let d = &mut dst[(i as usize - base) * channels..][..channels];
                    scalar_pixel(t.off as usize * channels, t.w, src, stride, channels, d);
                }
            }
        }
    }
}

/// Per output row of `taps` (`out_width` pixels a row, from a source `src_width` pixels
/// wide), the number of source rows from the top that its 2x2 windows reach into: one more
/// than the lowest window's bottom row. Every stored offset counts, zero-weight ones too,
/// since the kernels load them.
fn rows_read(taps: &Taps, out_width: usize, src_width: usize) -> Vec<u32> {
    let bottom = |off: usize| (off / src_width.max(1) + 2) as u32;
    let rows = |offs: &mut dyn Iterator<Item = usize>| -> Vec<u32> {
        let offs: Vec<u32> = offs.map(bottom).collect();
        offs.chunks(out_width.max(1))
            .map(|r| r.iter().copied().max().unwrap_or(0))
            .collect()
    };
    match taps {
        Taps::Full(t) => rows(&mut t.iter().map(|t| t.off as usize)),
        Taps::Compact { taps, border, .. } => {
            let mut need = rows(
                &mut taps
                    .iter()
                    .enumerate()
                    .map(|(i, &t)| i.wrapping_add_signed(delta(t))),
            );
            for &(i, t) in border {
                let r = &mut need[i as usize / out_width.max(1)];
                *r = (*r).max(bottom(t.off as usize));
            }
            need
        }
    }
}

/// The compact form of `built` (see [`Taps::Compact`]), `None` when a delta does not fit or
/// the pixel indices do not fit in u32. The source is at least 2x2.
fn compact(built: &[(Tap, Place, u32)], tab: &[[u16; 4]], sw: i64, sh: i64) -> Option<Taps> {
    if built.len() > u32::MAX as usize {
        return None; // `border` keeps pixel indices in u32
    }
    let last = (sh - 2) * sw + (sw - 2); // the largest window offset
    let range = -(1i64 << (DELTA_BITS - 1))..(1i64 << (DELTA_BITS - 1));
    let mut taps = Vec::with_capacity(built.len());
    let mut border = Vec::new();
    for (i, &(t, place, entry)) in built.iter().enumerate() {
        let i = i as i64;
        let (off, entry) = match place {
            Place::Inside => (i64::from(t.off), entry),
            Place::Folded => {
                border.push((i as u32, t));
                (i64::from(t.off), ZERO_ENTRY)
            }
            // any window offset will do (zero weights): the one nearest the pixel's index,
            // so the delta stays small
            Place::Outside => {
                let c = i.min(last);
                (if c % sw == sw - 1 { c - 1 } else { c }, ZERO_ENTRY)
            }
        };
        let d = off - i;
        if !range.contains(&d) {
            return None;
        }
        taps.push((entry << DELTA_BITS) | (d as u32 & ((1 << DELTA_BITS) - 1)));
    }
    let mut full = Box::new([Entry::default(); ENTRIES]);
    for (e, w) in full.iter_mut().zip(tab) {
        // column-major and at most 32767, as `fold_border` stores an inside window's weights
        *e = Entry::new([w[0], w[2], w[1], w[3]]);
    }
    Some(Taps::Compact {
        taps,
        tab: full,
        border,
    })
}

/// The kernel for `channels`.
///
/// # Safety
/// `src` is whole rows of an image `width >= 2` pixels wide, `stride = width * channels`,
/// and every offset `taps` yields is a window offset `y * width + x` with x <= width - 2
/// whose rows y and y + 1 are in `src`; `taps` yields one tap per output pixel of `dst`.
unsafe fn remap_any<I>(taps: I, src: &[u8], channels: usize, stride: usize, dst: &mut [u8])
where
    I: Iterator<Item = (usize, [u16; 4])>,
{
    // SAFETY: the caller's precondition is each kernel's.
    unsafe {
        match channels {
            1 => remap_cn::<1, I>(taps, src, stride, dst),
            2 => remap_cn::<2, I>(taps, src, stride, dst),
            3 => remap_rgb(taps, src, stride, dst),
            _ => remap_cn::<4, I>(taps, src, stride, dst),
        }
    }
}

/// The hot loop for any channel count.
///
/// # Safety
/// As [`remap_any`] with `channels = CN`.
#[inline(never)]
unsafe fn remap_cn<const CN: usize, I>(taps: I, src: &[u8], stride: usize, dst: &mut [u8])
where
    I: Iterator<Item = (usize, [u16; 4])>,
{
    for ((off, w), d) in taps.zip(dst.chunks_exact_mut(CN)) {
        let o = off * CN;
        // column-major: (x, y), (x, y+1), (x+1, y), (x+1, y+1)
        let [w0, w2, w1, w3] = w.map(u32::from);
        // The precondition (off = y * width + x, x <= width - 2, rows y and y + 1 in src)
        // bounds the largest index read, o + stride + 2 * CN - 1 =
        // ((y + 1) * width + x + 1) * CN + CN - 1, by (y + 2) * width * CN - 1 < src.len().
        debug_assert!(o + stride + 2 * CN <= src.len());
        for (c, out) in d.iter_mut().enumerate() {
            // SAFETY: o + c, o + CN + c, o + stride + c and o + stride + CN + c are all at most
            // o + stride + 2 * CN - 1 < src.len() (see above).
            let (p00, p01, p10, p11) = unsafe {
                (
                    *src.get_unchecked(o + c),
                    *src.get_unchecked(o + CN + c),
                    *src.get_unchecked(o + stride + c),
                    *src.get_unchecked(o + stride + CN + c),
                )
            };
            let acc = u32::from(p00) * w0
                + u32::from(p01) * w1
                + u32::from(p10) * w2
                + u32::from(p11) * w3
                + (ONE >> 1);
            // weights sum to at most 2^15, so acc >> 15 <= 255
            *out = (acc >> INTER_REMAP_COEF_BITS) as u8;
        }
    }
}

/// [`remap_cn`] for 3 channels. On x86_64 each pixel is one SSE2 `pmaddwd` per column of its
/// 2x2 window (SSE2 is baseline on x86_64, so no run-time detection): the column's top and
/// bottom pixel bytes interleaved and widened to 16 bits, so that each 32-bit lane of the
/// product sums `p_top * w_top + p_bottom * w_bottom` for one channel; the two columns added,
/// then the same rounding shift as the scalar loop (so bit-identical output). Taps whose
/// 8-byte loads would pass the end of the source (the last row's last windows) take the
/// scalar path, whose loads are checked. So this is sound for any taps (`unsafe` only to share
/// [`remap_any`]'s signature); a bad offset would panic in the scalar path.
#[cfg(target_arch = "x86_64")]
unsafe fn remap_rgb<I>(taps: I, src: &[u8], stride: usize, dst: &mut [u8])
where
    I: Iterator<Item = (usize, [u16; 4])>,
{
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2 (detected just above), all `remap_rgb_avx2` asks for.
        return unsafe { remap_rgb_avx2(taps, src, stride, dst) };
    }
    // SAFETY: SSE2 is part of the x86_64 baseline: every x86_64 CPU has it (and the target
    // enables it), which is all `remap_rgb_sse2`'s `#[target_feature]` asks for.
    unsafe { remap_rgb_sse2(taps, src, stride, dst) }
}

/// The weights as one little-endian u64 (lane order kept).
#[inline(always)]
fn pack(w: [u16; 4]) -> u64 {
    u64::from(w[0]) | (u64::from(w[1]) << 16) | (u64::from(w[2]) << 32) | (u64::from(w[3]) << 48)
}

/// [`remap_rgb_sse2`] two pixels at a time: each pixel's 2x2 window in one 128-bit lane of a
/// 256-bit `vpmaddwd`, the same products, sums and rounding, so bit-identical output. Pairs
/// with a tap whose 8-byte loads would pass the end of the source take the scalar path.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn remap_rgb_avx2<I>(mut taps: I, src: &[u8], stride: usize, dst: &mut [u8])
where
    I: Iterator<Item = (usize, [u16; 4])>,
{
    use std::arch::x86_64::*;
    const CN: usize = 3;
    let round = _mm256_set1_epi32((ONE >> 1) as i32);
    // Lane i of the permutes: the left (or right) column's weight pair of pixel A (low
    // 128 bits) or B (high 128 bits).
    let pick_left = _mm256_setr_epi32(0, 0, 0, 0, 2, 2, 2, 2);
    let pick_right = _mm256_setr_epi32(1, 1, 1, 1, 3, 3, 3, 3);
    let p = src.as_ptr();
    let end = src.len();
    let mut out = dst.chunks_exact_mut(2 * CN);
    for d in &mut out {
        let (Some((oa, wa)), Some((ob, wb))) = (taps.next(), taps.next()) else {
            break;
        };
        let (a, b) = (oa * CN, ob * CN);
        // the furthest read of each is 8 bytes from o + stride + CN
        if a.max(b) + stride + CN + 8 > end {
            let (da, db) = d.split_at_mut(CN);
            scalar_pixel(a, wa, src, stride, CN, da);
            scalar_pixel(b, wb, src, stride, CN, db);
            continue;
        }
        // SAFETY: a + stride + CN + 8 <= src.len() and the same for b (checked just above), so
        // every 8-byte read below, at a, a + CN, a + stride, a + stride + CN (and b's), is
        // inside `src`; `_mm_loadl_epi64` reads exactly 8 bytes, unaligned.
        let (tla, tra, bla, bra, tlb, trb, blb, brb) = unsafe {
            let l = |o: usize| _mm_loadl_epi64(p.add(o) as *const __m128i);
            (
                l(a),
                l(a + CN),
                l(a + stride),
                l(a + stride + CN),
                l(b),
                l(b + CN),
                l(b + stride),
                l(b + stride + CN),
            )
        };
        // (top, bottom) byte pairs of each column, A in the low 8 bytes and B in the high,
        // widened to i16: R R' G G' B B' . . per pixel and 128-bit lane
        let left = _mm256_cvtepu8_epi16(_mm_unpacklo_epi64(
            _mm_unpacklo_epi8(tla, bla),
            _mm_unpacklo_epi8(tlb, blb),
        ));
        let right = _mm256_cvtepu8_epi16(_mm_unpacklo_epi64(
            _mm_unpacklo_epi8(tra, bra),
            _mm_unpacklo_epi8(trb, brb),
        ));
        // [w00 w10 | w01 w11] of A then B as i32 lanes 0..3
        let w = _mm256_castsi128_si256(_mm_set_epi64x(pack(wb) as i64, pack(wa) as i64));
        let w_left = _mm256_permutevar8x32_epi32(w, pick_left);
        let w_right = _mm256_permutevar8x32_epi32(w, pick_right);
        let sum = _mm256_add_epi32(
            _mm256_madd_epi16(left, w_left),
            _mm256_madd_epi16(right, w_right),
        );
        let v = _mm256_srli_epi32::<15>(_mm256_add_epi32(sum, round));
        // per 128-bit lane: the low 4 bytes are R G B x of its pixel
        let packed = _mm256_packus_epi16(_mm256_packs_epi32(v, v), v);
        let pa = _mm256_cvtsi256_si32(packed) as u32;
        let pb = _mm_cvtsi128_si32(_mm256_extracti128_si256::<1>(packed)) as u32;
        d[..CN].copy_from_slice(&pa.to_le_bytes()[..CN]);
        d[CN..].copy_from_slice(&pb.to_le_bytes()[..CN]);
    }
    // an odd pixel count leaves one tap and one pixel
    for ((o, w), d) in taps.zip(out.into_remainder().chunks_exact_mut(CN)) {
        scalar_pixel(o * CN, w, src, stride, CN, d);
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "sse2")]
fn remap_rgb_sse2<I>(taps: I, src: &[u8], stride: usize, dst: &mut [u8])
where
    I: Iterator<Item = (usize, [u16; 4])>,
{
    use std::arch::x86_64::*;
    const CN: usize = 3;
    let zero = _mm_setzero_si128();
    let round = _mm_set1_epi32((ONE >> 1) as i32);
    let p = src.as_ptr();
    for ((off, w), d) in taps.zip(dst.chunks_exact_mut(CN)) {
        let o = off * CN;
        // the furthest read is 8 bytes from o + stride + CN
        if o + stride + CN + 8 > src.len() {
            scalar_pixel(o, w, src, stride, CN, d);
            continue;
        }
        // SAFETY: o + stride + CN + 8 <= src.len() (checked just above), so the four 8-byte
        // reads at o, o + CN, o + stride and o + stride + CN are inside `src`;
        // `_mm_loadl_epi64` reads exactly 8 bytes and has no alignment requirement.
        let (tl, tr, bl, br) = unsafe {
            (
                _mm_loadl_epi64(p.add(o) as *const __m128i),
                _mm_loadl_epi64(p.add(o + CN) as *const __m128i),
                _mm_loadl_epi64(p.add(o + stride) as *const __m128i),
                _mm_loadl_epi64(p.add(o + stride + CN) as *const __m128i),
            )
        };
        // [w00 w10 w01 w11] as i16 (weights are at most 32767): lane 0 the left column's
        // (top, bottom) pair, lane 1 the right column's
        let wv = _mm_cvtsi64_si128(pack(w) as i64);
        let w_left = _mm_shuffle_epi32::<0b00_00_00_00>(wv);
        let w_right = _mm_shuffle_epi32::<0b01_01_01_01>(wv);
        // R0 R0' G0 G0' B0 B0' . . as i16 (top, bottom of the left column), same for the right
        let left = _mm_unpacklo_epi8(_mm_unpacklo_epi8(tl, bl), zero);
        let right = _mm_unpacklo_epi8(_mm_unpacklo_epi8(tr, br), zero);
        let sum = _mm_add_epi32(_mm_madd_epi16(left, w_left), _mm_madd_epi16(right, w_right));
        let v = _mm_srli_epi32::<15>(_mm_add_epi32(sum, round));
        let px = _mm_cvtsi128_si32(_mm_packus_epi16(_mm_packs_epi32(v, v), zero)) as u32;
        d.copy_from_slice(&px.to_le_bytes()[..CN]);
    }
}

/// The rgb8 kernel of compact taps, four pixels A B C D at a time. Each pixel's window is two
/// 8-byte loads, its top and bottom rows (left pixel in bytes 0..3, right in 3..6); top and
/// bottom interleaved bytewise give per channel the (top, bottom) pairs of the left column
/// then of the right one, which widened to i16 and `vpmaddwd`ed with the entry's pairs
/// `(w00 w10) x3, (w01 w11)` and `(w01 w11) x2, 0, 0` sum to `R G B` of the left column and
/// `R` then `G B` of the right, one `palignr` aligning the latter. A and C share a 256-bit
/// register (one per 128-bit lane), B and D another. Same products, sums and rounding as
/// [`remap_cn`], so bit-identical output. Groups whose loads would pass the end of the source,
/// and the last group (its 8-byte stores would pass the end of `dst`), take the scalar path.
/// `taps` are those of the pixels from index `base` on, `dst` theirs.
/// Sound for any taps: every unchecked load is checked against `src.len()` first.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn remap_rgb_compact_avx2(
    taps: &[u32],
    base: usize,
    tab: &[Entry; ENTRIES],
    src: &[u8],
    stride: usize,
    dst: &mut [u8],
) {
    use std::arch::x86_64::*;
    const CN: usize = 3;
    let round = _mm256_set1_epi32((ONE >> 1) as i32);
    let zero = _mm256_setzero_si256();
    // per 128-bit lane after the packs: R G B _ R G B _ of its two pixels into 6 bytes
    let gather = _mm256_setr_epi8(
        0, 1, 2, 4, 5, 6, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1, 0, 1, 2, 4, 5, 6, -1, -1, -1, -1,
        -1, -1, -1, -1, -1, -1,
    );
    let p = src.as_ptr();
    // pixels ahead whose source windows are prefetched: the frame arrives with cold caches
    const AHEAD: usize = 192;
    // the largest pixel offset whose two 8-byte loads, at 3 * o and 3 * o + stride, end in
    // `src` (none when the source is too small)
    let lim = src.len().checked_sub(stride + 8).map(|r| r / CN);
    let scalar = |i: usize, t: u32, d: &mut [u8]| {
        let o = (base + i).wrapping_add_signed(delta(t));
        let w = tab[(t >> DELTA_BITS) as usize].weights();
        scalar_pixel(o.wrapping_mul(CN), w, src, stride, CN, d);
    };
    let groups = taps.len() / 4;
    for (g, t) in taps.chunks_exact(4).enumerate() {
        let i = 4 * g;
        let t = [t[0], t[1], t[2], t[3]];
        if let Some(&ta) = taps.get(i + AHEAD) {
            let o = (base + i + AHEAD)
                .wrapping_add_signed(delta(ta))
                .wrapping_mul(CN);
            // a hint, never a fault, whatever the address (computed with wrapping_add)
            _mm_prefetch::<_MM_HINT_T0>(p.wrapping_add(o) as *const i8);
            _mm_prefetch::<_MM_HINT_T0>(p.wrapping_add(o + stride) as *const i8);
        }
        let o = [0, 1, 2, 3].map(|k| (base + i + k).wrapping_add_signed(delta(t[k])));
        let fits = lim.is_some_and(|l| o.iter().all(|&o| o <= l));
        // 14 bytes written: the 12 of the group and 2 the next pixel's overwrite (so not for
        // the last group)
        let (true, Some(d)) = (fits, dst.get_mut(i * CN..i * CN + 14)) else {
            for (k, dk) in dst[i * CN..i * CN + 4 * CN]
                .chunks_exact_mut(CN)
                .enumerate()
            {
                scalar(i + k, t[k], dk);
            }
            continue;
        };
        // SAFETY: each o[k] <= lim, so 3 * o[k] + stride + 8 <= src.len(): the 8-byte reads
        // at 3 * o[k] and 3 * o[k] + stride are inside `src` (unaligned reads).
        let (top, bottom) = unsafe {
            let r = |o: usize| (p.add(o) as *const i64).read_unaligned();
            let [a, b, c, e] = o.map(|o| o * CN);
            (
                _mm256_set_epi64x(r(e), r(c), r(b), r(a)),
                _mm256_set_epi64x(r(e + stride), r(c + stride), r(b + stride), r(a + stride)),
            )
        };
        let ac = _mm256_unpacklo_epi8(top, bottom);
        let bd = _mm256_unpackhi_epi8(top, bottom);
        let e = t.map(|t| &tab[(t >> DELTA_BITS) as usize].0);
        // SAFETY: each entry is 16 i16 (32 bytes, 32-aligned): lo half at 0, hi half at 8.
        let w = |x: &[i16; 16], y: &[i16; 16], h: usize| unsafe {
            _mm256_set_m128i(
                _mm_load_si128(y.as_ptr().add(h) as *const __m128i),
                _mm_load_si128(x.as_ptr().add(h) as *const __m128i),
            )
        };
        let px = |u: __m256i, x: &[i16; 16], y: &[i16; 16]| {
            let lo = _mm256_madd_epi16(_mm256_unpacklo_epi8(u, zero), w(x, y, 0));
            let hi = _mm256_madd_epi16(_mm256_unpackhi_epi8(u, zero), w(x, y, 8));
            let sum = _mm256_add_epi32(lo, _mm256_alignr_epi8::<12>(hi, lo));
            _mm256_srli_epi32::<15>(_mm256_add_epi32(sum, round))
        };
        let v = _mm256_packs_epi32(px(ac, e[0], e[2]), px(bd, e[1], e[3]));
        let v = _mm256_shuffle_epi8(_mm256_packus_epi16(v, v), gather);
        let ab = _mm_cvtsi128_si64(_mm256_castsi256_si128(v)) as u64;
        let cd = _mm_cvtsi128_si64(_mm256_extracti128_si256::<1>(v)) as u64;
        d[..8].copy_from_slice(&ab.to_le_bytes());
        d[6..14].copy_from_slice(&cd.to_le_bytes());
    }
    let done = 4 * groups;
    for (k, (&t, d)) in taps[done..]
        .iter()
        .zip(dst[done * CN..].chunks_exact_mut(CN))
        .enumerate()
    {
        scalar(done + k, t, d);
    }
}

/// [`remap_cn`] for 3 channels (no SIMD path on this architecture).
///
/// # Safety
/// As [`remap_any`] with `channels = 3`.
#[cfg(not(target_arch = "x86_64"))]
unsafe fn remap_rgb<I>(taps: I, src: &[u8], stride: usize, dst: &mut [u8])
where
    I: Iterator<Item = (usize, [u16; 4])>,
{
    // SAFETY: the caller's precondition is remap_cn's.
    unsafe { remap_cn::<3, I>(taps, src, stride, dst) }
}

/// One pixel of `cn` channels whose window starts at byte `o`, with checked loads (the edge
/// cases of the SIMD kernel and the border pixels of compact maps).
#[inline(always)]
fn scalar_pixel(o: usize, w: [u16; 4], src: &[u8], stride: usize, cn: usize, d: &mut [u8]) {
    let [w0, w2, w1, w3] = w.map(u32::from);
    for (c, out) in d.iter_mut().enumerate() {
        let acc = u32::from(src[o + c]) * w0
            + u32::from(src[o + cn + c]) * w1
            + u32::from(src[o + stride + c]) * w2
            + u32::from(src[o + stride + cn + c]) * w3
            + (ONE >> 1);
        *out = (acc >> INTER_REMAP_COEF_BITS) as u8;
    }
}

/// `x.floor()` without the libm call baseline x86_64 makes of it (map building is per pixel).
/// Exact for every finite x: from 2^23 up every f32 is an integer already.
fn floor_f32(x: f32) -> f32 {
    if x.abs() >= 8_388_608.0 {
        return x;
    }
    let t = x as i32 as f32; // truncation toward zero, exact below 2^23
    if t > x { t - 1.0 } else { t }
}

/// `x.round_ties_even()` (OpenCV's `cvRound`) without a libm call: adding and removing
/// 1.5 * 2^23 rounds to an integer in the current (nearest-even) mode for |x| < 2^22.
fn round_even_f32(x: f32) -> f32 {
    const MAGIC: f32 = 12_582_912.0;
    if x.abs() < 4_194_304.0 {
        (x + MAGIC) - MAGIC
    } else {
        x.round_ties_even()
    }
}

/// Weights of the fractional position (a, b) in [0, 1)², rounded to 2^-15 with the largest
/// corrected so that they sum to exactly 32768 (a flat image stays flat).
fn per_pixel_weights(a: f64, b: f64) -> [u16; 4] {
    let s = f64::from(ONE);
    let f = [(1.0 - a) * (1.0 - b), a * (1.0 - b), (1.0 - a) * b, a * b];
    // v * s is in [0, 32768]: + 0.5 and truncation is `round` (without a libm call)
    let mut w = f.map(|v| (v * s + 0.5) as i32);
    fix_sum(&mut w);
    w.map(|v| v as u16)
}

fn fix_sum(w: &mut [i32; 4]) {
    let sum: i32 = w.iter().sum();
    if sum != ONE as i32 {
        let mut big = 0;
        for i in 1..4 {
            if w[i] > w[big] {
                big = i;
            }
        }
        w[big] -= sum - ONE as i32;
    }
}

/// OpenCV's `initInterTab2D(INTER_LINEAR, fixpt = true)`: for each 1/32 position (fy, fx)
/// the products of the 1-D weights `[1 - f, f]` computed in f32, times 32768, rounded
/// (`saturate_cast<short>`), and the sum corrected to 32768 at the largest weight if needed.
fn inter_tab() -> Vec<[u16; 4]> {
    let scale = 1.0f32 / TAB as f32;
    let mut tab = Vec::with_capacity((TAB * TAB) as usize);
    for i in 0..TAB {
        for j in 0..TAB {
            let fy = scale * i as f32;
            let fx = scale * j as f32;
            let vy = [1.0 - fy, fy];
            let vx = [1.0 - fx, fx];
            let mut w = [0i32; 4];
            for k1 in 0..2 {
                for k2 in 0..2 {
                    w[k1 * 2 + k2] = (vy[k1] * vx[k2] * ONE as f32).round_ties_even() as i32;
                }
            }
            fix_sum(&mut w);
            tab.push(w.map(|v| v as u16));
        }
    }
    tab
}

/// The tap of a 2x2 neighbourhood at (ix, iy) with weights `w` in a `sw` x `sh` (>= 2x2)
/// image with a constant 0 border, and where the window lies: entirely outside (OpenCV's
/// `ix < -1 || ix >= w || …`) gives zero weights; otherwise the window is clamped inside and
/// each inside sample's weight moves to its position in the clamped window (outside samples
/// contribute 0 = the border).
fn fold_border(ix: i64, iy: i64, w: [u16; 4], sw: i64, sh: i64) -> (Tap, Place) {
    if ix < -1 || ix >= sw || iy < -1 || iy >= sh {
        return (Tap::default(), Place::Outside);
    }
    let (cx, cy) = (ix.clamp(0, sw - 2), iy.clamp(0, sh - 2));
    let mut nw = [0u16; 4];
    let place = if cx == ix && cy == iy {
        nw = w;
        Place::Inside
    } else {
        for dy in 0..2 {
            for dx in 0..2 {
                let (x, y) = (ix + dx, iy + dy);
                if (0..sw).contains(&x) && (0..sh).contains(&y) {
                    nw[((y - cy) * 2 + (x - cx)) as usize] += w[(dy * 2 + dx) as usize];
                }
            }
        }
        Place::Folded
    };
    let tap = Tap {
        off: (cy * sw + cx) as u32,
        // A weight of 32768 is alone (they sum to at most 32768), and then 32767 gives the
        // same result for any 8-bit sample, (p * 32767 + 2^14) >> 15 = p, while fitting the
        // signed 16-bit lanes of the SSE2 path's `pmaddwd`.
        w: [nw[0], nw[2], nw[1], nw[3]].map(|v| v.min(i16::MAX as u16)),
    };
    (tap, place)
}
