//! Canny edge detector for 8-bit grey images, with the semantics of OpenCV's
//! `cv::Canny(image, low, high, apertureSize = 3, L2gradient)`.
//!
//! The perception stage runs it on the grey crop around the isolated object and classifies the
//! pixels in the 3x3 window of each edge pixel, inside a budget of a few milliseconds, so it is
//! written for speed: one pass over the rows with small ring buffers that stay in L1.
//!
//! # Algorithm
//! 1. **Gradients**: 3x3 Sobel (`gx` = right − left column, `gy` = bottom − top row, weights
//!    1 2 1) in `i16`, border replicated (OpenCV uses `BORDER_REPLICATE` inside Canny). There is
//!    **no Gaussian blur**: like OpenCV (and unlike `imageproc::edges::canny`, which blurs with
//!    σ = 1.4 first) the caller smooths the image if it wants to.
//! 2. **Magnitude**: `|gx| + |gy|` (L1, the default) or `gx² + gy²` compared with squared
//!    thresholds (L2); integers, so the result is exact.
//! 3. **Non-maximum suppression** in four sectors by the tan 22.5° rule, with OpenCV's fixed
//!    point constants: horizontal when `|gy| < tan 22.5°·|gx|` (keep if `m > left && m >= right`),
//!    vertical when `|gy| > tan 67.5°·|gx|` (`m > up && m >= down`), else the diagonal the
//!    gradient points along (strict on both sides). Magnitudes outside the image count as 0.
//!    The row kernel is branch-free so the compiler vectorises it.
//! 4. **Double threshold**: a surviving pixel is *strong* if `m > high`, *weak* if `m > low`
//!    (strict, as OpenCV).
//! 5. **Hysteresis**: weak pixels 8-connected to a strong one become edges, by an explicit stack
//!    seeded with the strong pixels (no recursion).
//!
//! Row `y` is suppressed once the magnitudes of rows `y − 1 ..= y + 1` exist, so only three
//! magnitude rows and two gradient rows are kept; the only image-sized buffer is the byte map of
//! pixel classes (with a one-pixel border, so the hysteresis needs no bounds logic).
//! The row kernels are plain loops the compiler vectorises (16-bit lanes for the Sobel, the
//! sectors and the L1 magnitudes); on x86-64 the pipeline is compiled a second time for AVX2
//! and picked at run time, which measured about 1.4x faster than the SSE2 baseline.
//!
//! Thresholds follow OpenCV exactly: floored to integers after squaring for L2 (L2 thresholds
//! first clamped to 32767). Unlike OpenCV, `low > high` is an error rather than swapped. The
//! edge maps are bit-identical to `cv2.Canny` (OpenCV 5.1) on the Middlebury frames of the
//! `canny_vs_opencv` bench. [`canny_strided`] takes a crop of a larger frame without a copy.

use thiserror::Error;

/// Thresholds and magnitude norm of [`canny`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CannyParams {
    /// Low hysteresis threshold: a non-maximum-suppressed pixel with magnitude `> low` is an edge
    /// if it is 8-connected to a strong one.
    pub low: f32,
    /// High hysteresis threshold: magnitude `> high` starts an edge.
    pub high: f32,
    /// `true`: magnitude `sqrt(gx² + gy²)`; `false`: `|gx| + |gy|` (OpenCV's default).
    pub l2_gradient: bool,
}

impl Default for CannyParams {
    /// `low = 50`, `high = 150` (Canny's recommended 1:3 ratio; a common choice for unblurred
    /// 8-bit images with the 3x3 Sobel, whose L1 magnitude reaches 2040), L1 magnitude.
    fn default() -> Self {
        CannyParams {
            low: 50.0,
            high: 150.0,
            l2_gradient: false,
        }
    }
}

/// Why [`canny`] refused its input.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum CannyError {
    /// Width or height is zero.
    #[error("image of {width}x{height} pixels: both sides must be at least 1")]
    Empty {
        /// Requested width.
        width: usize,
        /// Requested height.
        height: usize,
    },
    /// The padded pixel map would not be indexable with 32-bit indices.
    #[error("image of {width}x{height} pixels is too large")]
    TooLarge {
        /// Requested width.
        width: usize,
        /// Requested height.
        height: usize,
    },
    /// Row stride smaller than the width.
    #[error("stride {stride} is smaller than the width {width}")]
    Stride {
        /// Requested stride.
        stride: usize,
        /// Requested width.
        width: usize,
    },
    /// The grey buffer is not `width * height` bytes ([`canny`]), or too short for `height`
    /// rows of `stride` bytes, the last one `width` ([`canny_strided`]).
    #[error("grey buffer holds {got} bytes, the image needs {need}")]
    InputSize {
        /// Length of the grey buffer.
        got: usize,
        /// Bytes needed.
        need: usize,
    },
    /// The output buffer is not `width * height` bytes.
    #[error("output buffer holds {got} bytes, the image has {need} pixels")]
    OutputSize {
        /// Length of the output buffer.
        got: usize,
        /// `width * height`.
        need: usize,
    },
    /// A threshold is NaN or infinite.
    #[error("thresholds must be finite (low {low}, high {high})")]
    NonFinite {
        /// Low threshold.
        low: f32,
        /// High threshold.
        high: f32,
    },
    /// `low > high`.
    #[error("low threshold {low} is above the high threshold {high}")]
    LowAboveHigh {
        /// Low threshold.
        low: f32,
        /// High threshold.
        high: f32,
    },
}

/// Reusable buffers of [`canny`]: after the first call for a given image size no call allocates
/// (the hysteresis stack grows to the largest number of edge pixels seen).
#[derive(Debug, Default, Clone)]
pub struct CannyScratch {
    /// Vertical 1 2 1 sums of the current row, one replicated column each side.
    vsum: Vec<i16>,
    /// Vertical differences (next − previous row), one replicated column each side.
    vdiff: Vec<i16>,
    /// `gx` of two rows (ring).
    gx: Vec<i16>,
    /// `gy` of two rows (ring).
    gy: Vec<i16>,
    /// L1 magnitudes of three rows (ring), each with a zero column each side.
    mag16: Vec<i16>,
    /// Squared L2 magnitudes, the same way.
    mag32: Vec<i32>,
    /// Pixel classes ([`NONE`], [`WEAK`], [`EDGE`]) with a one-pixel border of [`NONE`].
    map: Vec<u8>,
    /// Hysteresis stack of map indices.
    stack: Vec<u32>,
}

/// Not an edge (also the map border).
const NONE: u8 = 0;
/// Survived suppression with magnitude above `low`, not (yet) connected to a strong pixel.
const WEAK: u8 = 1;
/// Edge: strong, or weak and connected to a strong pixel.
const EDGE: u8 = 2;

/// tan 22.5° in Q15, as OpenCV (`CANNY_SHIFT` 15).
const TG22: i32 = 13573;

/// Edges of an 8-bit grey image (row-major, exactly `width * height` bytes): `out[i]` = 255 on
/// an edge, 0 elsewhere (`out` is `width * height` bytes). See the [module docs](self) for the
/// algorithm; no blur is applied.
pub fn canny(
    gray: &[u8],
    width: usize,
    height: usize,
    params: &CannyParams,
    scratch: &mut CannyScratch,
    out: &mut [u8],
) -> Result<(), CannyError> {
    check_packed(gray, width, height)?;
    canny_strided(gray, width, height, width, params, scratch, out)
}

/// A packed image's buffer is exactly `width * height` bytes.
fn check_packed(gray: &[u8], width: usize, height: usize) -> Result<usize, CannyError> {
    let need = width
        .checked_mul(height)
        .ok_or(CannyError::TooLarge { width, height })?;
    if gray.len() != need {
        return Err(CannyError::InputSize {
            got: gray.len(),
            need,
        });
    }
    Ok(need)
}

/// [`canny`] of a `width x height` window whose rows start `stride` bytes apart (for instance a
/// crop of a larger frame: `&frame[y0 * frame_width + x0..]` with `stride = frame_width`), so
/// crops need no copy. `out` is `width * height` bytes, packed.
pub fn canny_strided(
    gray: &[u8],
    width: usize,
    height: usize,
    stride: usize,
    params: &CannyParams,
    scratch: &mut CannyScratch,
    out: &mut [u8],
) -> Result<(), CannyError> {
    if width == 0 || height == 0 {
        return Err(CannyError::Empty { width, height });
    }
    let too_large = CannyError::TooLarge { width, height };
    // the hysteresis stack holds 32-bit indices into the padded map
    let map_len = width
        .checked_add(2)
        .zip(height.checked_add(2))
        .and_then(|(a, b)| a.checked_mul(b))
        .filter(|&n| n <= u32::MAX as usize)
        .ok_or(too_large.clone())?;
    if stride < width {
        return Err(CannyError::Stride { stride, width });
    }
    let need = stride
        .checked_mul(height - 1)
        .and_then(|n| n.checked_add(width))
        .ok_or(too_large)?;
    if gray.len() < need {
        return Err(CannyError::InputSize {
            got: gray.len(),
            need,
        });
    }
    if out.len() != width * height {
        return Err(CannyError::OutputSize {
            got: out.len(),
            need: width * height,
        });
    }
    let (low, high) = thresholds(params)?;
    scratch.prepare(width, map_len, params.l2_gradient);
    run(
        gray,
        width,
        height,
        stride,
        low,
        high,
        params.l2_gradient,
        scratch,
        out,
    );
    Ok(())
}

/// [`canny`] into a new `width * height` buffer, with fresh scratch buffers.
pub fn canny_owned(
    gray: &[u8],
    width: usize,
    height: usize,
    params: &CannyParams,
) -> Result<Vec<u8>, CannyError> {
    // validate before allocating, so absurd sizes are an error, not an allocation failure
    let n = check_packed(gray, width, height)?;
    let mut out = vec![0u8; n];
    canny(
        gray,
        width,
        height,
        params,
        &mut CannyScratch::default(),
        &mut out,
    )?;
    Ok(out)
}

/// Integer thresholds compared with `m > t`, as OpenCV computes them (`cvFloor`, after squaring
/// the L2 ones). Clamped to `[-1, 2^24]`, which keeps every comparison with the reachable
/// magnitudes (L1 ≤ 2040, L2² ≤ 2 080 800) unchanged.
fn thresholds(p: &CannyParams) -> Result<(i32, i32), CannyError> {
    let (lo, hi) = (p.low, p.high);
    if !lo.is_finite() || !hi.is_finite() {
        return Err(CannyError::NonFinite { low: lo, high: hi });
    }
    if lo > hi {
        return Err(CannyError::LowAboveHigh { low: lo, high: hi });
    }
    let conv = |t: f32| -> i32 {
        let mut t = f64::from(t);
        if p.l2_gradient {
            t = t.min(32767.0);
            if t > 0.0 {
                t *= t;
            }
        }
        t.floor().clamp(-1.0, (1 << 24) as f64) as i32
    };
    Ok((conv(lo), conv(hi)))
}

impl CannyScratch {
    /// Sizes the buffers for rows of `w` pixels and a map of `map_len` bytes; zeroes what must
    /// start at zero (map border, magnitude padding).
    fn prepare(&mut self, w: usize, map_len: usize, l2: bool) {
        self.vsum.resize(w + 2, 0);
        self.vdiff.resize(w + 2, 0);
        self.gx.resize(2 * w, 0);
        self.gy.resize(2 * w, 0);
        if l2 {
            self.mag32.clear();
            self.mag32.resize(3 * (w + 2), 0);
        } else {
            self.mag16.clear();
            self.mag16.resize(3 * (w + 2), 0);
        }
        // Every map row but the first and the last is rewritten in full (borders included).
        self.map.resize(map_len, NONE);
        let s = w + 2;
        self.map[..s].fill(NONE);
        self.map[map_len - s..].fill(NONE);
        self.stack.clear();
    }
}

/// Gradient magnitude type: `i16` for L1 (≤ 2040), `i32` for squared L2 (≤ 2 080 800).
trait Magnitude: Copy + Default + PartialOrd {
    /// Magnitude of one gradient.
    fn of(gx: i16, gy: i16) -> Self;
    /// An integer threshold ([`thresholds`]) as this type, comparisons with every reachable
    /// magnitude unchanged.
    fn threshold(t: i32) -> Self;
}

impl Magnitude for i16 {
    #[inline(always)]
    fn of(gx: i16, gy: i16) -> i16 {
        // |gx|, |gy| ≤ 1020: no overflow
        gx.abs() + gy.abs()
    }
    fn threshold(t: i32) -> i16 {
        t.clamp(-1, i32::from(i16::MAX)) as i16
    }
}

impl Magnitude for i32 {
    #[inline(always)]
    fn of(gx: i16, gy: i16) -> i32 {
        let (x, y) = (i32::from(gx), i32::from(gy));
        x * x + y * y
    }
    fn threshold(t: i32) -> i32 {
        t
    }
}

/// The pipeline on validated input, in its AVX2 build when the CPU has AVX2 (the same code;
/// the auto-vectoriser then uses 256-bit lanes, about twice the speed of the SSE2 baseline).
#[allow(clippy::too_many_arguments)]
fn run(
    gray: &[u8],
    w: usize,
    h: usize,
    stride: usize,
    low: i32,
    high: i32,
    l2: bool,
    sc: &mut CannyScratch,
    out: &mut [u8],
) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU reports AVX2, the only feature `run_avx2` is compiled for.
        unsafe { run_avx2(gray, w, h, stride, low, high, l2, sc, out) };
        return;
    }
    run_portable(gray, w, h, stride, low, high, l2, sc, out);
}

/// [`run_portable`] compiled for AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[allow(clippy::too_many_arguments)]
fn run_avx2(
    gray: &[u8],
    w: usize,
    h: usize,
    stride: usize,
    low: i32,
    high: i32,
    l2: bool,
    sc: &mut CannyScratch,
    out: &mut [u8],
) {
    run_portable(gray, w, h, stride, low, high, l2, sc, out);
}

/// The pipeline, written for the auto-vectoriser; inlined into each instruction-set build.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn run_portable(
    gray: &[u8],
    w: usize,
    h: usize,
    stride: usize,
    low: i32,
    high: i32,
    l2: bool,
    sc: &mut CannyScratch,
    out: &mut [u8],
) {
    let CannyScratch {
        vsum,
        vdiff,
        gx,
        gy,
        mag16,
        mag32,
        map,
        stack,
    } = sc;
    let mut rows = Rows {
        gray,
        w,
        h,
        stride,
        vsum,
        vdiff,
        gx,
        gy,
        map,
        stack,
    };
    if l2 {
        rows.edges(mag32, i32::threshold(low), i32::threshold(high));
    } else {
        rows.edges(mag16, i16::threshold(low), i16::threshold(high));
    }
    let ms = w + 2;
    for (o, m) in out.chunks_exact_mut(w).zip(rows.map[ms..].chunks_exact(ms)) {
        for (o, &m) in o.iter_mut().zip(&m[1..w + 1]) {
            // EDGE → 255, NONE / WEAK → 0
            *o = (m >> 1).wrapping_neg();
        }
    }
}

/// The buffers of one call.
struct Rows<'a> {
    gray: &'a [u8],
    w: usize,
    h: usize,
    stride: usize,
    vsum: &'a mut [i16],
    vdiff: &'a mut [i16],
    gx: &'a mut [i16],
    gy: &'a mut [i16],
    map: &'a mut [u8],
    stack: &'a mut Vec<u32>,
}

impl Rows<'_> {
    /// Gradients, suppression and thresholds row by row into the map, then hysteresis.
    /// `mag` holds three rows of `w + 2` magnitudes (zero at both ends; slot 0 is the zero row
    /// above the image); gradient row `y` goes to gx/gy slot `y % 2`, magnitude slot
    /// `(y + 1) % 3`.
    #[inline(always)]
    fn edges<T: Magnitude>(&mut self, mag: &mut [T], low: T, high: T) {
        let (w, h) = (self.w, self.h);
        let ms = w + 2;
        self.grad_row(0, &mut mag[ms..2 * ms]);
        for y in 0..h {
            let next = (y + 2) % 3;
            if y + 1 < h {
                self.grad_row(y + 1, &mut mag[next * ms..(next + 1) * ms]);
            } else {
                mag[next * ms..(next + 1) * ms].fill(T::default());
            }
            let (p, a) = (y % 3, (y + 1) % 3);
            let o = (y % 2) * w;
            let base = (y + 1) * ms;
            let mrow = &mut self.map[base..base + ms];
            nms_row(
                &mag[p * ms..(p + 1) * ms],
                &mag[a * ms..(a + 1) * ms],
                &mag[next * ms..(next + 1) * ms],
                &self.gx[o..o + w],
                &self.gy[o..o + w],
                low,
                high,
                mrow,
            );
            push_strong(mrow, base, self.stack);
        }
        hysteresis(self.map, ms, self.stack);
    }

    /// Sobel of row `y` into gx/gy slot `y % 2` and its magnitudes into `mag[1..w + 1]`.
    #[inline(always)]
    fn grad_row<T: Magnitude>(&mut self, y: usize, mag: &mut [T]) {
        let (w, s) = (self.w, self.stride);
        let row = |y: usize| &self.gray[y * s..y * s + w];
        let a = row(y.saturating_sub(1));
        let b = row(y);
        let c = row((y + 1).min(self.h - 1));
        let o = (y % 2) * w;
        let (gx, gy) = (&mut self.gx[o..o + w], &mut self.gy[o..o + w]);
        sobel_row(a, b, c, self.vsum, self.vdiff, gx, gy);
        for ((m, &x), &y) in mag[1..w + 1].iter_mut().zip(&*gx).zip(&*gy) {
            *m = T::of(x, y);
        }
    }
}

/// Sobel `gx`, `gy` of row `b` with rows `a` above and `c` below (replicated at the image
/// edges by the caller); `vsum`, `vdiff` are `w + 2` scratch entries.
#[inline(always)]
fn sobel_row(
    a: &[u8],
    b: &[u8],
    c: &[u8],
    vsum: &mut [i16],
    vdiff: &mut [i16],
    gx: &mut [i16],
    gy: &mut [i16],
) {
    let w = b.len();
    let (a, c) = (&a[..w], &c[..w]);
    let (vs, vd) = (&mut vsum[..w + 2], &mut vdiff[..w + 2]);
    for ((((s, d), &a), &b), &c) in vs[1..w + 1]
        .iter_mut()
        .zip(vd[1..w + 1].iter_mut())
        .zip(a)
        .zip(b)
        .zip(c)
    {
        let (a, b, c) = (i16::from(a), i16::from(b), i16::from(c));
        *s = a + 2 * b + c;
        *d = c - a;
    }
    vs[0] = vs[1];
    vs[w + 1] = vs[w];
    vd[0] = vd[1];
    vd[w + 1] = vd[w];
    let (gx, gy) = (&mut gx[..w], &mut gy[..w]);
    for ((gx, l), r) in gx.iter_mut().zip(&vs[..w]).zip(&vs[2..]) {
        *gx = r - l;
    }
    for (((gy, l), m), r) in gy.iter_mut().zip(&vd[..w]).zip(&vd[1..]).zip(&vd[2..]) {
        *gy = l + 2 * m + r;
    }
}

/// The sector of a gradient, with OpenCV's rule `|gy|·2^15 < |gx|·TG22` (horizontal) and
/// `|gy|·2^15 > |gx|·(TG22 + 2^16)` (vertical), computed in 16 bits: with
/// `t = ⌊|gx|·TG22 / 2^15⌋` (a 16-bit high multiply), horizontal ⇔ `|gy| ≤ t` and `gx ≠ 0`
/// (`|gx|·TG22` is a multiple of 2^15 only for `gx = 0`), vertical ⇔ `|gy| > 2|gx| + t`.
/// Returns (horizontal, vertical).
#[inline(always)]
fn sector(gx: i16, gy: i16) -> (bool, bool) {
    let ax = gx.unsigned_abs() as i16;
    let ay = gy.unsigned_abs() as i16;
    let t = ((i32::from(2 * ax) * TG22) >> 16) as i16;
    let horiz = (ay <= t) & (ax != 0);
    let vert = ay > 2 * ax + t;
    (horiz, vert)
}

/// Non-maximum suppression and double threshold of one row: `p`, `a`, `n` are the magnitudes of
/// the previous, this and the next row (`w + 2` entries, zero at both ends), `gx`, `gy` this
/// row's gradients; writes the classes to `out` (`w + 2` entries, [`NONE`] at both ends).
///
/// Branch-free (every sector's test is evaluated and the right one selected with boolean
/// algebra), so it vectorises.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn nms_row<T: Magnitude>(
    p: &[T],
    a: &[T],
    n: &[T],
    gx: &[i16],
    gy: &[i16],
    low: T,
    high: T,
    out: &mut [u8],
) {
    let w = gx.len();
    out[0] = NONE;
    out[w + 1] = NONE;
    let o = &mut out[1..w + 1];
    let (gx, gy) = (&gx[..w], &gy[..w]);
    let (pl, pc, pr) = (&p[..w], &p[1..w + 1], &p[2..w + 2]);
    let (al, ac, ar) = (&a[..w], &a[1..w + 1], &a[2..w + 2]);
    let (nl, nc, nr) = (&n[..w], &n[1..w + 1], &n[2..w + 2]);
    for j in 0..w {
        let m = ac[j];
        let (xs, ys) = (gx[j], gy[j]);
        let (horiz, vert) = sector(xs, ys);
        let diag = !(horiz | vert);
        // gradient along the main diagonal (down-right / up-left) when the signs agree
        let same = (xs ^ ys) >= 0;
        let keep_h = (m > al[j]) & (m >= ar[j]);
        let keep_v = (m > pc[j]) & (m >= nc[j]);
        let keep_d1 = (m > pl[j]) & (m > nr[j]);
        let keep_d2 = (m > pr[j]) & (m > nl[j]);
        let keep = (m > low)
            & ((horiz & keep_h)
                | (vert & keep_v)
                | (diag & same & keep_d1)
                | (diag & !same & keep_d2));
        o[j] = u8::from(keep) + u8::from(keep & (m > high));
    }
}

/// Pushes the map indices of the [`EDGE`] pixels of one map row (starting at map index `base`).
#[inline(always)]
fn push_strong(row: &[u8], base: usize, stack: &mut Vec<u32>) {
    // classes are 0, 1, 2: a byte is EDGE iff its bit 1 is set
    const BIT1: u64 = 0x0202_0202_0202_0202;
    let mut chunks = row.chunks_exact(8);
    for (k, c) in chunks.by_ref().enumerate() {
        let mut bits = u64::from_le_bytes(c.try_into().expect("8 bytes")) & BIT1;
        while bits != 0 {
            let i = bits.trailing_zeros() as usize / 8;
            stack.push((base + 8 * k + i) as u32);
            bits &= bits - 1;
        }
    }
    let done = row.len() - chunks.remainder().len();
    for (i, &c) in chunks.remainder().iter().enumerate() {
        if c == EDGE {
            stack.push((base + done + i) as u32);
        }
    }
}

/// Grows the edges from the stacked pixels into 8-connected [`WEAK`] ones. (Reading the 3x3
/// neighbourhood as three words to skip pixels without weak neighbours measured no faster.)
#[inline(always)]
fn hysteresis(map: &mut [u8], ms: usize, stack: &mut Vec<u32>) {
    let offs = [
        1usize,
        ms - 1,
        ms,
        ms + 1,
        1usize.wrapping_neg(),
        (ms - 1).wrapping_neg(),
        ms.wrapping_neg(),
        (ms + 1).wrapping_neg(),
    ];
    while let Some(i) = stack.pop() {
        let i = i as usize;
        for &o in &offs {
            // stacked pixels are inside the one-pixel border, so every neighbour is in the map
            let k = i.wrapping_add(o);
            if map[k] == WEAK {
                map[k] = EDGE;
                stack.push(k as u32);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn thresholds_follow_opencv() {
        let p = |low, high, l2| CannyParams {
            low,
            high,
            l2_gradient: l2,
        };
        assert_eq!(thresholds(&p(50.5, 150.0, false)), Ok((50, 150)));
        assert_eq!(thresholds(&p(10.5, 20.0, true)), Ok((110, 400)));
        assert_eq!(thresholds(&p(-3.0, 1e30, false)), Ok((-1, 1 << 24)));
        assert_eq!(thresholds(&p(-3.0, 1e30, true)), Ok((-1, 1 << 24)));
        assert!(thresholds(&p(2.0, 1.0, false)).is_err());
        assert!(thresholds(&p(f32::NAN, 1.0, false)).is_err());
    }

    /// The Q15 sector rule equals the exact tan 22.5° / tan 67.5° rule for every pair of Sobel
    /// gradient magnitudes (each ≤ 1020), so the f64 reference of the tests can use the latter;
    /// [`sector`] computes the same in 16 bits.
    #[test]
    fn fixed_point_sectors_are_exact() {
        let t22 = (std::f64::consts::PI / 8.0).tan();
        let t67 = (3.0 * std::f64::consts::PI / 8.0).tan();
        for ax in 0..=1020i32 {
            for ay in 0..=1020i32 {
                // OpenCV's Q15 rule in 32 bits
                let tg22x = ax * TG22;
                let cv_h = (ay << 15) < tg22x;
                let cv_v = (ay << 15) > tg22x + (ax << 16);
                let fy = f64::from(ay);
                assert_eq!(cv_h, fy < f64::from(ax) * t22, "{ax} {ay}");
                assert_eq!(cv_v, fy > f64::from(ax) * t67, "{ax} {ay}");
                // and its 16-bit form used in the row kernel, for either sign
                let (x, y) = (ax as i16, ay as i16);
                for (x, y) in [(x, y), (-x, y), (x, -y), (-x, -y)] {
                    assert_eq!(sector(x, y), (cv_h, cv_v), "{x} {y}");
                }
            }
        }
    }
}
