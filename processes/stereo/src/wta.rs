//! Winner-take-all over the aggregated costs of one pixel, with the uniqueness test and
//! parabolic sub-pixel refinement.

use crate::aggregate::LANES;

/// Result of [`wta_pixel`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Winner {
    /// Integer disparity with the lowest aggregated cost.
    pub disparity: usize,
    /// Its aggregated cost.
    pub cost: u16,
    /// Whether it passed the uniqueness test.
    pub unique: bool,
}

/// Lane offsets of one chunk.
pub(crate) const IOTA: [u16; LANES] = [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15];

/// Masked aggregated cost: lanes beyond `lim` count as `u16::MAX`.
#[inline(always)]
fn masked(s: u16, d: u16, lim: u16) -> u16 {
    s | ((d > lim) as u16).wrapping_neg()
}

/// Lowest-cost disparity among `0..=lim` (lowest index on ties). Unique when every disparity
/// further than 1 from the winner costs more than `best * 100 / (100 - uniqueness_pct)`
/// (with `uniqueness_pct = 0`: strictly more than the winner, so flat costs are not unique).
#[inline(always)]
pub fn wta_pixel(sum: &[u16], lim: usize, uniqueness_pct: u32) -> Winner {
    let n = sum.len() / LANES;
    let lim16 = lim as u16;
    let mut bv = [u16::MAX; LANES];
    let mut bi = [0u16; LANES];
    for ch in 0..n {
        let o = ch * LANES;
        let sv = &sum[o..o + LANES];
        let base = o as u16;
        for l in 0..LANES {
            let d = base + IOTA[l];
            let s = masked(sv[l], d, lim16);
            let b = bv[l];
            let lt = ((s < b) as u16).wrapping_neg();
            bv[l] = s.min(b);
            bi[l] = (d & lt) | (bi[l] & !lt);
        }
    }
    let mut best = u16::MAX;
    for v in bv {
        best = best.min(v);
    }
    let mut bd = u16::MAX;
    for l in 0..LANES {
        bd = bd.min(bi[l] | ((bv[l] != best) as u16).wrapping_neg());
    }
    let unique = is_unique(sum, bd, best, lim, uniqueness_pct);
    Winner {
        disparity: bd as usize,
        cost: best,
        unique,
    }
}

/// Uniqueness test of winner `bd` with cost `best` (see [`wta_pixel`]).
#[inline(always)]
pub fn is_unique(sum: &[u16], bd: u16, best: u16, lim: usize, uniqueness_pct: u32) -> bool {
    let n = sum.len() / LANES;
    let lim16 = lim as u16;
    // second best away from the winner's immediate neighbours
    let lo = bd.saturating_sub(1);
    let hi = bd.saturating_add(1);
    let mut sv2 = [u16::MAX; LANES];
    for ch in 0..n {
        let o = ch * LANES;
        let sv = &sum[o..o + LANES];
        let base = o as u16;
        for l in 0..LANES {
            let d = base + IOTA[l];
            let near = ((d >= lo) & (d <= hi)) as u16;
            let s = masked(sv[l], d, lim16) | near.wrapping_neg();
            sv2[l] = sv2[l].min(s);
        }
    }
    let mut second = u16::MAX;
    for v in sv2 {
        second = second.min(v);
    }
    if second == u16::MAX {
        // nothing else to compare with (tiny range at the left border): accept
        true
    } else {
        (second as u32) * (100 - uniqueness_pct.min(99)) > (best as u32) * 100
    }
}

/// Parabola through the costs at `d-1, d, d+1`: offset in `(-0.5, 0.5)` added to `d`.
/// Zero at the ends of the range `0..=lim` or for a flat / inverted parabola.
#[inline(always)]
pub fn subpixel_offset(sum: &[u16], d: usize, lim: usize) -> f32 {
    if d == 0 || d >= lim {
        return 0.0;
    }
    let a = sum[d - 1] as i32;
    let b = sum[d] as i32;
    let c = sum[d + 1] as i32;
    let denom = a + c - 2 * b;
    if denom <= 0 {
        return 0.0;
    }
    let off = (a - c) as f32 / (2 * denom) as f32;
    off.clamp(-0.5, 0.5)
}

/// [`subpixel_offset`] from the three costs `a = S(d-1)`, `b = S(d)`, `c = S(d+1)`; 0 for a flat
/// or inverted parabola (so `[0, 0, 0]` means "no refinement").
#[inline(always)]
pub fn parabola(a: u16, b: u16, c: u16) -> f32 {
    let (a, b, c) = (a as i32, b as i32, c as i32);
    let denom = a + c - 2 * b;
    if denom <= 0 {
        return 0.0;
    }
    ((a - c) as f32 / (2 * denom) as f32).clamp(-0.5, 0.5)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn picks_minimum_and_tests_uniqueness() {
        let mut s = vec![100u16; 32];
        s[9] = 40;
        s[10] = 20;
        s[11] = 30;
        let w = wta_pixel(&s, 31, 10);
        assert_eq!(w.disparity, 10);
        assert!(w.unique);
        s[25] = 21; // a distant near-tie
        assert!(!wta_pixel(&s, 31, 10).unique);
        // masked beyond lim: the distant tie no longer counts
        assert!(wta_pixel(&s, 20, 10).unique);
        // flat costs are never unique
        assert!(!wta_pixel(&[50u16; 16], 15, 0).unique);
        let off = subpixel_offset(&s, 10, 31);
        assert!(off > 0.0 && off < 0.5, "{off}");
        assert_eq!(subpixel_offset(&s, 10, 10), 0.0);
        assert_eq!(parabola(s[9], s[10], s[11]), off);
        assert_eq!(parabola(0, 0, 0), 0.0);
    }
}
