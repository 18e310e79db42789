//! The semi-global matcher: census cost, 5-path aggregation in one top-down sweep, winner-take-all
//! with uniqueness, sub-pixel refinement, left–right check and speckle filter.
//!
//! Layout and parallelism. The image is split into horizontal stripes (a fixed number, so the
//! result does not depend on the thread count). Each stripe sweeps its rows top to bottom,
//! starting `stripe_overlap` rows above its first output row so the vertical and diagonal paths
//! are warmed up. Per row it computes the census cost row `[x][d]` (u8), then aggregates the
//! left→right, top→bottom, top-left and top-right paths in one pass over `x` and the
//! right→left path in a second pass, where each pixel's summed costs are complete and the
//! winner, the sub-pixel offset and the right-image minima are taken at once. All buffers live in
//! the matcher: `compute` allocates nothing.
//!
//! With AVX-512 ([`sweep_stripe_avx512`]) the sweep is reorganised around the serial chains of
//! the two horizontal paths: the vertical paths and the left→right path of row `y` run in the
//! same loop as the right→left path of row `y - 1` (two independent chains per iteration), the
//! horizontal path vectors and the right-image minima stay in registers, and winner-take-all
//! runs in a separate loop over the completed row.

use crate::aggregate::{LANES, Pred, path_stride, reset_path, step_down, step_last};
#[cfg(target_arch = "x86_64")]
use crate::aggregate::{step_down_avx512, step_last_avx512};
use crate::census;
use crate::cost;
use crate::error::StereoError;
use crate::lrcheck;
use crate::speckle::{SpeckleWorkspace, filter_speckles_band};
use crate::wta;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// Largest supported number of disparities.
pub const MAX_DISPARITIES: usize = 1024;

/// Parameters of [`SgmMatcher`]. Costs are census Hamming distances (0..=62).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SgmParams {
    /// Penalty for a disparity change of one pixel between neighbours.
    pub p1: u16,
    /// Penalty for larger disparity changes (must be >= `p1`).
    pub p2: u16,
    /// Adaptive large penalty: across an intensity step `ΔI` between neighbours the penalty is
    /// `max(p1, p2 · α / (α + ΔI))` with `α = p2_alpha` grey levels (0 = constant `p2`).
    pub p2_alpha: u16,
    /// Uniqueness margin in percent (0..=99): the best cost must beat every disparity further
    /// than one pixel away by this margin.
    pub uniqueness_ratio: u32,
    /// Maximum left–right disagreement in pixels; `None` disables the check.
    pub lr_max_diff: Option<u32>,
    /// Regions smaller than this many pixels are invalidated (0 disables the speckle filter).
    /// The filter runs per stripe in parallel; a region that crosses a stripe boundary is kept.
    pub speckle_window: usize,
    /// Maximum disparity difference (pixels) between neighbours of one speckle region.
    pub speckle_range: f32,
    /// Parabolic sub-pixel refinement.
    pub subpixel: bool,
    /// Aggregation paths: 5 (left→right, right→left, top→bottom, top-left, top-right) or 4
    /// (without top-right).
    pub paths: u8,
    /// Clip of the horizontal gradients (Sobel-x, to ±`grad_cap`) whose truncated absolute
    /// difference (at most `grad_cap`) is added to the census cost; 0 = census only.
    pub grad_cap: u8,
    /// Smooth both images with a [1 2 1] kernel before the census transform.
    pub smooth: bool,
    /// Invalidate pixels in saturated (all 255) or black (all 0) 3x3 plateaus of the left image.
    pub mask_saturated: bool,
    /// NaN-aware 3x3 median filter of the disparity (removes isolated outliers).
    pub median: bool,
    /// Number of horizontal stripes processed in parallel (>= 1, fixed so results do not
    /// depend on the thread count).
    pub stripes: usize,
    /// Rows above each stripe aggregated to warm up the vertical and diagonal paths.
    pub stripe_overlap: usize,
}

impl Default for SgmParams {
    /// Tuned on the Middlebury pairs in `shared/data/stereo` (see the crate's vs_opencv bench).
    fn default() -> Self {
        Self {
            p1: 20,
            p2: 120,
            p2_alpha: 32,
            uniqueness_ratio: 0,
            lr_max_diff: Some(2),
            speckle_window: 50,
            speckle_range: 3.0,
            subpixel: true,
            paths: 4,
            grad_cap: 16,
            smooth: false,
            mask_saturated: true,
            median: true,
            stripes: 2,
            stripe_overlap: 16,
        }
    }
}

impl SgmParams {
    /// Check the parameter ranges.
    pub fn validate(&self) -> Result<(), StereoError> {
        let bad = |name, reason: String| Err(StereoError::BadParam { name, reason });
        if self.p1 == 0 {
            return bad("p1", "must be at least 1".into());
        }
        if self.p2 < self.p1 {
            return bad(
                "p2",
                format!("must be >= p1 ({}), got {}", self.p1, self.p2),
            );
        }
        if self.uniqueness_ratio > 99 {
            return bad(
                "uniqueness_ratio",
                format!("must be in 0..=99 percent, got {}", self.uniqueness_ratio),
            );
        }
        if !self.speckle_range.is_finite() || self.speckle_range < 0.0 {
            return bad(
                "speckle_range",
                format!("must be a finite value >= 0, got {}", self.speckle_range),
            );
        }
        if self.stripes == 0 {
            return bad("stripes", "must be at least 1".into());
        }
        if !(4..=5).contains(&self.paths) {
            return bad("paths", format!("must be 4 or 5, got {}", self.paths));
        }
        Ok(())
    }
}

/// Which instruction set the kernels were compiled for at run time.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Isa {
    /// AVX-512 (F, BW, VL, VBMI, VPOPCNTDQ).
    Avx512,
    /// AVX2 + POPCNT.
    Avx2,
    /// Whatever the build target provides.
    Baseline,
}

impl Isa {
    /// The best instruction set of this CPU.
    pub fn detect() -> Isa {
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx512f")
                && std::arch::is_x86_feature_detected!("avx512bw")
                && std::arch::is_x86_feature_detected!("avx512vl")
                && std::arch::is_x86_feature_detected!("avx512vpopcntdq")
                && std::arch::is_x86_feature_detected!("avx512vbmi")
                && std::arch::is_x86_feature_detected!("avx2")
                && std::arch::is_x86_feature_detected!("popcnt")
            {
                return Isa::Avx512;
            }
            if std::arch::is_x86_feature_detected!("avx2")
                && std::arch::is_x86_feature_detected!("popcnt")
            {
                return Isa::Avx2;
            }
        }
        Isa::Baseline
    }
}

/// Per-stripe buffers.
#[derive(Debug, Clone)]
struct Stripe {
    /// First output row.
    y0: usize,
    /// One past the last output row.
    y1: usize,
    /// First aggregated row (`y0 - overlap`, clamped).
    ys: usize,
    /// Census descriptors and clipped gradients of rows `ys..y1` (each stripe transforms its own
    /// warm-up rows, so the transform needs no barrier before the sweep).
    census_l: Vec<u64>,
    census_r: Vec<u64>,
    grad_l: Vec<u8>,
    grad_r: Vec<u8>,
    cost: Vec<u8>,
    cost2: Vec<u8>,
    rrev: Vec<u64>,
    grev: Vec<u8>,
    sum: Vec<u16>,
    sum2: Vec<u16>,
    lt: [Vec<u16>; 2],
    ltl: [Vec<u16>; 2],
    ltr: [Vec<u16>; 2],
    mt: [Vec<u16>; 2],
    mtl: [Vec<u16>; 2],
    mtr: [Vec<u16>; 2],
    /// The path minima of the AVX-512 kernels, each duplicated into a `u32`.
    m32: [[Vec<u32>; 2]; 3],
    lh: Vec<u16>,
    zero: Vec<u16>,
    rmin: Vec<u16>,
    ridx: Vec<u16>,
    best: Vec<i32>,
    sub: Vec<f32>,
    sa: Vec<u16>,
    sb: Vec<u16>,
    sc: Vec<u16>,
    planes: Vec<u8>,
}

impl Stripe {
    fn new(y0: usize, y1: usize, ys: usize, w: usize, dint: usize) -> Self {
        let ds = path_stride(dint);
        let path = || {
            let mut v = vec![0u16; w * ds];
            reset_path(&mut v, dint);
            v
        };
        let mut zero = vec![0u16; ds];
        reset_path(&mut zero, dint);
        let mut lh = vec![0u16; 2 * ds];
        reset_path(&mut lh, dint);
        Self {
            y0,
            y1,
            ys,
            census_l: vec![0; (y1 - ys) * w],
            census_r: vec![0; (y1 - ys) * w],
            grad_l: vec![0; (y1 - ys) * w],
            grad_r: vec![0; (y1 - ys) * w],
            cost: vec![0; w * dint],
            cost2: vec![0; w * dint],
            rrev: vec![0; w + dint],
            grev: vec![0; w + dint],
            sum: vec![0; w * dint],
            sum2: vec![0; w * dint],
            lt: [path(), path()],
            ltl: [path(), path()],
            ltr: [path(), path()],
            mt: [vec![0; w], vec![0; w]],
            mtl: [vec![0; w], vec![0; w]],
            mtr: [vec![0; w], vec![0; w]],
            m32: std::array::from_fn(|_| [vec![0; w], vec![0; w]]),
            lh,
            zero,
            rmin: vec![u16::MAX; w + dint],
            ridx: vec![u16::MAX; w + dint],
            best: vec![-1; w],
            sub: vec![0.0; w],
            sa: vec![0; w],
            sb: vec![0; w],
            sc: vec![0; w],
            planes: vec![0; (8 * w).max(512)],
        }
    }
}

/// Read-only inputs of a stripe sweep.
#[derive(Clone, Copy)]
struct Ctx<'a> {
    w: usize,
    ndisp: usize,
    dint: usize,
    p1: u16,
    p2: u16,
    uniq: u32,
    lr: Option<u32>,
    subpixel: bool,
    grad_cap: u8,
    paths: u8,
    img_l: &'a [u8],
    p2_lut: &'a [u16; 256],
    p2_lut32: &'a [u32; 256],
}

/// Semi-global matcher for rectified pairs of one size and disparity range; create once, call
/// [`SgmMatcher::compute`] per frame.
#[derive(Debug, Clone)]
pub struct SgmMatcher {
    width: usize,
    height: usize,
    ndisp: usize,
    dint: usize,
    params: SgmParams,
    isa: Isa,
    rows_per_stripe: usize,
    pad_l: Vec<u8>,
    pad_r: Vec<u8>,
    stripes: Vec<Stripe>,
    speckle: Vec<SpeckleWorkspace>,
    scratch: Vec<f32>,
    keys: Vec<u32>,
    lr_ok: Vec<u8>,
    pad_tmp: Vec<u8>,
    cen_l: Vec<u8>,
    cen_r: Vec<u8>,
    p2_lut: Box<[u16; 256]>,
    p2_lut32: Box<[u32; 256]>,
}

impl SgmMatcher {
    /// Minimum image width and height.
    pub const MIN_SIZE: usize = 2;

    /// A matcher for `width x height` pairs searching disparities `0..num_disparities`.
    pub fn new(
        width: usize,
        height: usize,
        num_disparities: usize,
        params: SgmParams,
    ) -> Result<Self, StereoError> {
        params.validate()?;
        if width < Self::MIN_SIZE || height < Self::MIN_SIZE {
            return Err(StereoError::ImageTooSmall {
                width,
                height,
                min_width: Self::MIN_SIZE,
                min_height: Self::MIN_SIZE,
            });
        }
        let max = MAX_DISPARITIES.min(width - 1);
        if num_disparities == 0 || num_disparities > max {
            return Err(StereoError::BadDisparities {
                got: num_disparities,
                max,
                hard_max: MAX_DISPARITIES,
                width,
            });
        }
        let dint = num_disparities.div_ceil(LANES) * LANES;
        let rows_per_stripe = height.div_ceil(params.stripes.min(height));
        let mut stripes = Vec::new();
        let mut y0 = 0;
        while y0 < height {
            let y1 = (y0 + rows_per_stripe).min(height);
            stripes.push(Stripe::new(
                y0,
                y1,
                y0.saturating_sub(params.stripe_overlap),
                width,
                dint,
            ));
            y0 = y1;
        }
        let plen = census::padded_width(width) * census::padded_height(height);
        let speckle = stripes
            .iter()
            .map(|st| SpeckleWorkspace::new(width, st.y1 - st.y0))
            .collect();
        let mut m = Self {
            width,
            height,
            ndisp: num_disparities,
            dint,
            isa: Isa::detect(),
            rows_per_stripe,
            pad_l: vec![0; plen],
            pad_r: vec![0; plen],
            stripes,
            speckle,
            scratch: vec![0.0; width * height],
            keys: vec![0; width * height],
            lr_ok: vec![0; width * height],
            pad_tmp: vec![0; plen],
            cen_l: vec![0; plen],
            cen_r: vec![0; plen],
            p2_lut32: Box::new([0; 256]),
            p2_lut: Box::new(std::array::from_fn(|di| {
                let (p1, p2, a) = (params.p1 as u32, params.p2 as u32, params.p2_alpha as u32);
                if a == 0 {
                    p2 as u16
                } else {
                    (p2 * a / (a + di as u32)).max(p1) as u16
                }
            })),
            params,
        };
        *m.p2_lut32 = std::array::from_fn(|i| m.p2_lut[i] as u32 * 0x1_0001);
        Ok(m)
    }

    /// Image width.
    pub fn width(&self) -> usize {
        self.width
    }
    /// Image height.
    pub fn height(&self) -> usize {
        self.height
    }
    /// Number of disparities searched (`0..num_disparities`).
    pub fn num_disparities(&self) -> usize {
        self.ndisp
    }
    /// The parameters.
    pub fn params(&self) -> &SgmParams {
        &self.params
    }
    /// The instruction set the kernels use.
    pub fn isa(&self) -> Isa {
        self.isa
    }
    /// Force an instruction set (for benchmarks and tests); ignored if the CPU lacks it.
    pub fn set_isa(&mut self, isa: Isa) {
        let best = Isa::detect();
        let ok = match isa {
            Isa::Baseline => true,
            Isa::Avx2 => best != Isa::Baseline,
            Isa::Avx512 => best == Isa::Avx512,
        };
        if ok {
            self.isa = isa;
        }
    }

    fn channels(&self, which: &'static str, buf: &[u8]) -> Result<usize, StereoError> {
        let n = self.width * self.height;
        match buf.len() {
            l if l == n => Ok(1),
            l if l == 3 * n => Ok(3),
            got => Err(StereoError::BufferSize {
                which,
                got,
                gray: n,
                rgb: 3 * n,
                width: self.width,
                height: self.height,
            }),
        }
    }

    /// Left disparity of a rectified pair. `left`/`right` are gray (`w*h` bytes) or interleaved
    /// RGB (`3*w*h`), row-major; `out` gets `w*h` disparities in pixels, NaN where invalid. Runs
    /// its stripes on the current rayon pool.
    pub fn compute(
        &mut self,
        left: &[u8],
        right: &[u8],
        out: &mut [f32],
    ) -> Result<(), StereoError> {
        let cl = self.channels("left", left)?;
        let cr = self.channels("right", right)?;
        if cl != cr {
            return Err(StereoError::ChannelMismatch {
                left: cl,
                right: cr,
            });
        }
        let n = self.width * self.height;
        if out.len() != n {
            return Err(StereoError::OutputSize {
                got: out.len(),
                expected: n,
            });
        }
        let (w, h) = (self.width, self.height);
        let isa = self.isa;
        census::pad_replicate(left, cl, w, h, &mut self.pad_l);
        census::pad_replicate(right, cr, w, h, &mut self.pad_r);
        if self.params.smooth {
            self.cen_l.copy_from_slice(&self.pad_l);
            self.cen_r.copy_from_slice(&self.pad_r);
            census::smooth_121(&mut self.cen_l, w, h, &mut self.pad_tmp);
            census::smooth_121(&mut self.cen_r, w, h, &mut self.pad_tmp);
        }
        let chunk = self.rows_per_stripe * w;
        let ctx = Ctx {
            w,
            ndisp: self.ndisp,
            dint: self.dint,
            p1: self.params.p1,
            p2: self.params.p2,
            uniq: self.params.uniqueness_ratio,
            lr: self.params.lr_max_diff,
            subpixel: self.params.subpixel,
            grad_cap: self.params.grad_cap,
            paths: self.params.paths,
            img_l: &self.pad_l,
            p2_lut: &self.p2_lut,
            p2_lut32: &self.p2_lut32,
        };
        // 1. per stripe: census transform (and gradients) of its rows and warm-up rows, then the
        //    sweep: winner-take-all disparities (NaN where not unique) into `scratch`, their
        //    sortable keys for the median, and the left-right verdicts
        let median = self.params.median;
        let (pad_l, pad_r) = (&self.pad_l, &self.pad_r);
        let (cen_l, cen_r) = if self.params.smooth {
            (&self.cen_l, &self.cen_r)
        } else {
            (pad_l, pad_r)
        };
        let grad_cap = self.params.grad_cap;
        self.scratch
            .par_chunks_mut(chunk)
            .zip(self.keys.par_chunks_mut(chunk))
            .zip(self.lr_ok.par_chunks_mut(chunk))
            .zip(self.stripes.par_iter_mut())
            .for_each(|(((o, k), ok), st)| {
                let (ys, y1) = (st.ys, st.y1);
                census_dispatch(
                    isa,
                    pad_l,
                    cen_l,
                    w,
                    ys,
                    y1,
                    &mut st.planes,
                    &mut st.census_l,
                );
                census_dispatch(
                    isa,
                    pad_r,
                    cen_r,
                    w,
                    ys,
                    y1,
                    &mut st.planes,
                    &mut st.census_r,
                );
                if grad_cap > 0 {
                    census::sobel_x_rows(pad_l, w, ys, y1, grad_cap, &mut st.grad_l);
                    census::sobel_x_rows(pad_r, w, ys, y1, grad_cap, &mut st.grad_r);
                }
                stripe_dispatch(isa, st, &ctx, o, ok);
                if median {
                    crate::refine::to_keys(o, k);
                }
            });
        // 2. per stripe: median (it sees the map before the left-right check removes pixels, so
        //    its windows rarely contain holes), then the left-right and saturation masks, then
        //    the speckle filter (regions crossing a stripe boundary are kept)
        let (src, keys, lr_ok, pad_l) = (&self.scratch, &self.keys, &self.lr_ok, &self.pad_l);
        let (use_lr, use_sat) = (
            self.params.lr_max_diff.is_some(),
            self.params.mask_saturated,
        );
        let (win, range) = (self.params.speckle_window, self.params.speckle_range);
        let last = self.stripes.len() - 1;
        out.par_chunks_mut(chunk)
            .zip(self.stripes.par_iter_mut())
            .zip(self.speckle.par_iter_mut())
            .enumerate()
            .for_each(|(i, ((o, st), ws))| {
                let rows = st.y0 * w..st.y1 * w;
                if median {
                    median_dispatch(isa, keys, src, w, h, st.y0, st.y1, o);
                } else {
                    o.copy_from_slice(&src[rows.clone()]);
                }
                if use_lr {
                    for (d, &k) in o.iter_mut().zip(&lr_ok[rows]) {
                        if k == 0 {
                            *d = f32::NAN;
                        }
                    }
                }
                if use_sat {
                    saturated_dispatch(isa, pad_l, w, st.y0, st.y1, &mut st.planes, o);
                }
                if win > 0 {
                    let rows = o.len() / w;
                    filter_speckles_band(o, w, rows, win, range, i > 0, i < last, ws);
                }
            });
        Ok(())
    }
}

#[allow(clippy::too_many_arguments)]
fn census_dispatch(
    isa: Isa,
    pad: &[u8],
    cen: &[u8],
    w: usize,
    y0: usize,
    y1: usize,
    planes: &mut [u8],
    out: &mut [u64],
) {
    match isa {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: `Isa::Avx512` is only selected when the CPU reports these features.
        Isa::Avx512 => unsafe { crate::avx512::census_rows(pad, cen, w, y0, y1, planes, out) },
        #[cfg(target_arch = "x86_64")]
        // SAFETY: `Isa::Avx2` is only selected when the CPU reports AVX2 and POPCNT.
        Isa::Avx2 => unsafe { census_avx2(pad, cen, w, y0, y1, planes, out) },
        _ => census::census_rows(pad, cen, w, y0, y1, planes, out),
    }
}

fn stripe_dispatch(isa: Isa, st: &mut Stripe, ctx: &Ctx, out: &mut [f32], ok: &mut [u8]) {
    match isa {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: `Isa::Avx512` is only selected when the CPU reports these features.
        Isa::Avx512 => unsafe { stripe_avx512(st, ctx, out, ok) },
        #[cfg(target_arch = "x86_64")]
        // SAFETY: `Isa::Avx2` is only selected when the CPU reports AVX2 and POPCNT.
        Isa::Avx2 => unsafe { stripe_avx2(st, ctx, out, ok) },
        _ => sweep_stripe::<false, false>(st, ctx, out, ok),
    }
}

#[allow(clippy::too_many_arguments)]
fn median_dispatch(
    isa: Isa,
    keys: &[u32],
    src: &[f32],
    w: usize,
    h: usize,
    y0: usize,
    y1: usize,
    out: &mut [f32],
) {
    match isa {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: only selected when the CPU reports AVX2 (and AVX-512 for `Avx512`).
        Isa::Avx512 | Isa::Avx2 => unsafe { median_avx2(keys, src, w, h, y0, y1, out) },
        _ => crate::refine::median3x3_keys_rows(keys, src, w, h, y0, y1, out),
    }
}

fn saturated_dispatch(
    isa: Isa,
    pad: &[u8],
    w: usize,
    y0: usize,
    y1: usize,
    scratch: &mut [u8],
    out: &mut [f32],
) {
    match isa {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: only selected when the CPU reports AVX2 (and AVX-512 for `Avx512`).
        Isa::Avx512 => unsafe { crate::avx512::saturated_rows(pad, w, y0, y1, out) },
        #[cfg(target_arch = "x86_64")]
        // SAFETY: only selected when the CPU reports AVX2.
        Isa::Avx2 => unsafe { saturated_avx2(pad, w, y0, y1, scratch, out) },
        _ => crate::refine::invalidate_saturated_rows(pad, w, y0, y1, scratch, out),
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn saturated_avx2(
    pad: &[u8],
    w: usize,
    y0: usize,
    y1: usize,
    scratch: &mut [u8],
    out: &mut [f32],
) {
    crate::refine::invalidate_saturated_rows(pad, w, y0, y1, scratch, out)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[allow(clippy::too_many_arguments)]
unsafe fn median_avx2(
    keys: &[u32],
    src: &[f32],
    w: usize,
    h: usize,
    y0: usize,
    y1: usize,
    out: &mut [f32],
) {
    crate::refine::median3x3_keys_rows(keys, src, w, h, y0, y1, out)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,popcnt,bmi1,bmi2")]
unsafe fn census_avx2(
    pad: &[u8],
    cen: &[u8],
    w: usize,
    y0: usize,
    y1: usize,
    planes: &mut [u8],
    out: &mut [u64],
) {
    census::census_rows(pad, cen, w, y0, y1, planes, out)
}
#[cfg(target_arch = "x86_64")]
#[target_feature(
    enable = "avx512f,avx512bw,avx512vl,avx512vbmi,avx512vpopcntdq,avx2,popcnt,bmi1,bmi2"
)]
unsafe fn stripe_avx512(st: &mut Stripe, ctx: &Ctx, out: &mut [f32], ok: &mut [u8]) {
    if crate::avx512::supports(ctx.dint) {
        // SAFETY: same features as this function; `dint` checked.
        unsafe { sweep_stripe_avx512(st, ctx, out, ok) }
    } else {
        sweep_stripe::<true, true>(st, ctx, out, ok)
    }
}
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,popcnt,bmi1,bmi2")]
unsafe fn stripe_avx2(st: &mut Stripe, ctx: &Ctx, out: &mut [f32], ok: &mut [u8]) {
    sweep_stripe::<true, false>(st, ctx, out, ok)
}

/// Sweep one stripe top to bottom (`X86V`: only from the AVX2 / AVX-512 wrappers, enables the
/// explicit-intrinsics reductions); `out` receives the stripe's output rows (winner-take-all
/// disparities, NaN where not unique), `ok` whether each passed the left–right check.
#[inline(always)]
fn sweep_stripe<const X86V: bool, const W512: bool>(
    st: &mut Stripe,
    ctx: &Ctx,
    out: &mut [f32],
    ok: &mut [u8],
) {
    let Ctx {
        w,
        ndisp,
        dint,
        p1,
        p2,
        uniq,
        lr,
        subpixel,
        grad_cap,
        paths,
        img_l,
        p2_lut,
        ..
    } = *ctx;
    let adaptive = p2_lut[255] != p2;
    let five = paths >= 5;
    let w512 = W512 && cfg!(target_arch = "x86_64") && dint % 32 == 0;
    let pw = census::padded_width(w);
    let ds = path_stride(dint);
    let Stripe {
        y0,
        y1,
        ys,
        census_l,
        census_r,
        grad_l: gray_l,
        grad_r: gray_r,
        cost,
        rrev,
        grev,
        sum,
        lt,
        ltl,
        ltr,
        mt,
        mtl,
        mtr,
        lh,
        zero,
        rmin,
        ridx,
        best,
        sub,
        sa,
        sb,
        sc,
        ..
    } = st;
    let (y0, y1, ys) = (*y0, *y1, *ys);
    // every sweep starts without predecessors
    for buf in [&mut lt[0], &mut ltl[0], &mut ltr[0]] {
        reset_path(buf, dint);
    }
    for m in [&mut mt[0], &mut mtl[0], &mut mtr[0]] {
        m.fill(0);
    }
    let zero: &[u16] = zero;
    for y in ys..y1 {
        let output = y >= y0;
        let cl = &census_l[(y - ys) * w..(y - ys + 1) * w];
        let cr = &census_r[(y - ys) * w..(y - ys + 1) * w];
        cost::reverse_row(cr, rrev);
        if grad_cap > 0 {
            cost::reverse_row_u8(&gray_r[(y - ys) * w..(y - ys + 1) * w], grev);
            let gl = &gray_l[(y - ys) * w..(y - ys + 1) * w];
            if W512 {
                #[cfg(target_arch = "x86_64")]
                // SAFETY: `W512` is only instantiated from the AVX-512 wrapper, which runs only
                // after the CPU reported AVX-512 F/BW/VBMI/VPOPCNTDQ.
                unsafe {
                    crate::avx512::cost_row::<true>(cl, rrev, gl, grev, grad_cap, ndisp, dint, cost)
                };
            } else {
                cost::census_ad_cost_row::<true>(cl, rrev, gl, grev, grad_cap, ndisp, dint, cost);
            }
        } else if W512 {
            #[cfg(target_arch = "x86_64")]
            // SAFETY: as above.
            unsafe {
                crate::avx512::cost_row::<false>(cl, rrev, &[], &[], 0, ndisp, dint, cost)
            };
        } else {
            cost::census_cost_row(cl, rrev, ndisp, dint, cost);
        }
        let [lt_prev, lt_cur] = lt;
        let [ltl_prev, ltl_cur] = ltl;
        let [ltr_prev, ltr_cur] = ltr;
        let [mt_prev, mt_cur] = mt;
        let [mtl_prev, mtl_cur] = mtl;
        let [mtr_prev, mtr_cur] = mtr;
        let mut lh_min = 0u16;
        for x in 0..w {
            let c = &cost[x * dint..(x + 1) * dint];
            let s = &mut sum[x * dint..(x + 1) * dint];
            let px = x * ds..(x + 1) * ds;
            let (ptl, mtl) = if x > 0 {
                (&ltl_prev[(x - 1) * ds..x * ds], mtl_prev[x - 1])
            } else {
                (zero, 0)
            };
            let (ptr, mtr) = if x + 1 < w {
                (&ltr_prev[(x + 1) * ds..(x + 2) * ds], mtr_prev[x + 1])
            } else {
                (zero, 0)
            };
            let pt = Pred {
                l: &lt_prev[px.clone()],
                min: mt_prev[x],
            };
            let ptl = Pred { l: ptl, min: mtl };
            let ptr = Pred { l: ptr, min: mtr };
            let ot = &mut lt_cur[px.clone()];
            let otl = &mut ltl_cur[px.clone()];
            let otr = &mut ltr_cur[px];
            let (a, b) = lh.split_at_mut(ds);
            let (ph, oh): (&[u16], &mut [u16]) = if x % 2 == 0 { (b, a) } else { (a, b) };
            let ph = if x == 0 {
                Pred { l: zero, min: 0 }
            } else {
                Pred { l: ph, min: lh_min }
            };
            let p2s = if adaptive {
                let r = (y + census::RY) * pw + census::RX + x;
                let i0 = img_l[r];
                let dt = i0.abs_diff(img_l[r - pw]);
                let dtl = i0.abs_diff(img_l[r - pw - 1]);
                let dtr = i0.abs_diff(img_l[r - pw + 1]);
                let dh = i0.abs_diff(img_l[r - 1]);
                [
                    p2_lut[dt as usize],
                    p2_lut[dtl as usize],
                    p2_lut[dtr as usize],
                    p2_lut[dh as usize],
                ]
            } else {
                [p2; 4]
            };
            let (pr, or) = ([pt, ptl, ptr], [ot, otl, otr]);
            let m = if w512 {
                #[cfg(target_arch = "x86_64")]
                // SAFETY: `W512` is only instantiated from the AVX-512 wrapper, which runs only
                // after the CPU reported AVX-512 F/BW; `w512` also requires dint % 32 == 0.
                unsafe {
                    match (output, five) {
                        (true, true) => {
                            step_down_avx512::<true, true>(c, pr, ph, or, oh, s, p1, p2s)
                        }
                        (false, true) => {
                            step_down_avx512::<false, true>(c, pr, ph, or, oh, s, p1, p2s)
                        }
                        (true, false) => {
                            step_down_avx512::<true, false>(c, pr, ph, or, oh, s, p1, p2s)
                        }
                        (false, false) => {
                            step_down_avx512::<false, false>(c, pr, ph, or, oh, s, p1, p2s)
                        }
                    }
                }
                #[cfg(not(target_arch = "x86_64"))]
                unreachable!("W512 kernels exist only on x86_64")
            } else {
                match (output, five) {
                    (true, true) => step_down::<true, true>(c, pr, ph, or, oh, s, p1, p2s),
                    (false, true) => step_down::<false, true>(c, pr, ph, or, oh, s, p1, p2s),
                    (true, false) => step_down::<true, false>(c, pr, ph, or, oh, s, p1, p2s),
                    (false, false) => step_down::<false, false>(c, pr, ph, or, oh, s, p1, p2s),
                }
            };
            lh_min = m[3];
            mt_cur[x] = m[0];
            mtl_cur[x] = m[1];
            mtr_cur[x] = m[2];
        }
        std::mem::swap(lt_prev, lt_cur);
        std::mem::swap(ltl_prev, ltl_cur);
        std::mem::swap(ltr_prev, ltr_cur);
        std::mem::swap(mt_prev, mt_cur);
        std::mem::swap(mtl_prev, mtl_cur);
        std::mem::swap(mtr_prev, mtr_cur);
        if !output {
            continue;
        }

        if lr.is_some() {
            lrcheck::reset_right(rmin, ridx);
        }
        let mut lh_min = 0u16;
        for x in (0..w).rev() {
            let c = &cost[x * dint..(x + 1) * dint];
            let s = &mut sum[x * dint..(x + 1) * dint];
            let (a, b) = lh.split_at_mut(ds);
            let (pv, ov): (&[u16], &mut [u16]) = if x % 2 == 0 { (b, a) } else { (a, b) };
            let (pv, pm) = if x + 1 == w { (zero, 0) } else { (pv, lh_min) };
            let lim = x.min(ndisp - 1);
            let p2 = if adaptive {
                let r = (y + census::RY) * pw + census::RX + x;
                p2_lut[img_l[r].abs_diff(img_l[r + 1]) as usize]
            } else {
                p2
            };
            let base = w - 1 - x;
            let rm = &mut rmin[base..base + dint];
            let ri = &mut ridx[base..base + dint];
            let last = if w512 {
                #[cfg(target_arch = "x86_64")]
                // SAFETY: as for `step_down_avx512` above.
                unsafe {
                    if lr.is_some() {
                        step_last_avx512::<true>(c, pv, pm, ov, s, p1, p2, lim as u16, rm, ri)
                    } else {
                        step_last_avx512::<false>(c, pv, pm, ov, s, p1, p2, lim as u16, rm, ri)
                    }
                }
                #[cfg(not(target_arch = "x86_64"))]
                unreachable!("W512 kernels exist only on x86_64")
            } else if lr.is_some() {
                step_last::<true, X86V>(c, pv, pm, ov, s, p1, p2, lim as u16, rm, ri)
            } else {
                step_last::<false, X86V>(c, pv, pm, ov, s, p1, p2, lim as u16, rm, ri)
            };
            lh_min = last.path_min;
            let unique = last.second == u16::MAX
                || (last.second as u32) * (100 - uniq.min(99)) > (last.best_cost as u32) * 100;
            let d = last.best_d as usize;
            best[x] = if unique { d as i32 } else { -1 };
            // the parabola is fitted after the row, vectorised over x, out of this serial loop
            let [a, b, c] = if subpixel && unique && d > 0 && d < lim {
                [s[d - 1], s[d], s[d + 1]]
            } else {
                [0; 3]
            };
            (sa[x], sb[x], sc[x]) = (a, b, c);
        }
        finish_row(
            w,
            y - y0,
            lr,
            subpixel,
            best,
            sub,
            sa,
            sb,
            sc,
            ridx,
            out,
            ok,
        );
    }
}

/// Sub-pixel offsets, output disparities and left–right verdicts of output row `row`.
#[inline(always)]
fn finish_row(
    w: usize,
    row: usize,
    lr: Option<u32>,
    _subpixel: bool,
    best: &[i32],
    sub: &mut [f32],
    sa: &[u16],
    sb: &[u16],
    sc: &[u16],
    ridx: &[u16],
    out: &mut [f32],
    ok: &mut [u8],
) {
    for (((o, &a), &b), &c) in sub.iter_mut().zip(sa.iter()).zip(sb.iter()).zip(sc.iter()) {
        *o = wta::parabola(a, b, c);
    }
    let orow = &mut out[row * w..(row + 1) * w];
    let okrow = &mut ok[row * w..(row + 1) * w];
    for x in 0..w {
        let d = best[x];
        let v = d as f32 + sub[x];
        orow[x] = if d >= 0 { v } else { f32::NAN };
        okrow[x] =
            (d >= 0 && lr.is_none_or(|m| lrcheck::consistent_subpixel(ridx, w, x, v, m))) as u8;
    }
}

/// The AVX-512 sweep of one stripe (row kernels of [`crate::avx512`]): per row the cost row and
/// the vertical paths; then the left→right path of this row together with the right→left path,
/// winner-take-all and right minima of the previous row, in one loop. Same results as
/// [`sweep_stripe`].
///
/// # Safety
/// The CPU must support AVX-512 F, BW, VBMI and VPOPCNTDQ; `crate::avx512::supports(ctx.dint)`.
#[cfg(target_arch = "x86_64")]
#[target_feature(
    enable = "avx512f,avx512bw,avx512vl,avx512vbmi,avx512vpopcntdq,avx2,popcnt,bmi1,bmi2"
)]
unsafe fn sweep_stripe_avx512(st: &mut Stripe, ctx: &Ctx, out: &mut [f32], ok: &mut [u8]) {
    use crate::avx512::{DownRow, Horiz, RowB, cost_row, down_row};
    let Ctx {
        w,
        ndisp,
        dint,
        p1,
        p2,
        uniq,
        lr,
        subpixel,
        grad_cap,
        paths,
        img_l,
        ..
    } = *ctx;
    let five = paths >= 5;
    let pw = census::padded_width(w);
    let Stripe {
        y0,
        y1,
        ys,
        census_l,
        census_r,
        grad_l: gray_l,
        grad_r: gray_r,
        cost,
        cost2,
        rrev,
        grev,
        sum,
        sum2,
        lt,
        ltl,
        ltr,
        m32,
        zero,
        ridx,
        best,
        sub,
        sa,
        sb,
        sc,
        ..
    } = st;
    let (y0, y1, ys) = (*y0, *y1, *ys);
    for buf in [&mut lt[0], &mut ltl[0], &mut ltr[0]] {
        reset_path(buf, dint);
    }
    let [mt, mtl, mtr] = m32;
    for m in [&mut mt[0], &mut mtl[0], &mut mtr[0]] {
        m.fill(0);
    }
    let zero: &[u16] = zero;
    let adaptive = ctx.p2_lut[255] != p2;
    let lut = if adaptive { Some(ctx.p2_lut32) } else { None };
    let hz = Horiz {
        w,
        ndisp,
        dint,
        p1,
        p2,
        p2_lut: lut,
        img: img_l,
        uniq,
        subpixel,
    };
    let img_row = |y: usize| (y + census::RY) * pw + census::RX;
    // rows alternate between the two cost / sum buffers
    let mut bufs = [(cost, sum), (cost2, sum2)];
    let track = lr.is_some();
    for y in ys..y1 {
        let output = y >= y0;
        let [b0, b1] = &mut bufs;
        let (a_buf, b_buf) = if (y - ys) % 2 == 0 {
            (b0, b1)
        } else {
            (b1, b0)
        };
        let cl = &census_l[(y - ys) * w..(y - ys + 1) * w];
        cost::reverse_row(&census_r[(y - ys) * w..(y - ys + 1) * w], rrev);
        // SAFETY (all kernel calls): AVX-512 F/BW/VBMI/VPOPCNTDQ by this function's contract,
        // `dint` supported.
        if grad_cap > 0 {
            cost::reverse_row_u8(&gray_r[(y - ys) * w..(y - ys + 1) * w], grev);
            let gl = &gray_l[(y - ys) * w..(y - ys + 1) * w];
            unsafe { cost_row::<true>(cl, rrev, gl, grev, grad_cap, ndisp, dint, a_buf.0) };
        } else {
            unsafe { cost_row::<false>(cl, rrev, &[], &[], 0, ndisp, dint, a_buf.0) };
        }
        let [lt_prev, lt_cur] = &mut *lt;
        let [ltl_prev, ltl_cur] = &mut *ltl;
        let [ltr_prev, ltr_cur] = &mut *ltr;
        let [mt_prev, mt_cur] = &mut *mt;
        let [mtl_prev, mtl_cur] = &mut *mtl;
        let [mtr_prev, mtr_cur] = &mut *mtr;
        let dr = DownRow {
            w,
            dint,
            cost: a_buf.0,
            prev: [lt_prev, ltl_prev, ltr_prev],
            prev_min: [mt_prev, mtl_prev, mtr_prev],
            out: [lt_cur, ltl_cur, ltr_cur],
            out_min: [mt_cur, mtl_cur, mtr_cur],
            zero,
            sum: a_buf.1,
            p1,
            p2,
            p2_lut: lut,
            img: img_l,
            img_row: img_row(y),
            pw,
        };
        if output {
            // this row's vertical and left→right paths with the previous row's right→left one
            let rb = (y > y0).then(|| RowB {
                cost: b_buf.0,
                sum: b_buf.1,
                img_row: img_row(y - 1),
                ridx: &mut ridx[..],
                best: &mut best[..],
                sa: &mut sa[..],
                sb: &mut sb[..],
                sc: &mut sc[..],
            });
            horiz_dispatch(&hz, Some(dr), rb, track, five);
        } else {
            // warm-up row: vertical paths only
            macro_rules! down {
                ($($k:literal),*) => {
                    match (dint.div_ceil(32), dint % 32 == 16, five) {
                        $(
                            ($k, false, false) => unsafe { down_row::<$k, false, false, false>(dr) },
                            ($k, false, true) => unsafe { down_row::<$k, false, false, true>(dr) },
                            ($k, true, false) => unsafe { down_row::<$k, true, false, false>(dr) },
                            ($k, true, true) => unsafe { down_row::<$k, true, false, true>(dr) },
                        )*
                        _ => unreachable!("dint {dint} not supported by the AVX-512 row kernels"),
                    }
                };
            }
            down!(1, 2, 3, 4, 5, 6, 7, 8);
        }
        std::mem::swap(lt_prev, lt_cur);
        std::mem::swap(ltl_prev, ltl_cur);
        std::mem::swap(ltr_prev, ltr_cur);
        std::mem::swap(mt_prev, mt_cur);
        std::mem::swap(mtl_prev, mtl_cur);
        std::mem::swap(mtr_prev, mtr_cur);
        if output && y > y0 {
            finish_row_avx512(w, y - 1 - y0, lr, best, sub, sa, sb, sc, ridx, out, ok);
        }
    }
    if y1 > y0 {
        let y = y1 - 1;
        let b_buf = if (y - ys) % 2 == 0 {
            &mut bufs[0]
        } else {
            &mut bufs[1]
        };
        let rb = RowB {
            cost: b_buf.0,
            sum: b_buf.1,
            img_row: img_row(y),
            ridx: &mut ridx[..],
            best: &mut best[..],
            sa: &mut sa[..],
            sb: &mut sb[..],
            sc: &mut sc[..],
        };
        horiz_dispatch(&hz, None, Some(rb), track, five);
        finish_row_avx512(w, y - y0, lr, best, sub, sa, sb, sc, ridx, out, ok);
    }
}

/// [`finish_row`] with the vectorised left–right verdicts of [`crate::avx512::finish_row`].
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn finish_row_avx512(
    w: usize,
    row: usize,
    lr: Option<u32>,
    best: &[i32],
    sub: &mut [f32],
    sa: &[u16],
    sb: &[u16],
    sc: &[u16],
    ridx: &[u16],
    out: &mut [f32],
    ok: &mut [u8],
) {
    for (((o, &a), &b), &c) in sub.iter_mut().zip(sa.iter()).zip(sb.iter()).zip(sc.iter()) {
        *o = wta::parabola(a, b, c);
    }
    let orow = &mut out[row * w..(row + 1) * w];
    let okrow = &mut ok[row * w..(row + 1) * w];
    // SAFETY: only reached from `sweep_stripe_avx512` (AVX-512 F/BW by its contract).
    let n = unsafe { crate::avx512::finish_row(w, lr, best, sub, ridx, orow, okrow) };
    for x in n..w {
        let d = best[x];
        let v = d as f32 + sub[x];
        orow[x] = if d >= 0 { v } else { f32::NAN };
        okrow[x] =
            (d >= 0 && lr.is_none_or(|m| lrcheck::consistent_subpixel(ridx, w, x, v, m))) as u8;
    }
}

/// [`crate::avx512::horiz_rows`] instantiated for `h.dint`, the rows present and the options.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn horiz_dispatch(
    h: &crate::avx512::Horiz,
    ra: Option<crate::avx512::DownRow>,
    rb: Option<crate::avx512::RowB>,
    track: bool,
    tr: bool,
) {
    use crate::avx512::{Horiz, horiz_rows};
    let dint = h.dint;
    let hz = Horiz { ..*h };
    let (a, b) = (ra.is_some(), rb.is_some());
    macro_rules! inst {
        ($k:literal, $t:literal) => {
            // SAFETY: only reached from `sweep_stripe_avx512`, whose contract covers the CPU
            // features and `dint`.
            match (a, b, track, tr) {
                (true, true, false, false) => unsafe {
                    horiz_rows::<$k, $t, true, true, false, false>(hz, ra, rb)
                },
                (true, true, false, true) => unsafe {
                    horiz_rows::<$k, $t, true, true, false, true>(hz, ra, rb)
                },
                (true, true, true, false) => unsafe {
                    horiz_rows::<$k, $t, true, true, true, false>(hz, ra, rb)
                },
                (true, true, true, true) => unsafe {
                    horiz_rows::<$k, $t, true, true, true, true>(hz, ra, rb)
                },
                (true, false, _, false) => unsafe {
                    horiz_rows::<$k, $t, true, false, false, false>(hz, ra, rb)
                },
                (true, false, _, true) => unsafe {
                    horiz_rows::<$k, $t, true, false, false, true>(hz, ra, rb)
                },
                (false, true, false, _) => unsafe {
                    horiz_rows::<$k, $t, false, true, false, false>(hz, ra, rb)
                },
                (false, true, true, _) => unsafe {
                    horiz_rows::<$k, $t, false, true, true, false>(hz, ra, rb)
                },
                (false, false, _, _) => {}
            }
        };
    }
    macro_rules! go {
        ($($k:literal),*) => {
            match (dint.div_ceil(32), dint % 32 == 16) {
                $(
                    ($k, false) => inst!($k, false),
                    ($k, true) => inst!($k, true),
                )*
                _ => unreachable!("dint {dint} not supported by the AVX-512 row kernels"),
            }
        };
    }
    go!(1, 2, 3, 4, 5, 6, 7, 8)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synth::random_dot_pair;

    fn within_1px(d: &[f32], gt: &[f32], mask: &[bool]) -> f64 {
        let (mut n, mut ok) = (0, 0);
        for ((&d, &g), &m) in d.iter().zip(gt).zip(mask) {
            if m {
                n += 1;
                ok += (d.is_finite() && (d - g).abs() <= 1.0) as usize;
            }
        }
        ok as f64 / n as f64
    }

    #[test]
    fn random_dot_pair_is_recovered_within_one_pixel() {
        let p = random_dot_pair(160, 120, 6, 17, (50, 120, 30, 90), 7);
        let mut m = SgmMatcher::new(p.width, p.height, 32, SgmParams::default()).unwrap();
        let mut d = vec![0f32; p.width * p.height];
        m.compute(&p.left, &p.right, &mut d).unwrap();
        let frac = within_1px(&d, &p.gt, &p.nonocc);
        assert!(
            frac >= 0.95,
            "only {:.1}% of non-occluded pixels within 1 px",
            frac * 100.0
        );
        // sub-pixel output stays near the integer truth inside the planes
        let centre = d[60 * p.width + 85];
        assert!((centre - 17.0).abs() < 0.5, "{centre}");
        // occluded pixels left of the foreground are mostly rejected or wrong, never panicking
        assert!(d.iter().all(|v| v.is_nan() || (0.0..32.0).contains(v)));
    }

    #[test]
    fn options_keep_the_random_dot_result() {
        let p = random_dot_pair(128, 96, 5, 14, (40, 100, 25, 75), 13);
        let variants = [
            SgmParams {
                smooth: true,
                ..SgmParams::default()
            },
            SgmParams {
                paths: 5,
                ..SgmParams::default()
            },
            SgmParams {
                grad_cap: 0,
                p2_alpha: 0,
                ..SgmParams::default()
            },
            SgmParams {
                subpixel: false,
                median: false,
                mask_saturated: false,
                ..SgmParams::default()
            },
            SgmParams {
                stripes: 3,
                stripe_overlap: 4,
                ..SgmParams::default()
            },
        ];
        for params in variants {
            let mut m = SgmMatcher::new(p.width, p.height, 32, params.clone()).unwrap();
            let mut d = vec![0f32; p.width * p.height];
            m.compute(&p.left, &p.right, &mut d).unwrap();
            let frac = within_1px(&d, &p.gt, &p.nonocc);
            assert!(frac >= 0.9, "{params:?}: {:.1}%", frac * 100.0);
        }
        assert!(
            SgmMatcher::new(
                64,
                32,
                16,
                SgmParams {
                    paths: 8,
                    ..SgmParams::default()
                }
            )
            .is_err()
        );
    }

    #[test]
    fn rgb_input_equals_gray_input_of_same_content() {
        let p = random_dot_pair(96, 64, 4, 9, (30, 70, 20, 50), 3);
        let rgb = |g: &[u8]| g.iter().flat_map(|&v| [v, v, v]).collect::<Vec<u8>>();
        let mut m = SgmMatcher::new(96, 64, 16, SgmParams::default()).unwrap();
        let (mut a, mut b) = (vec![0f32; 96 * 64], vec![0f32; 96 * 64]);
        m.compute(&p.left, &p.right, &mut a).unwrap();
        m.compute(&rgb(&p.left), &rgb(&p.right), &mut b).unwrap();
        assert!(a.iter().zip(&b).all(|(x, y)| x.to_bits() == y.to_bits()));
    }

    #[test]
    fn result_does_not_depend_on_threads_or_instruction_set() {
        let p = random_dot_pair(120, 90, 5, 12, (40, 90, 20, 70), 11);
        let run = |threads: usize, isa: Option<Isa>| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            let mut m = SgmMatcher::new(120, 90, 32, SgmParams::default()).unwrap();
            if let Some(i) = isa {
                m.set_isa(i);
            }
            let mut d = vec![0f32; 120 * 90];
            pool.install(|| m.compute(&p.left, &p.right, &mut d))
                .unwrap();
            d
        };
        let a = run(1, None);
        let b = run(2, None);
        let c = run(2, Some(Isa::Baseline));
        let e = run(1, Some(Isa::Avx2)); // ignored (= detected ISA) on CPUs without AVX2
        assert!(a.iter().zip(&b).all(|(x, y)| x.to_bits() == y.to_bits()));
        assert!(a.iter().zip(&c).all(|(x, y)| x.to_bits() == y.to_bits()));
        assert!(a.iter().zip(&e).all(|(x, y)| x.to_bits() == y.to_bits()));
    }

    #[test]
    fn bad_input_is_a_clear_error() {
        let p = SgmParams::default();
        assert!(matches!(
            SgmMatcher::new(64, 32, 0, p.clone()),
            Err(StereoError::BadDisparities { got: 0, .. })
        ));
        assert!(matches!(
            SgmMatcher::new(64, 32, 64, p.clone()),
            Err(StereoError::BadDisparities { .. })
        ));
        assert!(matches!(
            SgmMatcher::new(64, 32, 2000, p.clone()),
            Err(StereoError::BadDisparities { .. })
        ));
        assert!(matches!(
            SgmMatcher::new(1, 32, 1, p.clone()),
            Err(StereoError::ImageTooSmall { .. })
        ));
        let bad = SgmParams { p2: 1, ..p.clone() };
        assert!(matches!(
            SgmMatcher::new(64, 32, 16, bad),
            Err(StereoError::BadParam { name: "p2", .. })
        ));
        let bad = SgmParams {
            stripes: 0,
            ..p.clone()
        };
        assert!(matches!(
            SgmMatcher::new(64, 32, 16, bad),
            Err(StereoError::BadParam {
                name: "stripes",
                ..
            })
        ));
        let bad = SgmParams {
            speckle_range: f32::NAN,
            ..p.clone()
        };
        assert!(SgmMatcher::new(64, 32, 16, bad).is_err());

        let mut m = SgmMatcher::new(64, 32, 16, p).unwrap();
        let img = vec![0u8; 64 * 32];
        let mut out = vec![0f32; 64 * 32];
        // right image of another size (as a buffer of the wrong length)
        assert!(matches!(
            m.compute(&img, &img[..64 * 31], &mut out),
            Err(StereoError::BufferSize { which: "right", .. })
        ));
        assert!(matches!(
            m.compute(&vec![0u8; 3 * 64 * 32], &img, &mut out),
            Err(StereoError::ChannelMismatch { .. })
        ));
        assert!(matches!(
            m.compute(&img, &img, &mut out[1..]),
            Err(StereoError::OutputSize { .. })
        ));
    }

    #[test]
    fn saturated_and_nan_images_give_invalid_pixels_not_panics() {
        let (w, h) = (80, 40);
        let mut m = SgmMatcher::new(w, h, 16, SgmParams::default()).unwrap();
        let mut out = vec![0f32; w * h];
        // fully saturated pair: no texture, every disparity ties -> invalid
        let white = vec![255u8; w * h];
        m.compute(&white, &white, &mut out).unwrap();
        let valid: Vec<usize> = (0..w * h).filter(|&i| out[i].is_finite()).collect();
        assert!(
            valid.is_empty(),
            "flat images must not produce disparities: {:?}",
            &valid[..valid.len().min(20)]
        );
        // NaN-holed float images quantised for the matcher
        let p = random_dot_pair(w, h, 3, 8, (20, 60, 10, 30), 5);
        let mut lf: Vec<f32> = p.left.iter().map(|&v| v as f32 / 255.0).collect();
        let rf: Vec<f32> = p.right.iter().map(|&v| v as f32 / 255.0).collect();
        for v in lf.iter_mut().skip(200).take(400) {
            *v = f32::NAN;
        }
        lf[5] = f32::INFINITY;
        lf[6] = -3.0;
        let (mut l8, mut r8) = (vec![0u8; w * h], vec![0u8; w * h]);
        crate::census::quantize_unit_f32(&lf, &mut l8);
        crate::census::quantize_unit_f32(&rf, &mut r8);
        assert_eq!((l8[5], l8[6], l8[200]), (255, 0, 0));
        m.compute(&l8, &r8, &mut out).unwrap();
        assert!(out.iter().any(|v| v.is_nan()));
        assert!(out.iter().any(|v| v.is_finite()));
        // half saturated right image
        let mut r = p.right.clone();
        r[..w * h / 2].fill(255);
        m.compute(&p.left, &r, &mut out).unwrap();
        assert!(out.iter().all(|v| v.is_nan() || (0.0..16.0).contains(v)));
    }

    #[test]
    fn filters_only_remove_pixels() {
        let p = random_dot_pair(100, 60, 4, 10, (30, 80, 15, 45), 9);
        let raw = SgmParams {
            lr_max_diff: None,
            speckle_window: 0,
            median: false,
            ..SgmParams::default()
        };
        let filt = SgmParams {
            median: false,
            ..SgmParams::default()
        };
        let (mut a, mut b) = (vec![0f32; 6000], vec![0f32; 6000]);
        SgmMatcher::new(100, 60, 16, raw)
            .unwrap()
            .compute(&p.left, &p.right, &mut a)
            .unwrap();
        SgmMatcher::new(100, 60, 16, filt)
            .unwrap()
            .compute(&p.left, &p.right, &mut b)
            .unwrap();
        let nan = |v: &[f32]| v.iter().filter(|x| x.is_nan()).count();
        assert!(
            nan(&b) > nan(&a),
            "the left-right check removes the occluded band"
        );
        assert!(
            a.iter()
                .zip(&b)
                .all(|(x, y)| y.is_nan() || x.to_bits() == y.to_bits())
        );
    }
}

#[cfg(test)]
mod isa_tests {
    use super::*;
    use crate::synth::random_dot_pair;

    /// The AVX-512 row kernels (all chunk counts, with and without a 16-lane tail) against the
    /// baseline kernels, bit for bit.
    #[test]
    fn avx512_row_kernels_equal_baseline() {
        if Isa::detect() != Isa::Avx512 {
            return;
        }
        let mut p = random_dot_pair(300, 40, 4, 11, (60, 200, 10, 30), 21);
        // saturated and black plateaus, one of them touching the image border
        for y in 5..25 {
            for x in 0..40 {
                p.left[y * 300 + x] = 255;
                p.right[y * 300 + x] = 255;
            }
            for x in 230..290 {
                p.left[y * 300 + x] = 0;
            }
        }
        for (ndisp, params) in [
            (16, SgmParams::default()),
            (32, SgmParams::default()),
            (48, SgmParams::default()),
            (
                70,
                SgmParams {
                    paths: 5,
                    ..SgmParams::default()
                },
            ),
            (
                96,
                SgmParams {
                    lr_max_diff: None,
                    subpixel: false,
                    ..SgmParams::default()
                },
            ),
            (
                130,
                SgmParams {
                    p2_alpha: 0,
                    grad_cap: 0,
                    uniqueness_ratio: 15,
                    ..SgmParams::default()
                },
            ),
            (
                256,
                SgmParams {
                    paths: 5,
                    ..SgmParams::default()
                },
            ),
            (272, SgmParams::default()),
        ] {
            let run = |isa: Isa| {
                let mut m = SgmMatcher::new(p.width, p.height, ndisp, params.clone()).unwrap();
                m.set_isa(isa);
                let mut d = vec![0f32; p.width * p.height];
                m.compute(&p.left, &p.right, &mut d).unwrap();
                d
            };
            let a = run(Isa::Avx512);
            let b = run(Isa::Baseline);
            let c = run(Isa::Avx2);
            let same =
                |x: &[f32], y: &[f32]| x.iter().zip(y).all(|(u, v)| u.to_bits() == v.to_bits());
            assert!(same(&a, &b), "ndisp {ndisp}: AVX-512 differs from baseline");
            assert!(same(&c, &b), "ndisp {ndisp}: AVX2 differs from baseline");
            assert!(a.iter().any(|v| v.is_finite()));
        }
        // tiny and odd sizes (partial vectors everywhere)
        for (w, h, ndisp) in [(2, 2, 1), (5, 4, 4), (17, 9, 16), (70, 3, 33)] {
            let q = random_dot_pair(w, h, 1, 1.min(ndisp - 1), (0, w, 0, h), 5);
            let run = |isa: Isa| {
                let mut m = SgmMatcher::new(w, h, ndisp, SgmParams::default()).unwrap();
                m.set_isa(isa);
                let mut d = vec![0f32; w * h];
                m.compute(&q.left, &q.right, &mut d).unwrap();
                d
            };
            let (a, b) = (run(Isa::Avx512), run(Isa::Baseline));
            assert!(
                a.iter().zip(&b).all(|(u, v)| u.to_bits() == v.to_bits()),
                "{w}x{h}, {ndisp} disparities"
            );
        }
    }
}
