//! Left–right consistency from the same aggregated cost volume.
//!
//! The right image's disparity at column `xr` is `argmin_d S(xr + d, d)`. While the left pixels of a
//! row are visited, each pixel's cost vector updates the running minima of the right pixels it
//! covers. Indexing the right minima by `j = w-1-xr` makes `j = (w-1-x) + d` contiguous and
//! increasing in `d`, so the update is a plain vectorisable compare-and-select.

use crate::aggregate::LANES;
use crate::wta::IOTA;

/// Reset the running right minima of a row (`rmin`, `ridx` hold at least `w + dint` entries).
pub fn reset_right(rmin: &mut [u16], ridx: &mut [u16]) {
    rmin.fill(u16::MAX);
    ridx.fill(u16::MAX);
}

/// Fold left pixel `x`'s aggregated costs (`sum`, `dint` lanes, valid for `d <= lim`) into the
/// right minima of a row of width `w`.
#[inline(always)]
pub fn track_right(
    sum: &[u16],
    x: usize,
    w: usize,
    lim: usize,
    rmin: &mut [u16],
    ridx: &mut [u16],
) {
    let dint = sum.len();
    let base = w - 1 - x;
    let rm = &mut rmin[base..base + dint];
    let ri = &mut ridx[base..base + dint];
    let n = dint / LANES;
    let lim16 = lim as u16;
    for ch in 0..n {
        let o = ch * LANES;
        let sv = &sum[o..o + LANES];
        let rmv = &mut rm[o..o + LANES];
        let riv = &mut ri[o..o + LANES];
        let base = o as u16;
        for l in 0..LANES {
            let d = base + IOTA[l];
            // branch-free selects so the loop vectorises
            let s = sv[l] | ((d > lim16) as u16).wrapping_neg();
            let r = rmv[l];
            let lt = ((s < r) as u16).wrapping_neg();
            rmv[l] = s.min(r);
            riv[l] = (d & lt) | (riv[l] & !lt);
        }
    }
}

/// Right-image integer disparity at column `xr` after all left pixels of the row were tracked
/// (`u16::MAX` when no left pixel covered it).
#[inline(always)]
pub fn right_disparity(ridx: &[u16], w: usize, xr: usize) -> u16 {
    ridx[w - 1 - xr]
}

/// Consistency of left pixel `x` with integer disparity `d`: the right pixel `x-d` must map back
/// within `max_diff` pixels. (See [`consistent_subpixel`] for the test the matcher applies.)
#[inline(always)]
pub fn consistent(ridx: &[u16], w: usize, x: usize, d: usize, max_diff: u32) -> bool {
    if d > x {
        return false;
    }
    let dr = right_disparity(ridx, w, x - d);
    dr != u16::MAX && (dr as i32 - d as i32).unsigned_abs() <= max_diff
}

/// Consistency of left pixel `x` with sub-pixel disparity `disp`, as OpenCV's SGBM does it:
/// the pixel passes when either right pixel `x - floor(disp)` or `x - ceil(disp)` maps back
/// within `max_diff` of the corresponding integer disparity.
#[inline(always)]
pub fn consistent_subpixel(ridx: &[u16], w: usize, x: usize, disp: f32, max_diff: u32) -> bool {
    let lo = disp.floor().max(0.0) as usize;
    let hi = disp.ceil().max(0.0) as usize;
    consistent(ridx, w, x, lo, max_diff) || (hi != lo && consistent(ridx, w, x, hi, max_diff))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn right_argmin_over_diagonals() {
        // a volume where S(x, d) = |d - 3| * 10 + (x % 2): every right pixel prefers d = 3
        let (w, dint) = (20, 16);
        let mut rmin = vec![0u16; w + dint];
        let mut ridx = vec![0u16; w + dint];
        reset_right(&mut rmin, &mut ridx);
        for x in (0..w).rev() {
            let s: Vec<u16> = (0..dint)
                .map(|d| ((d as i32 - 3).abs() * 10) as u16 + (x % 2) as u16)
                .collect();
            track_right(&s, x, w, x.min(dint - 1), &mut rmin, &mut ridx);
        }
        for xr in 0..w - 3 {
            assert_eq!(right_disparity(&ridx, w, xr), 3, "xr={xr}");
        }
        assert!(consistent(&ridx, w, 10, 3, 0));
        assert!(consistent(&ridx, w, 10, 4, 1));
        assert!(!consistent(&ridx, w, 10, 6, 1));
        assert!(!consistent(&ridx, w, 2, 3, 1));
        assert!(!consistent_subpixel(&ridx, w, 10, 4.6, 0));
        assert!(consistent_subpixel(&ridx, w, 10, 4.6, 1));
        assert!(!consistent_subpixel(&ridx, w, 10, 5.4, 1));
        assert!(consistent_subpixel(&ridx, w, 10, 2.5, 0)); // ceil 3 matches exactly
    }
}
