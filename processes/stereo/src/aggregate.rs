//! Semi-global cost aggregation along one path: the SGM recurrence
//!
//! `L(p, d) = C(p, d) + min(L(p-r, d), L(p-r, d±1) + P1, min_k L(p-r, k) + P2) - min_k L(p-r, k)`
//!
//! in saturating `u16` arithmetic, 16 disparities per chunk so the compiler emits one
//! 256-bit vector operation per step. Path buffers hold `dint + 2` lanes per pixel: a guard lane
//! of `u16::MAX` before and after the `dint` disparities, so `d-1` and `d+1` need no branch.

/// Disparities processed per vector chunk; the internal disparity count is a multiple of it.
pub const LANES: usize = 16;

/// Lanes per pixel in a path buffer (`dint` plus the two guards).
pub const fn path_stride(dint: usize) -> usize {
    dint + 2
}

/// Fill a path buffer with zeros (the state "no predecessor") and `u16::MAX` guards.
pub fn reset_path(buf: &mut [u16], dint: usize) {
    for px in buf.chunks_exact_mut(path_stride(dint)) {
        px.fill(0);
        px[0] = u16::MAX;
        px[dint + 1] = u16::MAX;
    }
}

/// One SGM step for one pixel. `prev` and `out` are `dint+2`-lane path vectors (guards included),
/// `prev_min` the minimum of `prev`'s disparity lanes, `cost` and `sum` have `dint` lanes.
/// Writes `out`, sets (`FIRST`) or saturating-adds the result into `sum`, returns `min_d out`.
#[inline(always)]
pub fn path_step<const FIRST: bool>(
    cost: &[u8],
    prev: &[u16],
    prev_min: u16,
    p1: u16,
    p2: u16,
    out: &mut [u16],
    sum: &mut [u16],
) -> u16 {
    let n = cost.len() / LANES;
    let thr = prev_min.saturating_add(p2);
    let mut mn = [u16::MAX; LANES];
    for ch in 0..n {
        let o = ch * LANES;
        let pv = &prev[o..o + LANES + 2];
        let cv = &cost[o..o + LANES];
        let ov = &mut out[o + 1..o + 1 + LANES];
        let sv = &mut sum[o..o + LANES];
        for l in 0..LANES {
            let m = pv[l + 1]
                .min(pv[l].saturating_add(p1))
                .min(pv[l + 2].saturating_add(p1))
                .min(thr);
            // m >= prev_min by construction, so the subtraction never wraps.
            let v = (cv[l] as u16).wrapping_add(m.wrapping_sub(prev_min));
            ov[l] = v;
            sv[l] = if FIRST { v } else { sv[l].saturating_add(v) };
            mn[l] = mn[l].min(v);
        }
    }
    let mut m = u16::MAX;
    for v in mn {
        m = m.min(v);
    }
    m
}

#[cfg(test)]
mod tests {
    use super::*;

    fn reference(cost: &[u8], prev: &[u16], p1: u16, p2: u16) -> Vec<u16> {
        let d = cost.len();
        let pm = *prev.iter().min().unwrap() as u32;
        (0..d)
            .map(|k| {
                let mut m = prev[k] as u32;
                if k > 0 {
                    m = m.min(prev[k - 1] as u32 + p1 as u32);
                }
                if k + 1 < d {
                    m = m.min(prev[k + 1] as u32 + p1 as u32);
                }
                m = m.min(pm + p2 as u32);
                (cost[k] as u32 + m - pm) as u16
            })
            .collect()
    }

    #[test]
    fn path_step_matches_scalar_recurrence() {
        let dint = 32;
        let cost: Vec<u8> = (0..dint).map(|k| ((k * 37 + 11) % 63) as u8).collect();
        let prev_vals: Vec<u16> = (0..dint).map(|k| ((k * 53 + 5) % 140) as u16 + 3).collect();
        let mut prev = vec![0u16; path_stride(dint)];
        reset_path(&mut prev, dint);
        prev[1..=dint].copy_from_slice(&prev_vals);
        let pm = *prev_vals.iter().min().unwrap();
        let mut out = vec![0u16; path_stride(dint)];
        reset_path(&mut out, dint);
        let mut sum = vec![7u16; dint];
        let m = path_step::<false>(&cost, &prev, pm, 9, 90, &mut out, &mut sum);
        let expect = reference(&cost, &prev_vals, 9, 90);
        assert_eq!(&out[1..=dint], &expect[..]);
        assert_eq!(m, *expect.iter().min().unwrap());
        assert!(sum.iter().zip(&expect).all(|(s, e)| *s == e + 7));
        assert_eq!(out[0], u16::MAX);
        assert_eq!(out[dint + 1], u16::MAX);
        // a zero predecessor reproduces the raw cost (path start)
        let mut zero = vec![0u16; path_stride(dint)];
        reset_path(&mut zero, dint);
        path_step::<true>(&cost, &zero, 0, 9, 90, &mut out, &mut sum);
        assert!(sum.iter().zip(&cost).all(|(s, c)| *s == *c as u16));
    }
}

/// Sixteen `u16` lanes handled as one value; every operation is a fixed 16-iteration loop the
/// compiler turns into one vector instruction (inside the `target_feature` wrappers of the matcher).
#[derive(Clone, Copy)]
pub(crate) struct V(pub(crate) [u16; LANES]);

impl V {
    #[inline(always)]
    pub(crate) fn splat(x: u16) -> V {
        V([x; LANES])
    }
    #[inline(always)]
    pub(crate) fn min(self, o: V) -> V {
        let mut r = [0u16; LANES];
        for i in 0..LANES {
            r[i] = self.0[i].min(o.0[i]);
        }
        V(r)
    }
    #[inline(always)]
    pub(crate) fn adds(self, o: V) -> V {
        let mut r = [0u16; LANES];
        for i in 0..LANES {
            r[i] = self.0[i].saturating_add(o.0[i]);
        }
        V(r)
    }
    /// `self + o - sub` (wrapping; callers guarantee no wrap).
    #[inline(always)]
    pub(crate) fn add_sub(self, o: V, sub: V) -> V {
        let mut r = [0u16; LANES];
        for i in 0..LANES {
            r[i] = self.0[i].wrapping_add(o.0[i].wrapping_sub(sub.0[i]));
        }
        V(r)
    }
    /// Load 16 lanes at `p`.
    ///
    /// # Safety
    /// `p..p + 16` must be readable.
    #[inline(always)]
    pub(crate) unsafe fn ld(p: *const u16) -> V {
        // SAFETY: the caller guarantees 16 readable lanes.
        V(unsafe { (p as *const [u16; LANES]).read_unaligned() })
    }
    /// Load 16 bytes at `p`, widened.
    ///
    /// # Safety
    /// `p..p + 16` must be readable.
    #[inline(always)]
    pub(crate) unsafe fn ld8(p: *const u8) -> V {
        // SAFETY: the caller guarantees 16 readable bytes.
        let b = unsafe { (p as *const [u8; LANES]).read_unaligned() };
        let mut v = [0u16; LANES];
        for i in 0..LANES {
            v[i] = b[i] as u16;
        }
        V(v)
    }
    /// Store 16 lanes at `p`.
    ///
    /// # Safety
    /// `p..p + 16` must be writable and not aliased.
    #[inline(always)]
    pub(crate) unsafe fn st(self, p: *mut u16) {
        // SAFETY: the caller guarantees 16 writable lanes.
        unsafe { (p as *mut [u16; LANES]).write_unaligned(self.0) }
    }
    /// Lane-wise `if a < b { t } else { f }`.
    #[inline(always)]
    pub(crate) fn select_lt(a: V, b: V, t: V, f: V) -> V {
        let mut r = [0u16; LANES];
        for i in 0..LANES {
            // a < b  <=>  b -sat a != 0: saturating subtract + compare-equal exist for u16
            // lanes on every x86 vector level (unsigned compares do not before AVX-512)
            let m = ((b.0[i].saturating_sub(a.0[i]) != 0) as u16).wrapping_neg();
            r[i] = (t.0[i] & m) | (f.0[i] & !m);
        }
        V(r)
    }
    #[inline(always)]
    pub(crate) fn max(self, o: V) -> V {
        let mut r = [0u16; LANES];
        for i in 0..LANES {
            r[i] = self.0[i].max(o.0[i]);
        }
        V(r)
    }
    #[inline(always)]
    pub(crate) fn add(self, o: V) -> V {
        let mut r = [0u16; LANES];
        for i in 0..LANES {
            r[i] = self.0[i].wrapping_add(o.0[i]);
        }
        V(r)
    }
    /// Lane-wise `if a <= b { t } else { f }`.
    #[inline(always)]
    pub(crate) fn select_le(a: V, b: V, t: V, f: V) -> V {
        let mut r = [0u16; LANES];
        for i in 0..LANES {
            // a <= b  <=>  a -sat b == 0
            let m = ((a.0[i].saturating_sub(b.0[i]) == 0) as u16).wrapping_neg();
            r[i] = (t.0[i] & m) | (f.0[i] & !m);
        }
        V(r)
    }
    #[inline(always)]
    pub(crate) fn hmin(self) -> u16 {
        let mut m = u16::MAX;
        for x in self.0 {
            m = m.min(x);
        }
        m
    }
}

/// One path's step on one 16-lane chunk: `prev` points at the chunk's guard lane (`o`).
///
/// # Safety
/// `prev..prev + 18` must be readable.
#[inline(always)]
unsafe fn lanes_step(prev: *const u16, c: V, pmin: V, thr: V, p1: V) -> V {
    // SAFETY: 18 readable lanes by contract.
    let (lo, same, hi) = unsafe { (V::ld(prev), V::ld(prev.add(1)), V::ld(prev.add(2))) };
    let m = same.min(lo.adds(p1)).min(hi.adds(p1).min(thr));
    c.add_sub(m, pmin)
}

/// Predecessor of a path at one pixel: its `dint + 2`-lane vector and its minimum.
#[derive(Clone, Copy)]
pub struct Pred<'a> {
    pub l: &'a [u16],
    pub min: u16,
}

/// The top→bottom, top-left and (when `TR`) top-right paths of one pixel, and (when `H`) the
/// left→right path, fused in one pass over the disparities. Writes the new path vectors
/// (`out`, `out_h`), sets `sum` to their sum, returns the new minima `[t, tl, tr, h]`
/// (`h` = 0 when `!H`). Same recurrence as [`path_step`]; `p2` is per path, in the same order.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub fn step_down<const H: bool, const TR: bool>(
    cost: &[u8],
    prev: [Pred; 3],
    prev_h: Pred,
    out: [&mut [u16]; 3],
    out_h: &mut [u16],
    sum: &mut [u16],
    p1: u16,
    p2: [u16; 4],
) -> [u16; 4] {
    let n = cost.len() / LANES;
    let vp1 = V::splat(p1);
    let [a, b, c] = prev;
    let (pma, pmb, pmc, pmh) = (
        V::splat(a.min),
        V::splat(b.min),
        V::splat(c.min),
        V::splat(prev_h.min),
    );
    let (tha, thb, thc, thh) = (
        V::splat(a.min.saturating_add(p2[0])),
        V::splat(b.min.saturating_add(p2[1])),
        V::splat(c.min.saturating_add(p2[2])),
        V::splat(prev_h.min.saturating_add(p2[3])),
    );
    let [oa, ob, oc] = out;
    // one check per pixel instead of one per chunk and access
    let need = n * LANES;
    assert!(a.l.len() >= need + 2 && b.l.len() >= need + 2 && (!TR || c.l.len() >= need + 2));
    assert!(
        oa.len() >= need + 2
            && ob.len() >= need + 2
            && (!TR || oc.len() >= need + 2)
            && sum.len() >= need
    );
    assert!(!H || (prev_h.l.len() >= need + 2 && out_h.len() >= need + 2));
    let mut mn = [V::splat(u16::MAX); 4];
    for ch in 0..n {
        let o = ch * LANES;
        // SAFETY: every access below is within the lengths asserted above.
        unsafe {
            let cv = V::ld8(cost.as_ptr().add(o));
            let va = lanes_step(a.l.as_ptr().add(o), cv, pma, tha, vp1);
            let vb = lanes_step(b.l.as_ptr().add(o), cv, pmb, thb, vp1);
            va.st(oa.as_mut_ptr().add(o + 1));
            vb.st(ob.as_mut_ptr().add(o + 1));
            mn[0] = mn[0].min(va);
            mn[1] = mn[1].min(vb);
            let mut acc = va.adds(vb);
            if TR {
                let vc = lanes_step(c.l.as_ptr().add(o), cv, pmc, thc, vp1);
                vc.st(oc.as_mut_ptr().add(o + 1));
                mn[2] = mn[2].min(vc);
                acc = acc.adds(vc);
            }
            if H {
                let vh = lanes_step(prev_h.l.as_ptr().add(o), cv, pmh, thh, vp1);
                vh.st(out_h.as_mut_ptr().add(o + 1));
                mn[3] = mn[3].min(vh);
                acc = acc.adds(vh);
            }
            acc.st(sum.as_mut_ptr().add(o));
        }
    }
    [
        mn[0].hmin(),
        mn[1].hmin(),
        if TR { mn[2].hmin() } else { 0 },
        if H { mn[3].hmin() } else { 0 },
    ]
}

/// [`step_down`] with explicit AVX-512 (BW) instructions, 32 disparities per step; `cost.len()`
/// must be a multiple of 32. Bit-identical to [`step_down`].
///
/// # Safety
/// The CPU must support AVX-512 F and BW.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub unsafe fn step_down_avx512<const H: bool, const TR: bool>(
    cost: &[u8],
    prev: [Pred; 3],
    prev_h: Pred,
    out: [&mut [u16]; 3],
    out_h: &mut [u16],
    sum: &mut [u16],
    p1: u16,
    p2: [u16; 4],
) -> [u16; 4] {
    use std::arch::x86_64::*;
    const W: usize = 32;
    let n = cost.len() / W;
    let [a, b, c] = prev;
    let [oa, ob, oc] = out;
    let need = n * W;
    assert!(cost.len() == need);
    assert!(a.l.len() >= need + 2 && b.l.len() >= need + 2 && (!TR || c.l.len() >= need + 2));
    assert!(
        oa.len() >= need + 2
            && ob.len() >= need + 2
            && (!TR || oc.len() >= need + 2)
            && sum.len() >= need
    );
    assert!(!H || (prev_h.l.len() >= need + 2 && out_h.len() >= need + 2));
    // SAFETY: AVX-512 F/BW by contract; all accesses are within the lengths asserted above.
    unsafe {
        let s1 = |x: u16| _mm512_set1_epi16(x as i16);
        let vp1 = s1(p1);
        let pm = [s1(a.min), s1(b.min), s1(c.min), s1(prev_h.min)];
        let th = [
            s1(a.min.saturating_add(p2[0])),
            s1(b.min.saturating_add(p2[1])),
            s1(c.min.saturating_add(p2[2])),
            s1(prev_h.min.saturating_add(p2[3])),
        ];
        #[inline(always)]
        unsafe fn step(
            p: *const u16,
            c: __m512i,
            pm: __m512i,
            th: __m512i,
            p1: __m512i,
        ) -> __m512i {
            // SAFETY: 34 readable lanes at p by the caller's assertions.
            unsafe {
                let lo = _mm512_loadu_si512(p as *const _);
                let same = _mm512_loadu_si512(p.add(1) as *const _);
                let hi = _mm512_loadu_si512(p.add(2) as *const _);
                let m = _mm512_min_epu16(
                    _mm512_min_epu16(same, _mm512_adds_epu16(lo, p1)),
                    _mm512_min_epu16(_mm512_adds_epu16(hi, p1), th),
                );
                _mm512_add_epi16(c, _mm512_sub_epi16(m, pm))
            }
        }
        let mut mn = [_mm512_set1_epi16(-1); 4];
        for ch in 0..n {
            let o = ch * W;
            let cv = _mm512_cvtepu8_epi16(_mm256_loadu_si256(cost.as_ptr().add(o) as *const _));
            let va = step(a.l.as_ptr().add(o), cv, pm[0], th[0], vp1);
            let vb = step(b.l.as_ptr().add(o), cv, pm[1], th[1], vp1);
            _mm512_storeu_si512(oa.as_mut_ptr().add(o + 1) as *mut _, va);
            _mm512_storeu_si512(ob.as_mut_ptr().add(o + 1) as *mut _, vb);
            mn[0] = _mm512_min_epu16(mn[0], va);
            mn[1] = _mm512_min_epu16(mn[1], vb);
            let mut acc = _mm512_adds_epu16(va, vb);
            if TR {
                let vc = step(c.l.as_ptr().add(o), cv, pm[2], th[2], vp1);
                _mm512_storeu_si512(oc.as_mut_ptr().add(o + 1) as *mut _, vc);
                mn[2] = _mm512_min_epu16(mn[2], vc);
                acc = _mm512_adds_epu16(acc, vc);
            }
            if H {
                let vh = step(prev_h.l.as_ptr().add(o), cv, pm[3], th[3], vp1);
                _mm512_storeu_si512(out_h.as_mut_ptr().add(o + 1) as *mut _, vh);
                mn[3] = _mm512_min_epu16(mn[3], vh);
                acc = _mm512_adds_epu16(acc, vh);
            }
            _mm512_storeu_si512(sum.as_mut_ptr().add(o) as *mut _, acc);
        }
        let hmin = |v: __m512i| -> u16 {
            let y = _mm256_min_epu16(_mm512_castsi512_si256(v), _mm512_extracti64x4_epi64::<1>(v));
            let x = _mm_min_epu16(_mm256_castsi256_si128(y), _mm256_extracti128_si256::<1>(y));
            _mm_extract_epi16::<0>(_mm_minpos_epu16(x)) as u16
        };
        [
            hmin(mn[0]),
            hmin(mn[1]),
            if TR { hmin(mn[2]) } else { 0 },
            if H { hmin(mn[3]) } else { 0 },
        ]
    }
}

/// From per-lane minima `bv` (at disparities `bi`) and per-lane second minima `b2`: the best
/// cost, its lowest disparity, and the best cost further than one disparity from it.
///
/// Lane l holds the disparities d = l (mod 16). Only one disparity per lane can be within 1 of
/// the winner (for 16 lanes), so the best cost away from it is `b2[l]` where `bi[l]` is that
/// neighbour and `bv[l]` elsewhere (lanes without candidates have `bv = b2 = MAX` either way).
#[inline(always)]
fn winner_portable(bv: &[u16; LANES], bi: &[u16; LANES], b2: &[u16; LANES]) -> (u16, u16, u16) {
    let best = V(*bv).hmin();
    let mut best_d = u16::MAX;
    for l in 0..LANES {
        if bv[l] == best {
            best_d = best_d.min(bi[l]);
        }
    }
    let mut second = u16::MAX;
    for l in 0..LANES {
        let near = bi[l].abs_diff(best_d) <= 1;
        second = second.min(if near { b2[l] } else { bv[l] });
    }
    (best, best_d, second)
}

/// [`winner_portable`] with explicit AVX2 / SSE4.1 instructions: the auto-vectoriser turned
/// these masked reductions into scalar code.
///
/// # Safety
/// The CPU must support AVX2.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
unsafe fn winner_x86(bv: &[u16; LANES], bi: &[u16; LANES], b2: &[u16; LANES]) -> (u16, u16, u16) {
    use std::arch::x86_64::*;
    // SAFETY: AVX2 (and so SSE4.1) by contract; loads are of 32-byte arrays.
    unsafe {
        let hmin = |v: __m256i| -> u16 {
            let m = _mm_min_epu16(_mm256_castsi256_si128(v), _mm256_extracti128_si256::<1>(v));
            _mm_extract_epi16::<0>(_mm_minpos_epu16(m)) as u16
        };
        let vb = _mm256_loadu_si256(bv.as_ptr() as *const __m256i);
        let vi = _mm256_loadu_si256(bi.as_ptr() as *const __m256i);
        let v2 = _mm256_loadu_si256(b2.as_ptr() as *const __m256i);
        let best = hmin(vb);
        let eq = _mm256_cmpeq_epi16(vb, _mm256_set1_epi16(best as i16));
        // bi where bv == best, 0xFFFF elsewhere
        let cand = _mm256_or_si256(vi, _mm256_andnot_si256(eq, _mm256_set1_epi16(-1)));
        let best_d = hmin(cand);
        // near <=> bi - (best_d - 1) <= 2 (wrapping) <=> subs_epu16(dist, 2) == 0
        let dist = _mm256_sub_epi16(vi, _mm256_set1_epi16(best_d.wrapping_sub(1) as i16));
        let near = _mm256_cmpeq_epi16(
            _mm256_subs_epu16(dist, _mm256_set1_epi16(2)),
            _mm256_setzero_si256(),
        );
        let sec = _mm256_blendv_epi8(vb, v2, near);
        (best, best_d, hmin(sec))
    }
}

/// Result of [`step_last`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LastStep {
    /// Minimum of the new path vector.
    pub path_min: u16,
    /// Lowest total cost among disparities `0..=lim`.
    pub best_cost: u16,
    /// Its disparity (lowest on ties).
    pub best_d: u16,
    /// Lowest cost among disparities further than 1 from `best_d` (`u16::MAX` if none).
    pub second: u16,
}

/// [`step_last`] with explicit AVX-512 (BW) instructions, 32 disparities per step;
/// `cost.len()` must be a multiple of 32. Bit-identical to [`step_last`].
///
/// # Safety
/// The CPU must support AVX-512 F and BW.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub unsafe fn step_last_avx512<const TRACK: bool>(
    cost: &[u8],
    prev: &[u16],
    pmin: u16,
    out: &mut [u16],
    sum: &mut [u16],
    p1: u16,
    p2: u16,
    lim: u16,
    rmin: &mut [u16],
    ridx: &mut [u16],
) -> LastStep {
    use std::arch::x86_64::*;
    const W: usize = 32;
    let n = cost.len() / W;
    let need = n * W;
    assert!(cost.len() == need);
    assert!(prev.len() >= need + 2 && out.len() >= need + 2 && sum.len() >= need);
    assert!(!TRACK || (rmin.len() >= need && ridx.len() >= need));
    // SAFETY: AVX-512 F/BW by contract; all accesses are within the lengths asserted above.
    unsafe {
        let s1 = |x: u16| _mm512_set1_epi16(x as i16);
        let (vp1, vpm, thr) = (s1(p1), s1(pmin), s1(pmin.saturating_add(p2)));
        let vlim = s1(lim);
        let ones = _mm512_set1_epi16(-1);
        let iota = _mm512_loadu_si512(IOTA32.as_ptr() as *const _);
        let mut mn = ones;
        let mut bv = ones;
        let mut b2 = ones;
        let mut bi = _mm512_setzero_si512();
        for ch in 0..n {
            let o = ch * W;
            let p = prev.as_ptr().add(o);
            let cv = _mm512_cvtepu8_epi16(_mm256_loadu_si256(cost.as_ptr().add(o) as *const _));
            let lo = _mm512_loadu_si512(p as *const _);
            let same = _mm512_loadu_si512(p.add(1) as *const _);
            let hi = _mm512_loadu_si512(p.add(2) as *const _);
            let m = _mm512_min_epu16(
                _mm512_min_epu16(same, _mm512_adds_epu16(lo, vp1)),
                _mm512_min_epu16(_mm512_adds_epu16(hi, vp1), thr),
            );
            let v = _mm512_add_epi16(cv, _mm512_sub_epi16(m, vpm));
            _mm512_storeu_si512(out.as_mut_ptr().add(o + 1) as *mut _, v);
            mn = _mm512_min_epu16(mn, v);
            let sp = sum.as_mut_ptr().add(o);
            let sv = _mm512_adds_epu16(_mm512_loadu_si512(sp as *const _), v);
            _mm512_storeu_si512(sp as *mut _, sv);
            let d = _mm512_add_epi16(iota, s1(o as u16));
            // lanes beyond `lim` count as MAX
            let sm = _mm512_mask_mov_epi16(ones, _mm512_cmple_epu16_mask(d, vlim), sv);
            b2 = _mm512_min_epu16(b2, _mm512_max_epu16(sm, bv));
            let lt = _mm512_cmplt_epu16_mask(sm, bv);
            bi = _mm512_mask_mov_epi16(bi, lt, d);
            bv = _mm512_min_epu16(bv, sm);
            if TRACK {
                let rp = rmin.as_mut_ptr().add(o);
                let ip = ridx.as_mut_ptr().add(o);
                let r = _mm512_loadu_si512(rp as *const _);
                let rlt = _mm512_cmplt_epu16_mask(sm, r);
                _mm512_mask_storeu_epi16(ip as *mut _, rlt, d);
                _mm512_storeu_si512(rp as *mut _, _mm512_min_epu16(sm, r));
            }
        }
        let hmin = |v: __m512i| -> u16 {
            let y = _mm256_min_epu16(_mm512_castsi512_si256(v), _mm512_extracti64x4_epi64::<1>(v));
            let x = _mm_min_epu16(_mm256_castsi256_si128(y), _mm256_extracti128_si256::<1>(y));
            _mm_extract_epi16::<0>(_mm_minpos_epu16(x)) as u16
        };
        let path_min = hmin(mn);
        let best_cost = hmin(bv);
        let eq = _mm512_cmpeq_epi16_mask(bv, s1(best_cost));
        let best_d = hmin(_mm512_mask_mov_epi16(ones, eq, bi));
        // 32 lane classes: as in `winner_portable`, only one disparity per class is within 1
        let dist = _mm512_sub_epi16(bi, s1(best_d.wrapping_sub(1)));
        let near = _mm512_cmple_epu16_mask(dist, s1(2));
        let second = hmin(_mm512_mask_mov_epi16(bv, near, b2));
        LastStep {
            path_min,
            best_cost,
            best_d,
            second,
        }
    }
}

#[cfg(target_arch = "x86_64")]
const IOTA32: [u16; 32] = {
    let mut a = [0u16; 32];
    let mut i = 0;
    while i < 32 {
        a[i] = i as u16;
        i += 1;
    }
    a
};

/// The last path of a pixel fused with winner-take-all and (when `TRACK`) the right-image
/// minima of [`crate::lrcheck`]: steps `prev` into `out`, adds it into `sum` (which then holds
/// the pixel's complete aggregated costs), and finds the best disparity among `0..=lim`.
/// `rmin`/`ridx` are the right minima already offset to this pixel (`dint` lanes).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub fn step_last<const TRACK: bool, const X86V: bool>(
    cost: &[u8],
    prev: &[u16],
    pmin: u16,
    out: &mut [u16],
    sum: &mut [u16],
    p1: u16,
    p2: u16,
    lim: u16,
    rmin: &mut [u16],
    ridx: &mut [u16],
) -> LastStep {
    let n = cost.len() / LANES;
    let vp1 = V::splat(p1);
    let vpm = V::splat(pmin);
    let thr = V::splat(pmin.saturating_add(p2));
    let mut mn = V::splat(u16::MAX);
    let mut bv = V::splat(u16::MAX);
    let mut b2 = V::splat(u16::MAX);
    let mut bi = V::splat(0);
    let vlim = V::splat(lim);
    let vmax = V::splat(u16::MAX);
    let iota = V(crate::wta::IOTA);
    let need = n * LANES;
    assert!(
        cost.len() >= need && prev.len() >= need + 2 && out.len() >= need + 2 && sum.len() >= need
    );
    assert!(!TRACK || (rmin.len() >= need && ridx.len() >= need));
    // pass 1: the path step and the complete sums (same shape as `step_down`'s loop)
    for ch in 0..n {
        let o = ch * LANES;
        // SAFETY: within the lengths asserted above.
        let v = unsafe {
            let cv = V::ld8(cost.as_ptr().add(o));
            let v = lanes_step(prev.as_ptr().add(o), cv, vpm, thr, vp1);
            v.st(out.as_mut_ptr().add(o + 1));
            V::ld(sum.as_ptr().add(o))
                .adds(v)
                .st(sum.as_mut_ptr().add(o));
            v
        };
        mn = mn.min(v);
    }
    // pass 2 (sums hot in L1): per-lane argmin and second minimum, right-image minima.
    // Separate loops keep both vectorising cleanly.
    for ch in 0..n {
        let o = ch * LANES;
        // SAFETY: within the lengths asserted above.
        let s = unsafe { V::ld(sum.as_ptr().add(o)) };
        // lanes beyond `lim` count as MAX
        let d = iota.add(V::splat(o as u16));
        let sm = V::select_le(d, vlim, s, vmax);
        b2 = b2.min(sm.max(bv));
        bi = V::select_lt(sm, bv, d, bi);
        bv = bv.min(sm);
        if TRACK {
            // SAFETY: within the lengths asserted above.
            unsafe {
                let r = V::ld(rmin.as_ptr().add(o));
                let ri = V::ld(ridx.as_ptr().add(o));
                V::select_lt(sm, r, d, ri).st(ridx.as_mut_ptr().add(o));
                sm.min(r).st(rmin.as_mut_ptr().add(o));
            }
        }
    }
    let path_min = mn.hmin();
    let (best_cost, best_d, second) = if X86V {
        #[cfg(target_arch = "x86_64")]
        {
            // SAFETY: `X86V` is only instantiated from the matcher's AVX2 / AVX-512 kernels,
            // which run only after the CPU reported AVX2.
            unsafe { winner_x86(&bv.0, &bi.0, &b2.0) }
        }
        #[cfg(not(target_arch = "x86_64"))]
        {
            winner_portable(&bv.0, &bi.0, &b2.0)
        }
    } else {
        winner_portable(&bv.0, &bi.0, &b2.0)
    };
    LastStep {
        path_min,
        best_cost,
        best_d,
        second,
    }
}
