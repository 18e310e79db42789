//! The aggregation sweep of one horizontal stripe and the buffers it works in.
//!
//! A stripe sweeps its rows top to bottom, starting `stripe_overlap` rows above its first output
//! row so the vertical and diagonal paths are warmed up. Per row ([`sweep_stripe`]):
//! 1. [`cost_row`]: the census (+ gradient) cost row `[x][d]` (u8);
//! 2. [`down_pass`]: left→right, top→bottom, top-left and top-right paths in one pass over `x`,
//!    summed into the row's total cost;
//! 3. [`PathScratch::advance`]: this row's vertical paths become the next row's predecessors;
//! 4. [`back_pass`] (output rows only): the right→left path in a second pass, where each pixel's
//!    summed costs are complete and the winner, the parabola's three costs and the right-image
//!    minima are taken at once;
//! 5. [`finish_row`]: sub-pixel offsets, disparities and left–right verdicts of the row.
//!
//! With AVX-512 ([`sweep_stripe_avx512`]) the sweep is reorganised around the serial chains of
//! the two horizontal paths: the vertical paths and the left→right path of row `y` run in the
//! same loop as the right→left path of row `y - 1` (two independent chains per iteration), the
//! horizontal path vectors and the right-image minima stay in registers, and winner-take-all
//! runs in a separate loop over the completed row.

use crate::aggregate::{Pred, path_stride, reset_path, step_down, step_last};
#[cfg(target_arch = "x86_64")]
use crate::aggregate::{step_down_avx512, step_last_avx512};
use crate::census;
use crate::cost;
use crate::lrcheck;
use crate::wta;

/// The transformed image rows of a stripe: rows `ys..y1`, row-major, `w` per row. Each stripe
/// transforms its own warm-up rows, so the transform needs no barrier before the sweep.
#[derive(Debug, Clone)]
pub(crate) struct RowInputs {
    /// Census descriptors of the left image.
    pub census_l: Vec<u64>,
    /// Census descriptors of the right image.
    pub census_r: Vec<u64>,
    /// Clipped Sobel-x gradients of the left image (unused when `grad_cap` is 0).
    pub grad_l: Vec<u8>,
    /// Clipped Sobel-x gradients of the right image.
    pub grad_r: Vec<u8>,
}

/// The matching cost of the row being swept and the sum of its path costs, `[x][d]` with
/// `dint` disparities per pixel. The AVX-512 sweep alternates between the two of each (row `y`
/// and row `y - 1` are in flight together); the portable sweep uses the first ones only.
#[derive(Debug, Clone)]
pub(crate) struct CostScratch {
    /// Cost row (census Hamming distance, plus the gradient term).
    pub cost: Vec<u8>,
    /// Second cost row (AVX-512 sweep).
    pub cost2: Vec<u8>,
    /// The right census row reversed and padded by `dint` (so disparities index forwards).
    pub rrev: Vec<u64>,
    /// The right gradient row reversed and padded the same way.
    pub grev: Vec<u8>,
    /// Summed path costs of the row.
    pub sum: Vec<u16>,
    /// Second sum row (AVX-512 sweep).
    pub sum2: Vec<u16>,
}

/// The SGM path vectors (`path_stride(dint)` lanes per pixel) and their minima. The `[prev,
/// cur]` pairs hold the previous row's result and receive this row's.
#[derive(Debug, Clone)]
pub(crate) struct PathScratch {
    /// Top→bottom path, `[prev, cur]`, one vector per pixel of the row.
    pub lt: [Vec<u16>; 2],
    /// Top-left→bottom-right diagonal path.
    pub ltl: [Vec<u16>; 2],
    /// Top-right→bottom-left diagonal path (5-path mode).
    pub ltr: [Vec<u16>; 2],
    /// Per-pixel minimum of `lt` (the portable sweep).
    pub mt: [Vec<u16>; 2],
    /// Per-pixel minimum of `ltl`.
    pub mtl: [Vec<u16>; 2],
    /// Per-pixel minimum of `ltr`.
    pub mtr: [Vec<u16>; 2],
    /// The path minima of the AVX-512 kernels (`mt`, `mtl`, `mtr`), each duplicated into a `u32`.
    pub m32: [[Vec<u32>; 2]; 3],
    /// The horizontal path (left→right, then right→left): two pixel vectors used in turn, the
    /// previous pixel's and the current one's.
    pub lh: Vec<u16>,
    /// A reset path vector: the predecessor of pixels at the image border.
    pub zero: Vec<u16>,
}

impl PathScratch {
    /// Every sweep starts without predecessors: reset the `prev` vectors of the vertical paths
    /// and zero their minima.
    fn reset(&mut self, dint: usize) {
        for buf in [&mut self.lt[0], &mut self.ltl[0], &mut self.ltr[0]] {
            reset_path(buf, dint);
        }
        for m in [&mut self.mt[0], &mut self.mtl[0], &mut self.mtr[0]] {
            m.fill(0);
        }
    }

    /// The row just aggregated becomes the predecessor of the next one.
    fn advance(&mut self) {
        for p in [&mut self.lt, &mut self.ltl, &mut self.ltr] {
            p.swap(0, 1);
        }
        for m in [&mut self.mt, &mut self.mtl, &mut self.mtr] {
            m.swap(0, 1);
        }
    }
}

/// Winner-take-all results of one output row, and the right-image minima of the left–right
/// check. `x`-indexed vectors are `w` long; the right-image ones `w + dint` (indexed from the
/// right end).
#[derive(Debug, Clone)]
pub(crate) struct RowWinners {
    /// Lowest total cost seen so far per right-image pixel.
    pub rmin: Vec<u16>,
    /// Disparity of that lowest cost (`u16::MAX` = none).
    pub ridx: Vec<u16>,
    /// Winning integer disparity per pixel, -1 where not unique.
    pub best: Vec<i32>,
    /// Sub-pixel offset per pixel.
    pub sub: Vec<f32>,
    /// Summed costs at `best - 1`, `best`, `best + 1` (0 where no parabola is fitted).
    pub sa: Vec<u16>,
    pub sb: Vec<u16>,
    pub sc: Vec<u16>,
}

/// Per-stripe rows and buffers.
#[derive(Debug, Clone)]
pub(crate) struct Stripe {
    /// First output row.
    pub y0: usize,
    /// One past the last output row.
    pub y1: usize,
    /// First aggregated row (`y0 - overlap`, clamped).
    pub ys: usize,
    pub rows: RowInputs,
    pub costs: CostScratch,
    pub paths: PathScratch,
    pub winners: RowWinners,
    /// Byte planes of the census transform and of the saturation mask (`max(8 w, 512)` bytes).
    pub planes: Vec<u8>,
}

impl Stripe {
    pub fn new(y0: usize, y1: usize, ys: usize, w: usize, dint: usize) -> Self {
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
            rows: RowInputs {
                census_l: vec![0; (y1 - ys) * w],
                census_r: vec![0; (y1 - ys) * w],
                grad_l: vec![0; (y1 - ys) * w],
                grad_r: vec![0; (y1 - ys) * w],
            },
            costs: CostScratch {
                cost: vec![0; w * dint],
                cost2: vec![0; w * dint],
                rrev: vec![0; w + dint],
                grev: vec![0; w + dint],
                sum: vec![0; w * dint],
                sum2: vec![0; w * dint],
            },
            paths: PathScratch {
                lt: [path(), path()],
                ltl: [path(), path()],
                ltr: [path(), path()],
                mt: [vec![0; w], vec![0; w]],
                mtl: [vec![0; w], vec![0; w]],
                mtr: [vec![0; w], vec![0; w]],
                m32: std::array::from_fn(|_| [vec![0; w], vec![0; w]]),
                lh,
                zero,
            },
            winners: RowWinners {
                rmin: vec![u16::MAX; w + dint],
                ridx: vec![u16::MAX; w + dint],
                best: vec![-1; w],
                sub: vec![0.0; w],
                sa: vec![0; w],
                sb: vec![0; w],
                sc: vec![0; w],
            },
            planes: vec![0; (8 * w).max(512)],
        }
    }
}

/// Read-only inputs of a stripe sweep.
#[derive(Clone, Copy)]
pub(crate) struct Ctx<'a> {
    /// Image width.
    pub w: usize,
    /// Disparities searched (`0..ndisp`).
    pub ndisp: usize,
    /// `ndisp` rounded up to the vector width: disparities stored per pixel.
    pub dint: usize,
    /// Small and (constant) large penalty.
    pub p1: u16,
    pub p2: u16,
    /// Uniqueness margin (%).
    pub uniq: u32,
    /// Left–right tolerance (pixels), `None` = no check.
    pub lr: Option<u32>,
    pub subpixel: bool,
    /// Gradient clip; 0 = census only.
    pub grad_cap: u8,
    /// 4 or 5 paths.
    pub paths: u8,
    /// The padded left image (adaptive P2 reads its intensity steps).
    pub img_l: &'a [u8],
    /// Large penalty by intensity step `0..=255`.
    pub p2_lut: &'a [u16; 256],
    /// The same, duplicated into both halves of a `u32` (AVX-512 kernels).
    pub p2_lut32: &'a [u32; 256],
}

/// What the row steps of [`sweep_stripe`] derive once from the [`Ctx`].
#[derive(Clone, Copy)]
struct Shape {
    /// P2 depends on the intensity step between neighbours.
    adaptive: bool,
    /// Five paths (with the top-right diagonal).
    five: bool,
    /// The 512-bit path kernels apply (`W512` and `dint % 32 == 0`).
    w512: bool,
    /// Row stride of the padded image.
    pw: usize,
    /// Lanes per pixel of a path vector.
    ds: usize,
}

/// Sweep one stripe top to bottom (`X86V`: only from the AVX2 / AVX-512 wrappers, enables the
/// explicit-intrinsics reductions; `W512`: only from the AVX-512 wrapper); `out` receives the
/// stripe's output rows (winner-take-all disparities, NaN where not unique), `ok` whether each
/// passed the left–right check.
#[inline(always)]
pub(crate) fn sweep_stripe<const X86V: bool, const W512: bool>(
    st: &mut Stripe,
    ctx: &Ctx,
    out: &mut [f32],
    ok: &mut [u8],
) {
    let shape = Shape {
        adaptive: ctx.p2_lut[255] != ctx.p2,
        five: ctx.paths >= 5,
        w512: W512 && cfg!(target_arch = "x86_64") && ctx.dint.is_multiple_of(32),
        pw: census::padded_width(ctx.w),
        ds: path_stride(ctx.dint),
    };
    let Stripe {
        y0,
        y1,
        ys,
        rows,
        costs,
        paths,
        winners,
        ..
    } = st;
    let (y0, y1, ys) = (*y0, *y1, *ys);
    paths.reset(ctx.dint);
    for y in ys..y1 {
        let output = y >= y0;
        cost_row::<W512>(ctx, rows, y - ys, costs);
        down_pass(ctx, &shape, y, output, &costs.cost, &mut costs.sum, paths);
        paths.advance();
        if !output {
            continue;
        }
        back_pass::<X86V>(ctx, &shape, y, &costs.cost, &mut costs.sum, paths, winners);
        finish_row(ctx.w, y - y0, ctx.lr, winners, out, ok);
    }
}

/// Step 1: the cost row of stripe row `r` into `c.cost` (AVX-512 kernel with `W512`).
#[inline(always)]
fn cost_row<const W512: bool>(ctx: &Ctx, rows: &RowInputs, r: usize, c: &mut CostScratch) {
    let Ctx {
        w,
        ndisp,
        dint,
        grad_cap,
        ..
    } = *ctx;
    let CostScratch {
        cost, rrev, grev, ..
    } = c;
    let cl = &rows.census_l[r * w..(r + 1) * w];
    let cr = &rows.census_r[r * w..(r + 1) * w];
    cost::reverse_row(cr, rrev);
    if grad_cap > 0 {
        cost::reverse_row_u8(&rows.grad_r[r * w..(r + 1) * w], grev);
        let gl = &rows.grad_l[r * w..(r + 1) * w];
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
}

/// Large penalties of the top, top-left, top-right and left neighbours of image row `y`, pixel
/// `x`: by intensity step when adaptive, else `p2` for all.
#[inline(always)]
fn down_penalties(ctx: &Ctx, shape: &Shape, y: usize, x: usize) -> [u16; 4] {
    if !shape.adaptive {
        return [ctx.p2; 4];
    }
    let (img_l, p2_lut, pw) = (ctx.img_l, ctx.p2_lut, shape.pw);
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
}

/// Step 2: the vertical, diagonal and left→right paths of image row `y` in one pass over `x`,
/// from the `prev` path vectors into the `cur` ones, their sum into `sum` (summed only on
/// output rows; warm-up rows only carry the paths on).
#[inline(always)]
fn down_pass(
    ctx: &Ctx,
    shape: &Shape,
    y: usize,
    output: bool,
    cost: &[u8],
    sum: &mut [u16],
    paths: &mut PathScratch,
) {
    let Ctx { w, dint, p1, .. } = *ctx;
    let Shape { five, w512, ds, .. } = *shape;
    let PathScratch {
        lt,
        ltl,
        ltr,
        mt,
        mtl,
        mtr,
        lh,
        zero,
        ..
    } = paths;
    let zero: &[u16] = zero;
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
        let p2s = down_penalties(ctx, shape, y, x);
        let (pr, or) = ([pt, ptl, ptr], [ot, otl, otr]);
        let m = if w512 {
            #[cfg(target_arch = "x86_64")]
            // SAFETY: `w512` is only true for `W512`, which is only instantiated from the
            // AVX-512 wrapper, which runs only after the CPU reported AVX-512 F/BW; `w512` also
            // requires dint % 32 == 0.
            unsafe {
                match (output, five) {
                    (true, true) => step_down_avx512::<true, true>(c, pr, ph, or, oh, s, p1, p2s),
                    (false, true) => step_down_avx512::<false, true>(c, pr, ph, or, oh, s, p1, p2s),
                    (true, false) => step_down_avx512::<true, false>(c, pr, ph, or, oh, s, p1, p2s),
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
}

/// Step 4: the right→left path of output row `y`, completing each pixel's summed costs; takes
/// the winner with the uniqueness test, the three costs of the sub-pixel parabola and, with the
/// left–right check, the right-image minima.
#[inline(always)]
fn back_pass<const X86V: bool>(
    ctx: &Ctx,
    shape: &Shape,
    y: usize,
    cost: &[u8],
    sum: &mut [u16],
    paths: &mut PathScratch,
    win: &mut RowWinners,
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
        img_l,
        p2_lut,
        ..
    } = *ctx;
    let Shape {
        adaptive,
        w512,
        pw,
        ds,
        ..
    } = *shape;
    let PathScratch { lh, zero, .. } = paths;
    let zero: &[u16] = zero;
    let RowWinners {
        rmin,
        ridx,
        best,
        sa,
        sb,
        sc,
        ..
    } = win;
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
            // SAFETY: as for `step_down_avx512` in `down_pass`.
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
}

/// Step 5: sub-pixel offsets, output disparities and left–right verdicts of output row `row`.
#[inline(always)]
fn finish_row(
    w: usize,
    row: usize,
    lr: Option<u32>,
    win: &mut RowWinners,
    out: &mut [f32],
    ok: &mut [u8],
) {
    let RowWinners {
        ridx,
        best,
        sub,
        sa,
        sb,
        sc,
        ..
    } = win;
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
pub(crate) unsafe fn sweep_stripe_avx512(
    st: &mut Stripe,
    ctx: &Ctx,
    out: &mut [f32],
    ok: &mut [u8],
) {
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
        rows:
            RowInputs {
                census_l,
                census_r,
                grad_l: gray_l,
                grad_r: gray_r,
            },
        costs:
            CostScratch {
                cost,
                cost2,
                rrev,
                grev,
                sum,
                sum2,
            },
        paths:
            PathScratch {
                lt,
                ltl,
                ltr,
                m32,
                zero,
                ..
            },
        winners:
            RowWinners {
                ridx,
                best,
                sub,
                sa,
                sb,
                sc,
                ..
            },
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
            // SAFETY: the CPU features and `dint` are this kernel dispatch's contract (above).
            unsafe { cost_row::<true>(cl, rrev, gl, grev, grad_cap, ndisp, dint, a_buf.0) };
        } else {
            // SAFETY: the CPU features and `dint` are this kernel dispatch's contract (above).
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
                            // SAFETY: the CPU features and `dint` are this kernel dispatch's contract (above).
                            ($k, false, false) => unsafe { down_row::<$k, false, false, false>(dr) },
                            // SAFETY: the CPU features and `dint` are this kernel dispatch's contract (above).
                            ($k, false, true) => unsafe { down_row::<$k, false, false, true>(dr) },
                            // SAFETY: the CPU features and `dint` are this kernel dispatch's contract (above).
                            ($k, true, false) => unsafe { down_row::<$k, true, false, false>(dr) },
                            // SAFETY: the CPU features and `dint` are this kernel dispatch's contract (above).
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
                // SAFETY: the CPU features and `dint` are this kernel dispatch's contract (above).
                (true, true, false, false) => unsafe {
                    horiz_rows::<$k, $t, true, true, false, false>(hz, ra, rb)
                },
                // SAFETY: the CPU features and `dint` are this kernel dispatch's contract (above).
                (true, true, false, true) => unsafe {
                    horiz_rows::<$k, $t, true, true, false, true>(hz, ra, rb)
                },
                // SAFETY: the CPU features and `dint` are this kernel dispatch's contract (above).
                (true, true, true, false) => unsafe {
                    horiz_rows::<$k, $t, true, true, true, false>(hz, ra, rb)
                },
                // SAFETY: the CPU features and `dint` are this kernel dispatch's contract (above).
                (true, true, true, true) => unsafe {
                    horiz_rows::<$k, $t, true, true, true, true>(hz, ra, rb)
                },
                // SAFETY: the CPU features and `dint` are this kernel dispatch's contract (above).
                (true, false, _, false) => unsafe {
                    horiz_rows::<$k, $t, true, false, false, false>(hz, ra, rb)
                },
                // SAFETY: the CPU features and `dint` are this kernel dispatch's contract (above).
                (true, false, _, true) => unsafe {
                    horiz_rows::<$k, $t, true, false, false, true>(hz, ra, rb)
                },
                // SAFETY: the CPU features and `dint` are this kernel dispatch's contract (above).
                (false, true, false, _) => unsafe {
                    horiz_rows::<$k, $t, false, true, false, false>(hz, ra, rb)
                },
                // SAFETY: the CPU features and `dint` are this kernel dispatch's contract (above).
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
