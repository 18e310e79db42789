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
//! The stripe sweep and its buffers are in `sweep` (private), the run-time choice of the
//! instruction set in [`crate::isa`].

use crate::aggregate::LANES;
use crate::census;
use crate::error::StereoError;
use crate::isa;
pub use crate::isa::Isa;
use crate::speckle::{SpeckleWorkspace, filter_speckles_band};
use crate::sweep::{Ctx, Stripe};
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
    /// Rows per stripe (the last one may have fewer).
    rows_per_stripe: usize,
    padded: Padded,
    stripes: Vec<Stripe>,
    speckle: Vec<SpeckleWorkspace>,
    maps: FrameMaps,
    p2: P2Table,
}

/// The input pair with replicated borders, as the census transform reads it
/// (`census::padded_width(w) x census::padded_height(h)` bytes each).
#[derive(Debug, Clone)]
struct Padded {
    /// Left image, gray.
    left: Vec<u8>,
    /// Right image, gray.
    right: Vec<u8>,
    /// Census centre pixels of the left image when `smooth` ([1 2 1]-smoothed `left`).
    cen_l: Vec<u8>,
    /// The same for the right image.
    cen_r: Vec<u8>,
    /// Scratch of the smoothing.
    tmp: Vec<u8>,
}

/// Whole-frame maps passed from the sweep to the filters (`w * h` each).
#[derive(Debug, Clone)]
struct FrameMaps {
    /// Winner-take-all disparities (NaN where not unique), before the filters.
    disp: Vec<f32>,
    /// Sortable keys of `disp` for the median.
    keys: Vec<u32>,
    /// 1 where the left–right check passed.
    lr_ok: Vec<u8>,
}

/// The large penalty by intensity step between neighbours: `max(p1, p2·α/(α+ΔI))`, or `p2`.
#[derive(Debug, Clone)]
struct P2Table {
    /// Indexed by `ΔI` in `0..=255`.
    lut: Box<[u16; 256]>,
    /// `lut` duplicated into both halves of a `u32` (AVX-512 kernels).
    lut32: Box<[u32; 256]>,
}

impl P2Table {
    fn new(params: &SgmParams) -> Self {
        let lut: Box<[u16; 256]> = Box::new(std::array::from_fn(|di| {
            let (p1, p2, a) = (params.p1 as u32, params.p2 as u32, params.p2_alpha as u32);
            if a == 0 {
                p2 as u16
            } else {
                (p2 * a / (a + di as u32)).max(p1) as u16
            }
        }));
        let lut32 = Box::new(std::array::from_fn(|i| lut[i] as u32 * 0x1_0001));
        Self { lut, lut32 }
    }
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
        Ok(Self {
            width,
            height,
            ndisp: num_disparities,
            dint,
            isa: Isa::detect(),
            rows_per_stripe,
            padded: Padded {
                left: vec![0; plen],
                right: vec![0; plen],
                cen_l: vec![0; plen],
                cen_r: vec![0; plen],
                tmp: vec![0; plen],
            },
            stripes,
            speckle,
            maps: FrameMaps {
                disp: vec![0.0; width * height],
                keys: vec![0; width * height],
                lr_ok: vec![0; width * height],
            },
            p2: P2Table::new(&params),
            params,
        })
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
        if isa.is_available() {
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
        self.pad_inputs(left, cl, right, cr);
        self.sweep_stripes();
        self.filter_stripes(out);
        Ok(())
    }

    /// Replicated-border copies of the pair (and their smoothed census centres).
    fn pad_inputs(&mut self, left: &[u8], cl: usize, right: &[u8], cr: usize) {
        let (w, h) = (self.width, self.height);
        let p = &mut self.padded;
        census::pad_replicate(left, cl, w, h, &mut p.left);
        census::pad_replicate(right, cr, w, h, &mut p.right);
        if self.params.smooth {
            p.cen_l.copy_from_slice(&p.left);
            p.cen_r.copy_from_slice(&p.right);
            census::smooth_121(&mut p.cen_l, w, h, &mut p.tmp);
            census::smooth_121(&mut p.cen_r, w, h, &mut p.tmp);
        }
    }

    /// Per stripe, in parallel: census transform (and gradients) of its rows and warm-up rows,
    /// then the sweep: winner-take-all disparities (NaN where not unique) into `maps.disp`,
    /// their sortable keys for the median, and the left-right verdicts.
    fn sweep_stripes(&mut self) {
        let (w, isa) = (self.width, self.isa);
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
            img_l: &self.padded.left,
            p2_lut: &self.p2.lut,
            p2_lut32: &self.p2.lut32,
        };
        let median = self.params.median;
        let (pad_l, pad_r) = (&self.padded.left, &self.padded.right);
        let (cen_l, cen_r) = if self.params.smooth {
            (&self.padded.cen_l, &self.padded.cen_r)
        } else {
            (pad_l, pad_r)
        };
        let grad_cap = self.params.grad_cap;
        self.maps
            .disp
            .par_chunks_mut(chunk)
            .zip(self.maps.keys.par_chunks_mut(chunk))
            .zip(self.maps.lr_ok.par_chunks_mut(chunk))
            .zip(self.stripes.par_iter_mut())
            .for_each(|(((o, k), ok), st)| {
                let (ys, y1) = (st.ys, st.y1);
                let rows = &mut st.rows;
                isa::census_rows(
                    isa,
                    pad_l,
                    cen_l,
                    w,
                    ys,
                    y1,
                    &mut st.planes,
                    &mut rows.census_l,
                );
                isa::census_rows(
                    isa,
                    pad_r,
                    cen_r,
                    w,
                    ys,
                    y1,
                    &mut st.planes,
                    &mut rows.census_r,
                );
                if grad_cap > 0 {
                    census::sobel_x_rows(pad_l, w, ys, y1, grad_cap, &mut rows.grad_l);
                    census::sobel_x_rows(pad_r, w, ys, y1, grad_cap, &mut rows.grad_r);
                }
                isa::stripe(isa, st, &ctx, o, ok);
                if median {
                    crate::refine::to_keys(o, k);
                }
            });
    }

    /// Per stripe, in parallel: median (it sees the map before the left-right check removes
    /// pixels, so its windows rarely contain holes), then the left-right and saturation masks,
    /// then the speckle filter (regions crossing a stripe boundary are kept).
    fn filter_stripes(&mut self, out: &mut [f32]) {
        let (w, h, isa) = (self.width, self.height, self.isa);
        let chunk = self.rows_per_stripe * w;
        let median = self.params.median;
        let FrameMaps {
            disp: src,
            keys,
            lr_ok,
        } = &self.maps;
        let pad_l = &self.padded.left;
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
                    isa::median_rows(isa, keys, src, w, h, st.y0, st.y1, o);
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
                    isa::saturated_rows(isa, pad_l, w, st.y0, st.y1, &mut st.planes, o);
                }
                if win > 0 {
                    let rows = o.len() / w;
                    filter_speckles_band(o, w, rows, win, range, i > 0, i < last, ws);
                }
            });
    }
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
