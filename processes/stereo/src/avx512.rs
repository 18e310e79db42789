//! AVX-512 row kernels of the matcher (x86_64 only, selected at run time with [`crate::Isa`]).
//!
//! Bit-identical to the portable per-pixel kernels of [`crate::aggregate`] and [`crate::cost`];
//! what differs is where the state lives. The horizontal paths are serial in `x`: keeping their
//! path vectors in registers (neighbour disparities `d±1` by lane permutes instead of unaligned
//! reloads of the vector just stored, which defeat store-to-load forwarding) shortens the
//! dependency chain per pixel to the step plus one horizontal minimum. The right-image minima
//! of the left–right check are a sliding window in registers too, shifted by one lane per pixel.
//! [`horiz_rows`] runs the vertical paths and the left→right path of one row in the same loop as
//! the right→left path of the row before, so two independent chains overlap, and takes the
//! winners in a separate loop. Also here: the cost row ([`cost_row`]), the census transform
//! ([`census_rows`]), the saturation mask ([`saturated_rows`]) and the vectorised left–right
//! verdicts ([`finish_row`]).
//!
//! Disparities are handled as `K` chunks of 32 `u16` lanes; with `TAIL` the last chunk has only
//! 16 real lanes (`dint = 32 K - 16`), its upper lanes are held at `u16::MAX`, which is what the
//! guard lane after the last disparity holds in the portable kernels.

#![cfg(target_arch = "x86_64")]

use std::arch::x86_64::*;

/// Largest number of 32-lane chunks the row kernels are instantiated for.
pub const MAX_CHUNKS: usize = 8;

/// Whether the row kernels handle `dint` internal disparities.
pub fn supports(dint: usize) -> bool {
    dint.is_multiple_of(16) && dint > 0 && dint <= 32 * MAX_CHUNKS
}

const fn idx_lo() -> [u16; 32] {
    let mut a = [0u16; 32];
    a[0] = 32 + 31;
    let mut i = 1;
    while i < 32 {
        a[i] = (i - 1) as u16;
        i += 1;
    }
    a
}
const fn idx_hi() -> [u16; 32] {
    let mut a = [0u16; 32];
    let mut i = 0;
    while i < 31 {
        a[i] = (i + 1) as u16;
        i += 1;
    }
    a[31] = 32;
    a
}
const fn near_table() -> [[u16; 32]; 36] {
    let mut t = [[0u16; 32]; 36];
    let mut r = 0;
    while r < 35 {
        let rel = r as i32 - 1;
        let mut l = 0;
        while l < 32 {
            let d = l as i32 - rel;
            if d >= -1 && d <= 1 {
                t[r][l] = u16::MAX;
            }
            l += 1;
        }
        r += 1;
    }
    t
}
const fn iota() -> [u16; 32] {
    let mut a = [0u16; 32];
    let mut i = 0;
    while i < 32 {
        a[i] = i as u16;
        i += 1;
    }
    a
}
/// Byte `8j + k` of the result takes byte `8k + j` of the packed popcounts (see `cost_row`).
const fn idx_transpose() -> [u8; 64] {
    let mut a = [0u8; 64];
    let mut i = 0;
    while i < 64 {
        a[i] = (8 * (i % 8) + i / 8) as u8;
        i += 1;
    }
    a
}
static IDX_LO: [u16; 32] = idx_lo();
static IDX_HI: [u16; 32] = idx_hi();
static IOTA: [u16; 32] = iota();
static IDX_T: [u8; 64] = idx_transpose();
static ZERO32: [u32; 1] = [0];
/// Per `rel + 1` (`rel` = winner − first disparity of a chunk, −1..=33; 35 = none): `u16::MAX`
/// in the lanes within one disparity of the winner.
static NEAR: [[u16; 32]; 36] = near_table();

/// Lanes 16..32 are padding in a tail chunk.
const PAD: __mmask32 = 0xFFFF_0000;
const REAL_TAIL: __mmask32 = 0x0000_FFFF;

#[inline(always)]
unsafe fn ld_idx(a: &[u16; 32]) -> __m512i {
    // SAFETY: 64 readable bytes.
    unsafe { _mm512_loadu_si512(a.as_ptr() as *const _) }
}

/// Minimum of the 32 lanes, in lane 0 of an `xmm` (from `phminposuw`).
#[inline(always)]
unsafe fn hmin_x(v: __m512i) -> __m128i {
    // SAFETY: AVX-512 F/BW by the caller's target features.
    unsafe {
        let y = _mm256_min_epu16(_mm512_castsi512_si256(v), _mm512_extracti64x4_epi64::<1>(v));
        let x = _mm_min_epu16(_mm256_castsi256_si128(y), _mm256_extracti128_si256::<1>(y));
        _mm_minpos_epu16(x)
    }
}
#[inline(always)]
unsafe fn hmin_s(v: __m512i) -> u16 {
    // SAFETY: as `hmin_x`.
    unsafe { _mm_cvtsi128_si32(hmin_x(v)) as u16 }
}
#[inline(always)]
unsafe fn hmin_b(v: __m512i) -> __m512i {
    // SAFETY: as `hmin_x`.
    unsafe { _mm512_broadcastw_epi16(hmin_x(v)) }
}

/// The SGM step of one chunk: `cpm + min(same, lo + p1, hi + p1, thr)` where `cpm = cost -
/// prev_min` (wrapping, so equal to the portable `cost + (m - prev_min)`).
#[inline(always)]
unsafe fn step(
    lo: __m512i,
    same: __m512i,
    hi: __m512i,
    cpm: __m512i,
    thr: __m512i,
    p1: __m512i,
) -> __m512i {
    // SAFETY: AVX-512 BW by the caller's target features.
    unsafe {
        let m = _mm512_min_epu16(
            _mm512_min_epu16(same, _mm512_adds_epu16(lo, p1)),
            _mm512_min_epu16(_mm512_adds_epu16(hi, p1), thr),
        );
        _mm512_add_epi16(cpm, m)
    }
}

/// The costs of a pixel as `K` chunks (`c` points at the pixel's first cost byte). (Storing
/// full groups of 64 interleaved, so that an and / a shift split them without a shuffle,
/// measured slower.)
#[inline(always)]
unsafe fn ld_costs<const K: usize, const TAIL: bool>(c: *const u8) -> [__m512i; K] {
    // SAFETY: the pixel has `dint` bytes; a tail chunk reads only its 16.
    unsafe {
        let mut cv = [_mm512_setzero_si512(); K];
        for (k, v) in cv.iter_mut().enumerate() {
            *v = if TAIL && k == K - 1 {
                _mm512_cvtepu8_epi16(_mm256_zextsi128_si256(_mm_loadu_si128(
                    c.add(32 * k) as *const _
                )))
            } else {
                _mm512_cvtepu8_epi16(_mm256_loadu_si256(c.add(32 * k) as *const _))
            };
        }
        cv
    }
}

#[inline(always)]
unsafe fn ld16<const K: usize, const TAIL: bool>(p: *const u16, k: usize) -> __m512i {
    // SAFETY: caller guarantees the real lanes are readable; a tail chunk masks the rest.
    unsafe {
        if TAIL && k == K - 1 {
            _mm512_maskz_loadu_epi16(REAL_TAIL, p as *const _)
        } else {
            _mm512_loadu_si512(p as *const _)
        }
    }
}

#[inline(always)]
unsafe fn st16<const K: usize, const TAIL: bool>(p: *mut u16, k: usize, v: __m512i) {
    // SAFETY: caller guarantees the real lanes are writable; a tail chunk masks the rest.
    unsafe {
        if TAIL && k == K - 1 {
            _mm512_mask_storeu_epi16(p as *mut _, REAL_TAIL, v)
        } else {
            _mm512_storeu_si512(p as *mut _, v)
        }
    }
}

/// Force the padding lanes of a tail chunk to `u16::MAX`.
#[inline(always)]
unsafe fn pad<const K: usize, const TAIL: bool>(k: usize, v: __m512i) -> __m512i {
    // SAFETY: AVX-512 BW by the caller's target features.
    unsafe {
        if TAIL && k == K - 1 {
            _mm512_mask_mov_epi16(v, PAD, _mm512_set1_epi16(-1))
        } else {
            v
        }
    }
}

/// One vertical / diagonal path of one pixel: steps the guard-layout predecessor `prev`
/// (`dint + 2` lanes) into `out`, returns the new vectors. `pmin` points at the predecessor's
/// minimum (duplicated `u32`). The neighbour disparities are unaligned reloads here: the
/// predecessor was stored a row earlier, and lane permutes (as in [`horiz`]) measured slower,
/// the kernels being bound by the shuffle port rather than by loads.
#[inline(always)]
unsafe fn vert<const K: usize, const TAIL: bool>(
    prev: *const u16,
    pmin: *const u32,
    p2: __m512i,
    cv: &[__m512i; K],
    vp1: __m512i,
    out: *mut u16,
) -> [__m512i; K] {
    // SAFETY: `prev` and `out` have `dint + 2` lanes; tail chunks are masked.
    unsafe {
        let pm = _mm512_set1_epi32(*pmin as i32);
        let thr = _mm512_adds_epu16(pm, p2);
        let mut r = [_mm512_setzero_si512(); K];
        for k in 0..K {
            let p = prev.add(32 * k);
            let lo = ld16::<K, TAIL>(p, k);
            let same = ld16::<K, TAIL>(p.add(1), k);
            let hi = ld16::<K, TAIL>(p.add(2), k);
            let v = pad::<K, TAIL>(k, step(lo, same, hi, _mm512_sub_epi16(cv[k], pm), thr, vp1));
            st16::<K, TAIL>(out.add(32 * k + 1), k, v);
            r[k] = v;
        }
        r
    }
}

/// Register-held horizontal path: one step from `h` (its minimum broadcast in `hm`).
#[inline(always)]
unsafe fn horiz<const K: usize, const TAIL: bool>(
    h: &[__m512i; K],
    hm: __m512i,
    p2: __m512i,
    cv: &[__m512i; K],
    vp1: __m512i,
) -> [__m512i; K] {
    // SAFETY: AVX-512 BW by the caller's target features.
    unsafe {
        let ones = _mm512_set1_epi16(-1);
        let (il, ih) = (ld_idx(&IDX_LO), ld_idx(&IDX_HI));
        let thr = _mm512_adds_epu16(hm, p2);
        let mut r = [_mm512_setzero_si512(); K];
        for k in 0..K {
            let below = if k == 0 { ones } else { h[k - 1] };
            let above = if k + 1 == K { ones } else { h[k + 1] };
            let lo = _mm512_permutex2var_epi16(h[k], il, below);
            let hi = _mm512_permutex2var_epi16(h[k], ih, above);
            r[k] = pad::<K, TAIL>(k, step(lo, h[k], hi, _mm512_sub_epi16(cv[k], hm), thr, vp1));
        }
        r
    }
}

#[inline(always)]
unsafe fn min_all<const K: usize>(v: &[__m512i; K]) -> __m512i {
    // SAFETY: AVX-512 BW by the caller's target features.
    unsafe {
        let mut m = v[0];
        for x in &v[1..] {
            m = _mm512_min_epu16(m, *x);
        }
        m
    }
}

/// Initial horizontal path: zeros, padding lanes `u16::MAX`.
#[inline(always)]
unsafe fn h_zero<const K: usize, const TAIL: bool>() -> [__m512i; K] {
    // SAFETY: AVX-512 BW by the caller's target features.
    unsafe {
        let mut h = [_mm512_setzero_si512(); K];
        for (k, v) in h.iter_mut().enumerate() {
            *v = pad::<K, TAIL>(k, *v);
        }
        h
    }
}

/// Inputs of [`down_row`] for one image row.
pub struct DownRow<'a> {
    pub w: usize,
    pub dint: usize,
    /// Cost row `[x][dint]`.
    pub cost: &'a [u8],
    /// Previous-row path vectors (t, tl, tr; guard layout, `dint + 2` lanes per pixel).
    pub prev: [&'a [u16]; 3],
    /// Previous-row path minima, each duplicated into both halves of a `u32`.
    pub prev_min: [&'a [u32]; 3],
    pub out: [&'a mut [u16]; 3],
    pub out_min: [&'a mut [u32]; 3],
    /// Guard-layout zero predecessor (`dint + 2` lanes).
    pub zero: &'a [u16],
    /// Sum row `[x][dint]`, set to t + tl (+ tr) when `SUM`.
    pub sum: &'a mut [u16],
    pub p1: u16,
    pub p2: u16,
    /// Adaptive-P2 look-up table (indexed by the intensity step, each penalty duplicated into
    /// both halves of a `u32`) or `None` for constant `p2`.
    pub p2_lut: Option<&'a [u32; 256]>,
    /// Padded left image and the index of pixel (x = 0) of this row in it.
    pub img: &'a [u8],
    pub img_row: usize,
    pub pw: usize,
}

/// The top→bottom, top-left and (`TR`) top-right paths of one row, with the same results as
/// per-pixel `aggregate::step_down` calls; (`SUM`) sets the sum row to their sum. These paths
/// depend only on the previous row, so the loop has no serial chain.
///
/// # Safety
/// The CPU must support AVX-512 F, BW and VBMI; `r.dint == 32 K - 16 TAIL`.
#[target_feature(enable = "avx512f,avx512bw,avx512vl,avx512vbmi,avx2,popcnt,bmi1,bmi2")]
pub unsafe fn down_row<const K: usize, const TAIL: bool, const SUM: bool, const TR: bool>(
    r: DownRow,
) {
    let (w, dint) = (r.w, r.dint);
    let d = DownPtrs::new::<K, TAIL, TR>(r);
    // SAFETY: AVX-512 by contract; `DownPtrs::new` checked the buffer lengths.
    unsafe {
        let vp1 = _mm512_set1_epi16(d.p1 as i16);
        for x in 0..w {
            let (_, acc) = down_pixel::<K, TAIL, TR>(&d, x, vp1);
            if SUM {
                let s = d.sum.add(x * dint);
                for k in 0..K {
                    st16::<K, TAIL>(s.add(32 * k), k, acc[k]);
                }
            }
        }
    }
}

/// [`DownRow`] as checked raw pointers.
struct DownPtrs<'a> {
    w: usize,
    dint: usize,
    cost: *const u8,
    prev: [*const u16; 3],
    prev_min: [*const u32; 3],
    out: [*mut u16; 3],
    out_min: [*mut u32; 3],
    zero: *const u16,
    sum: *mut u16,
    p1: u16,
    p2: u16,
    p2_lut: Option<&'a [u32; 256]>,
    img: *const u8,
    img_row: usize,
    pw: usize,
}

impl<'a> DownPtrs<'a> {
    #[inline(always)]
    fn new<const K: usize, const TAIL: bool, const TR: bool>(r: DownRow<'a>) -> Self {
        let DownRow {
            w,
            dint,
            cost,
            prev,
            prev_min,
            out,
            out_min,
            zero,
            sum,
            p1,
            p2,
            p2_lut,
            img,
            img_row,
            pw,
        } = r;
        let ds = dint + 2;
        assert!(dint == 32 * K - if TAIL { 16 } else { 0 });
        assert!(cost.len() >= w * dint && sum.len() >= w * dint && zero.len() >= ds);
        for i in 0..3 {
            if i < 2 || TR {
                assert!(prev[i].len() >= w * ds && out[i].len() >= w * ds);
                assert!(prev_min[i].len() >= w && out_min[i].len() >= w);
            }
        }
        assert!(img_row > pw && img_row + w < img.len());
        let [o0, o1, o2] = out;
        let [m0, m1, m2] = out_min;
        Self {
            w,
            dint,
            cost: cost.as_ptr(),
            prev: prev.map(|p| p.as_ptr()),
            prev_min: prev_min.map(|p| p.as_ptr()),
            out: [o0.as_mut_ptr(), o1.as_mut_ptr(), o2.as_mut_ptr()],
            out_min: [m0.as_mut_ptr(), m1.as_mut_ptr(), m2.as_mut_ptr()],
            zero: zero.as_ptr(),
            sum: sum.as_mut_ptr(),
            p1,
            p2,
            p2_lut,
            img: img.as_ptr(),
            img_row,
            pw,
        }
    }
}

/// The vertical paths of pixel `x`: returns its costs and the sum t + tl (+ tr).
///
/// # Safety
/// AVX-512 F/BW; `x < d.w`.
#[inline(always)]
unsafe fn down_pixel<const K: usize, const TAIL: bool, const TR: bool>(
    d: &DownPtrs,
    x: usize,
    vp1: __m512i,
) -> ([__m512i; K], [__m512i; K]) {
    let (w, dint) = (d.w, d.dint);
    let ds = dint + 2;
    // SAFETY: within the lengths checked by `DownPtrs::new`.
    unsafe {
        let cv = ld_costs::<K, TAIL>(d.cost.add(x * dint));
        let [p2t, p2tl, p2tr] = match d.p2_lut {
            Some(lut) => {
                let ri = d.img_row + x;
                let i0 = *d.img.add(ri);
                let f = |j: usize| {
                    _mm512_set1_epi32(*lut.get_unchecked(i0.abs_diff(*d.img.add(j)) as usize) as i32)
                };
                [f(ri - d.pw), f(ri - d.pw - 1), f(ri - d.pw + 1)]
            }
            None => [_mm512_set1_epi16(d.p2 as i16); 3],
        };
        let vt = vert::<K, TAIL>(
            d.prev[0].add(x * ds),
            d.prev_min[0].add(x),
            p2t,
            &cv,
            vp1,
            d.out[0].add(x * ds),
        );
        *d.out_min[0].add(x) = hmin_s(min_all(&vt)) as u32 * 0x1_0001;
        let (ptlp, mtlv) = if x > 0 {
            (d.prev[1].add((x - 1) * ds), d.prev_min[1].add(x - 1))
        } else {
            (d.zero, ZERO32.as_ptr())
        };
        let vtl = vert::<K, TAIL>(ptlp, mtlv, p2tl, &cv, vp1, d.out[1].add(x * ds));
        *d.out_min[1].add(x) = hmin_s(min_all(&vtl)) as u32 * 0x1_0001;
        let mut acc = [_mm512_setzero_si512(); K];
        for k in 0..K {
            acc[k] = _mm512_adds_epu16(vt[k], vtl[k]);
        }
        if TR {
            let (ptrp, mtrv) = if x + 1 < w {
                (d.prev[2].add((x + 1) * ds), d.prev_min[2].add(x + 1))
            } else {
                (d.zero, ZERO32.as_ptr())
            };
            let vtr = vert::<K, TAIL>(ptrp, mtrv, p2tr, &cv, vp1, d.out[2].add(x * ds));
            *d.out_min[2].add(x) = hmin_s(min_all(&vtr)) as u32 * 0x1_0001;
            for k in 0..K {
                acc[k] = _mm512_adds_epu16(acc[k], vtr[k]);
            }
        }
        (cv, acc)
    }
}

/// Row `b` of [`horiz_rows`]: its right→left path completes its sum row, then winner-take-all.
pub struct RowB<'a> {
    pub cost: &'a [u8],
    pub sum: &'a mut [u16],
    /// Index of pixel (x = 0) of this row in the padded left image.
    pub img_row: usize,
    /// Right-image winners, indexed `w - 1 - xr` (written for every `xr` when `TRACK`).
    pub ridx: &'a mut [u16],
    /// Per pixel: winner (-1 = not unique) and the parabola inputs.
    pub best: &'a mut [i32],
    pub sa: &'a mut [u16],
    pub sb: &'a mut [u16],
    pub sc: &'a mut [u16],
}

/// Shared inputs of [`horiz_rows`].
pub struct Horiz<'a> {
    pub w: usize,
    pub ndisp: usize,
    pub dint: usize,
    pub p1: u16,
    pub p2: u16,
    pub p2_lut: Option<&'a [u32; 256]>,
    pub img: &'a [u8],
    pub uniq: u32,
    pub subpixel: bool,
}

/// Two rows at a time, so that their serial chains overlap: the vertical paths (as
/// [`down_row`]) and the left→right path of row `a` (`A`), and in the same loop the right→left
/// path of the previous row `b` (`B`) fused with winner-take-all, uniqueness and (`TRACK`) the
/// right-image minima.
/// Same results as per-pixel `aggregate::step_down` / `aggregate::step_last` calls.
///
/// # Safety
/// The CPU must support AVX-512 F, BW and VBMI; `h.dint == 32 K - 16 TAIL`.
#[target_feature(enable = "avx512f,avx512bw,avx512vl,avx512vbmi,avx2,popcnt,bmi1,bmi2")]
pub unsafe fn horiz_rows<
    const K: usize,
    const TAIL: bool,
    const A: bool,
    const B: bool,
    const TRACK: bool,
    const TR: bool,
>(
    h: Horiz,
    ra: Option<DownRow>,
    rb: Option<RowB>,
) {
    let Horiz {
        w,
        ndisp,
        dint,
        p1,
        p2,
        p2_lut,
        img,
        uniq,
        subpixel,
    } = h;
    assert!(dint == 32 * K - if TAIL { 16 } else { 0 });
    let da = match ra {
        Some(r) if A => Some(DownPtrs::new::<K, TAIL, TR>(r)),
        _ => {
            assert!(!A);
            None
        }
    };
    let (cb, sbp, ib, ridx, best, psa, psb, psc) = match rb {
        Some(r) if B => {
            assert!(r.cost.len() >= w * dint && r.sum.len() >= w * dint);
            assert!(r.img_row + w < img.len());
            assert!(r.ridx.len() >= w && r.best.len() >= w);
            assert!(r.sa.len() >= w && r.sb.len() >= w && r.sc.len() >= w);
            (
                r.cost.as_ptr(),
                r.sum.as_mut_ptr(),
                r.img_row,
                r.ridx.as_mut_ptr(),
                r.best.as_mut_ptr(),
                r.sa.as_mut_ptr(),
                r.sb.as_mut_ptr(),
                r.sc.as_mut_ptr(),
            )
        }
        _ => {
            assert!(!B);
            let n = std::ptr::null_mut();
            (std::ptr::null(), n, 0, n, std::ptr::null_mut(), n, n, n)
        }
    };
    // SAFETY: AVX-512 by contract; every access is within the lengths asserted above.
    unsafe {
        let vp1 = _mm512_set1_epi16(p1 as i16);
        let ones = _mm512_set1_epi16(-1);
        let ih = ld_idx(&IDX_HI);
        let (mut ha, mut hma) = (h_zero::<K, TAIL>(), _mm512_setzero_si512());
        let (mut hb, mut hmb) = (h_zero::<K, TAIL>(), _mm512_setzero_si512());
        let mut rm = [ones; K];
        let mut ri = [ones; K];
        let p2c = _mm512_set1_epi16(p2 as i16);
        let p2_at = |i: usize, j: usize| match p2_lut {
            Some(lut) => _mm512_set1_epi32(
                *lut.get_unchecked(img.get_unchecked(i).abs_diff(*img.get_unchecked(j)) as usize)
                    as i32,
            ),
            None => p2c,
        };
        for i in 0..w {
            if A && let Some(d) = &da {
                let x = i;
                let (cv, acc) = down_pixel::<K, TAIL, TR>(d, x, vp1);
                let ia = d.img_row;
                ha = horiz::<K, TAIL>(&ha, hma, p2_at(ia + x, ia + x - 1), &cv, vp1);
                hma = hmin_b(min_all(&ha));
                let s = d.sum.add(x * dint);
                for k in 0..K {
                    st16::<K, TAIL>(s.add(32 * k), k, _mm512_adds_epu16(acc[k], ha[k]));
                }
            }
            if B {
                let x = w - 1 - i;
                let cv = ld_costs::<K, TAIL>(cb.add(x * dint));
                hb = horiz::<K, TAIL>(&hb, hmb, p2_at(ib + x, ib + x + 1), &cv, vp1);
                hmb = hmin_b(min_all(&hb));
                let lim = x.min(ndisp - 1);
                let s = sbp.add(x * dint);
                let mut sm = [ones; K];
                let mut bv = ones;
                for k in 0..K {
                    let sv = _mm512_adds_epu16(ld16::<K, TAIL>(s.add(32 * k), k), hb[k]);
                    st16::<K, TAIL>(s.add(32 * k), k, sv);
                    // lanes beyond `lim` count as MAX (tail padding lanes already are)
                    sm[k] = if lim >= 32 * k + 31 {
                        sv
                    } else if lim < 32 * k {
                        ones
                    } else {
                        _mm512_mask_mov_epi16(ones, _bzhi_u32(!0, (lim + 1 - 32 * k) as u32), sv)
                    };
                    bv = _mm512_min_epu16(bv, sm[k]);
                }
                if TRACK {
                    let d0 = ld_idx(&IOTA);
                    for k in 0..K {
                        let d = _mm512_add_epi16(d0, _mm512_set1_epi16((32 * k) as i16));
                        ri[k] =
                            _mm512_mask_mov_epi16(ri[k], _mm512_cmplt_epu16_mask(sm[k], rm[k]), d);
                        rm[k] = _mm512_min_epu16(sm[k], rm[k]);
                    }
                    // lane 0 (right pixel x - 0) is final; slide the window by one disparity
                    *ridx.add(w - 1 - x) = _mm_cvtsi128_si32(_mm512_castsi512_si128(ri[0])) as u16;
                    for k in 0..K {
                        let (an, bn) = if k + 1 == K {
                            (ones, ones)
                        } else {
                            (rm[k + 1], ri[k + 1])
                        };
                        rm[k] = _mm512_permutex2var_epi16(rm[k], ih, an);
                        ri[k] = _mm512_permutex2var_epi16(ri[k], ih, bn);
                    }
                }
            }
        }
        if B {
            // winner-take-all of row b, now that its sums are complete: independent per pixel,
            // so out of the serial loop above
            for x in 0..w {
                let lim = x.min(ndisp - 1);
                let s = sbp.add(x * dint);
                let mut sm = [ones; K];
                let mut bv = ones;
                for k in 0..K {
                    let sv = ld16::<K, TAIL>(s.add(32 * k), k);
                    sm[k] = if lim >= 32 * k + 31 {
                        sv
                    } else if lim < 32 * k {
                        ones
                    } else {
                        _mm512_mask_mov_epi16(ones, _bzhi_u32(!0, (lim + 1 - 32 * k) as u32), sv)
                    };
                    bv = _mm512_min_epu16(bv, sm[k]);
                }
                // winner: lowest disparity of the lowest cost
                let bx = hmin_x(bv);
                let best_cost = _mm_cvtsi128_si32(bx) as u16;
                let vb = _mm512_broadcastw_epi16(bx);
                let mut best_d = 0usize;
                for k in (0..K).rev() {
                    let eq = _mm512_cmpeq_epi16_mask(sm[k], vb);
                    if eq != 0 {
                        best_d = 32 * k + eq.trailing_zeros() as usize;
                    }
                }
                // best cost further than one disparity from the winner
                let mut sec = ones;
                for k in 0..K {
                    let rel = best_d as isize - 32 * k as isize;
                    let row = if (-1..=33).contains(&rel) {
                        (rel + 1) as usize
                    } else {
                        35
                    };
                    let near = _mm512_loadu_si512(NEAR.as_ptr().add(row) as *const _);
                    sec = _mm512_min_epu16(sec, _mm512_or_si512(sm[k], near));
                }
                let second = hmin_s(sec);
                let unique = second == u16::MAX
                    || (second as u32) * (100 - uniq.min(99)) > (best_cost as u32) * 100;
                *best.add(x) = if unique { best_d as i32 } else { -1 };
                let [a, b, c] = if subpixel && unique && best_d > 0 && best_d < lim {
                    [*s.add(best_d - 1), *s.add(best_d), *s.add(best_d + 1)]
                } else {
                    [0; 3]
                };
                *psa.add(x) = a;
                *psb.add(x) = b;
                *psc.add(x) = c;
            }
        }
    }
}

/// Census (+ truncated gradient difference when `AD`) cost row, equal to
/// [`crate::cost::census_ad_cost_row`]: 64 disparities per step, eight `vpopcntq` results
/// packed into one vector with shifts and put in disparity order with one `vpermb`.
///
/// # Safety
/// The CPU must support AVX-512 F, BW, VBMI and VPOPCNTDQ.
#[target_feature(
    enable = "avx512f,avx512bw,avx512vl,avx512vbmi,avx512vpopcntdq,avx2,popcnt,bmi1,bmi2"
)]
pub unsafe fn cost_row<const AD: bool>(
    left: &[u64],
    rrev: &[u64],
    gl: &[u8],
    grev: &[u8],
    trunc: u8,
    ndisp: usize,
    dint: usize,
    cost: &mut [u8],
) {
    let w = left.len();
    assert!(rrev.len() >= w + dint && cost.len() >= w * dint && dint.is_multiple_of(16));
    assert!(!AD || (gl.len() >= w && grev.len() >= w + dint));
    // SAFETY: AVX-512 by contract; the reads of `rrev`/`grev` end before `base + dint <= w -
    // 1 + dint` (masked beyond the pixel's `dint` lanes), the stores within the pixel's lanes.
    unsafe {
        let it = _mm512_loadu_si512(IDX_T.as_ptr() as *const _);
        let vtr = _mm512_set1_epi8(trunc as i8);
        let oor = _mm512_set1_epi8(crate::cost::OUT_OF_RANGE_COST as i8);
        for x in 0..w {
            let base = w - 1 - x;
            let cl = _mm512_set1_epi64(*left.get_unchecked(x) as i64);
            let g = _mm512_set1_epi8(if AD { *gl.get_unchecked(x) as i8 } else { 0 });
            let lim = x.min(ndisp - 1);
            let mut o = 0;
            while o < dint {
                let n = (dint - o).min(64);
                let groups = n / 8;
                let rp = rrev.as_ptr().add(base + o);
                let pc = |j: usize| {
                    _mm512_popcnt_epi64(_mm512_xor_si512(
                        cl,
                        _mm512_loadu_si512(rp.add(8 * j) as *const _),
                    ))
                };
                let q = if n == 64 {
                    // all eight groups, branch-free
                    let t0 = _mm512_ternarylogic_epi64::<0xFE>(
                        pc(0),
                        _mm512_slli_epi64::<8>(pc(1)),
                        _mm512_slli_epi64::<16>(pc(2)),
                    );
                    let t1 = _mm512_ternarylogic_epi64::<0xFE>(
                        _mm512_slli_epi64::<24>(pc(3)),
                        _mm512_slli_epi64::<32>(pc(4)),
                        _mm512_slli_epi64::<40>(pc(5)),
                    );
                    let t2 = _mm512_ternarylogic_epi64::<0xFE>(
                        _mm512_slli_epi64::<48>(pc(6)),
                        _mm512_slli_epi64::<56>(pc(7)),
                        t0,
                    );
                    _mm512_or_si512(t1, t2)
                } else {
                    let mut q = pc(0);
                    for j in 1..groups {
                        q = _mm512_or_si512(
                            q,
                            _mm512_sllv_epi64(pc(j), _mm512_set1_epi64(8 * j as i64)),
                        );
                    }
                    q
                };
                let mut v = _mm512_permutexvar_epi8(it, q);
                let m: __mmask64 = if n == 64 { !0 } else { (1u64 << n) - 1 };
                if AD {
                    let gv = _mm512_maskz_loadu_epi8(m, grev.as_ptr().add(base + o) as *const _);
                    let ad = _mm512_or_si512(_mm512_subs_epu8(g, gv), _mm512_subs_epu8(gv, g));
                    v = _mm512_adds_epu8(v, _mm512_min_epu8(ad, vtr));
                }
                if lim + 1 < o + n {
                    // lanes i with o + i > lim get the out-of-range cost
                    let far: __mmask64 = if lim < o { !0 } else { !0u64 << (lim - o + 1) };
                    v = _mm512_mask_mov_epi8(v, far, oor);
                }
                _mm512_mask_storeu_epi8(cost.as_mut_ptr().add(x * dint + o) as *mut _, m, v);
                o += n;
            }
        }
    }
}

/// Output disparities (`best + sub`, NaN where `best < 0`) and left–right verdicts of one row,
/// equal to the matcher's scalar loop: a pixel passes when the right pixel `x - floor(v)` or
/// `x - ceil(v)` maps back within `max_diff` (`lr = None`: every valid pixel passes).
///
/// # Safety
/// The CPU must support AVX-512 F and BW.
#[target_feature(enable = "avx512f,avx512bw,avx512vl,avx2")]
pub unsafe fn finish_row(
    w: usize,
    lr: Option<u32>,
    best: &[i32],
    sub: &[f32],
    ridx: &[u16],
    orow: &mut [f32],
    okrow: &mut [u8],
) -> usize {
    assert!(best.len() >= w && sub.len() >= w && orow.len() >= w && okrow.len() >= w);
    assert!(ridx.len() > w);
    let n = w / 16 * 16;
    // SAFETY: AVX-512 by contract; loads and stores of `x..x+16 <= n <= w`; the gathers read
    // `ridx[j..j+2]` for `j <= w - 1` (asserted `ridx.len() > w`).
    unsafe {
        let iota = _mm512_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15);
        let nan = _mm512_set1_ps(f32::NAN);
        let wm1 = _mm512_set1_epi32(w as i32 - 1);
        let lo16 = _mm512_set1_epi32(0xFFFF);
        let m = _mm512_set1_epi32(lr.unwrap_or(0).min(i32::MAX as u32) as i32);
        let one = _mm512_set1_epi32(1);
        let mut x = 0;
        while x < n {
            let xv = _mm512_add_epi32(iota, _mm512_set1_epi32(x as i32));
            let b = _mm512_loadu_si512(best.as_ptr().add(x) as *const _);
            let valid = _mm512_cmpge_epi32_mask(b, _mm512_setzero_si512());
            let v = _mm512_add_ps(_mm512_cvtepi32_ps(b), _mm512_loadu_ps(sub.as_ptr().add(x)));
            _mm512_storeu_ps(
                orow.as_mut_ptr().add(x),
                _mm512_mask_blend_ps(valid, nan, v),
            );
            let ok = if lr.is_some() {
                let zero = _mm512_setzero_ps();
                let check = |r: __m512| {
                    let dd = _mm512_cvttps_epi32(_mm512_max_ps(r, zero));
                    let inr = valid & _mm512_cmple_epi32_mask(dd, xv);
                    let j = _mm512_sub_epi32(wm1, _mm512_sub_epi32(xv, dd));
                    let g = _mm512_mask_i32gather_epi32::<2>(
                        _mm512_setzero_si512(),
                        inr,
                        j,
                        ridx.as_ptr() as *const _,
                    );
                    let rd = _mm512_and_si512(g, lo16);
                    inr & _mm512_cmpneq_epi32_mask(rd, lo16)
                        & _mm512_cmple_epi32_mask(_mm512_abs_epi32(_mm512_sub_epi32(rd, dd)), m)
                };
                let lo = _mm512_roundscale_ps::<{ _MM_FROUND_TO_NEG_INF | _MM_FROUND_NO_EXC }>(v);
                let hi = _mm512_roundscale_ps::<{ _MM_FROUND_TO_POS_INF | _MM_FROUND_NO_EXC }>(v);
                check(lo) | check(hi)
            } else {
                valid
            };
            let okv = _mm512_maskz_mov_epi32(ok, one);
            _mm_storeu_si128(
                okrow.as_mut_ptr().add(x) as *mut _,
                _mm512_cvtepi32_epi8(okv),
            );
            x += 16;
        }
    }
    n
}

/// Census descriptors of image rows `y0..y1`, equal to [`crate::census::census_rows`]: per
/// 64-pixel block the eight byte planes stay in registers (one compare-into-mask and a masked
/// increment per neighbour), then they are transposed into `u64`s with gathers and `vpermb`.
/// `scratch` needs 512 bytes.
///
/// # Safety
/// The CPU must support AVX-512 F, BW and VBMI.
#[target_feature(enable = "avx512f,avx512bw,avx512vl,avx512vbmi,avx2")]
pub unsafe fn census_rows(
    padded: &[u8],
    centres: &[u8],
    w: usize,
    y0: usize,
    y1: usize,
    scratch: &mut [u8],
    out: &mut [u64],
) {
    use crate::census::{BITS, RX, RY, padded_width};
    let pw = padded_width(w);
    assert!(padded.len() >= (y1 + 2 * RY) * pw && centres.len() >= (y1 + 2 * RY) * pw);
    assert!(y1 >= y0 && out.len() >= (y1 - y0) * w && scratch.len() >= 512);
    let offs = census_offsets();
    // SAFETY: AVX-512 by contract; every load is masked to the row's `w` pixels of the padded
    // rows `y..y + 2 RY` (asserted above), stores are within `out` and `scratch`.
    unsafe {
        let it = _mm512_loadu_si512(IDX_T.as_ptr() as *const _);
        let m1 = _mm512_set1_epi8(-1);
        let gidx = _mm512_setr_epi64(0, 64, 128, 192, 256, 320, 384, 448);
        let sp = scratch.as_mut_ptr();
        for y in y0..y1 {
            let crow = centres.as_ptr().add((y + RY) * pw + RX);
            let orow = out.as_mut_ptr().add((y - y0) * w);
            let mut xb = 0;
            while xb < w {
                let n = (w - xb).min(64);
                let mask: __mmask64 = if n == 64 { !0 } else { (1u64 << n) - 1 };
                let c = _mm512_maskz_loadu_epi8(mask, crow.add(xb) as *const _);
                for g in 0..8 {
                    let mut p = _mm512_setzero_si512();
                    for &(dy, dx) in
                        &offs[(g * 8).min(BITS as usize)..(g * 8 + 8).min(BITS as usize)]
                    {
                        let nb = _mm512_maskz_loadu_epi8(
                            mask,
                            padded.as_ptr().add((y + dy) * pw + dx + xb) as *const _,
                        );
                        let bit = _mm512_cmplt_epu8_mask(nb, c);
                        p = _mm512_add_epi8(p, p);
                        p = _mm512_mask_sub_epi8(p, bit, p, m1);
                    }
                    _mm512_storeu_si512(sp.add(64 * g) as *mut _, p);
                }
                for j in 0..n.div_ceil(8) {
                    let z = _mm512_i64gather_epi64::<1>(gidx, sp.add(8 * j) as *const _);
                    let t = _mm512_permutexvar_epi8(it, z);
                    let px = (n - 8 * j).min(8);
                    _mm512_mask_storeu_epi64(
                        orow.add(xb + 8 * j) as *mut _,
                        ((1u32 << px) - 1) as u8,
                        t,
                    );
                }
                xb += n;
            }
        }
    }
}

/// Offsets (dy, dx) of the census neighbours in bit order (as in [`crate::census`]).
fn census_offsets() -> [(usize, usize); crate::census::BITS as usize] {
    use crate::census::{BITS, RX, RY};
    let mut out = [(0usize, 0usize); BITS as usize];
    let mut k = 0;
    for dy in 0..2 * RY + 1 {
        for dx in 0..2 * RX + 1 {
            if !(dy == RY && dx == RX) {
                out[k] = (dy, dx);
                k += 1;
            }
        }
    }
    out
}

/// [`crate::refine::invalidate_saturated_rows`] with bit masks: per 64 columns, the 7 rows'
/// compare masks (== 255, == 0) are and-ed, then 7 neighbouring bits by shifts.
///
/// # Safety
/// The CPU must support AVX-512 F and BW.
#[target_feature(enable = "avx512f,avx512bw,avx512vl,avx2,bmi1,bmi2")]
pub unsafe fn saturated_rows(padded: &[u8], w: usize, y0: usize, y1: usize, out: &mut [f32]) {
    use crate::census::{RX, RY, padded_width};
    const R: usize = 3;
    let pw = padded_width(w);
    let cols = w + 2 * R; // window columns of the row
    assert!(y1 >= y0 && out.len() >= (y1 - y0) * w);
    assert!(padded.len() >= (y1 + RY + R) * pw);
    // SAFETY: AVX-512 by contract; loads are masked to the `cols` window columns of rows
    // `y + RY - R ..= y + RY + R` (asserted above); stores are masked to the row's `w` pixels.
    unsafe {
        let (v255, v0) = (_mm512_set1_epi8(-1), _mm512_setzero_si512());
        let nan = _mm512_set1_ps(f32::NAN);
        // masks of window columns `c0..c0+64` (column 0 = image column -R)
        let masks = |y: usize, c0: usize| -> (u64, u64) {
            if c0 >= cols {
                return (0, 0);
            }
            let n = (cols - c0).min(64);
            let lm: __mmask64 = if n == 64 { !0 } else { (1u64 << n) - 1 };
            let first = (y + RY - R) * pw + RX - R + c0;
            let (mut a, mut b) = (lm, lm);
            for yy in 0..=2 * R {
                let v =
                    _mm512_maskz_loadu_epi8(lm, padded.as_ptr().add(first + yy * pw) as *const _);
                a &= _mm512_cmpeq_epi8_mask(v, v255);
                b &= _mm512_cmpeq_epi8_mask(v, v0);
            }
            (a, b)
        };
        for y in y0..y1 {
            let o = out.as_mut_ptr().add((y - y0) * w);
            let (mut a_lo, mut b_lo) = masks(y, 0);
            let mut xb = 0;
            while xb < w {
                let (a_hi, b_hi) = masks(y, xb + 64);
                // bit x of `win` <=> window columns x..x+6 all set
                let win = |lo: u64, hi: u64| -> u64 {
                    let m = (lo as u128) | ((hi as u128) << 64);
                    let t = m & (m >> 1);
                    let t = t & (t >> 2);
                    (t & (t >> 3)) as u64
                };
                let bad = win(a_lo, a_hi) | win(b_lo, b_hi);
                let n = (w - xb).min(64);
                let bad = if n == 64 {
                    bad
                } else {
                    bad & ((1u64 << n) - 1)
                };
                for q in 0..n.div_ceil(16) {
                    let k = (bad >> (16 * q)) as u16;
                    if k != 0 {
                        _mm512_mask_storeu_ps(o.add(xb + 16 * q), k, nan);
                    }
                }
                (a_lo, b_lo) = (a_hi, b_hi);
                xb += 64;
            }
        }
    }
}
