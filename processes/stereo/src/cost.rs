//! Matching cost: Hamming distance between census descriptors.
//!
//! The cost row of image row `y` is laid out `[x][d]` (disparity fastest), `dint` lanes per
//! pixel, one byte per cost: the layout the aggregation reads sequentially.

use crate::aggregate::LANES;

/// Cost given to disparities that leave the image (`d > x`) or exceed the requested range.
pub const OUT_OF_RANGE_COST: u8 = crate::census::BITS as u8;

/// Reverse one row of right descriptors so that `right[x - d]` is contiguous and increasing in `d`:
/// `rrev[w - 1 - x + d] = right[x - d]`. `rrev` must hold at least `w + dint` entries.
#[inline(always)]
pub fn reverse_row(right: &[u64], rrev: &mut [u64]) {
    let w = right.len();
    for (dst, src) in rrev[..w].iter_mut().zip(right.iter().rev()) {
        *dst = *src;
    }
    rrev[w..].fill(0);
}

/// Census Hamming cost of one row: `cost[x*dint + d] = popcount(left[x] ^ right[x-d])` for
/// `d <= x` and `d < ndisp`, [`OUT_OF_RANGE_COST`] otherwise. `rrev` comes from [`reverse_row`].
#[inline(always)]
pub fn census_cost_row(left: &[u64], rrev: &[u64], ndisp: usize, dint: usize, cost: &mut [u8]) {
    census_ad_cost_row::<false>(left, rrev, &[], &[], 0, ndisp, dint, cost)
}

/// [`census_cost_row`] plus (when `AD`) a truncated absolute difference of the per-pixel values
/// `gl` (left row) and `grev` (right row reversed with [`reverse_row_u8`]):
/// `cost += min(|gl[x] - gr[x-d]|, trunc)` (saturating).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub fn census_ad_cost_row<const AD: bool>(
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
    assert!(rrev.len() >= w + dint && cost.len() >= w * dint && dint.is_multiple_of(LANES));
    assert!(!AD || (gl.len() >= w && grev.len() >= w + dint));
    for (x, (&cl, c)) in left.iter().zip(cost.chunks_exact_mut(dint)).enumerate() {
        let base = w - 1 - x;
        let g = if AD { gl[x] } else { 0 };
        for ch in 0..dint / LANES {
            let o = ch * LANES;
            // SAFETY: base + o + 16 <= w - 1 + dint <= rrev.len() (and grev.len()); c has dint lanes.
            let (rv, gv) = unsafe {
                let rv = (rrev.as_ptr().add(base + o) as *const [u64; LANES]).read_unaligned();
                let gv = if AD {
                    (grev.as_ptr().add(base + o) as *const [u8; LANES]).read_unaligned()
                } else {
                    [0u8; LANES]
                };
                (rv, gv)
            };
            let mut cv = [0u8; LANES];
            for l in 0..LANES {
                let h = (cl ^ rv[l]).count_ones() as u8;
                cv[l] = if AD {
                    h.saturating_add((g.saturating_sub(gv[l]) | gv[l].saturating_sub(g)).min(trunc))
                } else {
                    h
                };
            }
            c[o..o + LANES].copy_from_slice(&cv);
        }
        let lim = x.min(ndisp - 1);
        if lim + 1 < dint {
            c[lim + 1..].fill(OUT_OF_RANGE_COST);
        }
    }
}

/// Reverse one row of right intensities like [`reverse_row`]: `rrev[w - 1 - x + d] = right[x - d]`.
#[inline(always)]
pub fn reverse_row_u8(right: &[u8], rrev: &mut [u8]) {
    let w = right.len();
    for (dst, src) in rrev[..w].iter_mut().zip(right.iter().rev()) {
        *dst = *src;
    }
    rrev[w..].fill(0);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cost_row_is_hamming_of_shifted_descriptors() {
        let w = 40;
        let left: Vec<u64> = (0..w as u64)
            .map(|i| i.wrapping_mul(0x9E37_79B9_7F4A_7C15))
            .collect();
        let right: Vec<u64> = (0..w as u64)
            .map(|i| (i * 31 + 7).wrapping_mul(0xC2B2_AE3D_27D4_EB4F))
            .collect();
        let (ndisp, dint) = (20, 32);
        let mut rrev = vec![0u64; w + dint];
        reverse_row(&right, &mut rrev);
        let mut cost = vec![0u8; w * dint];
        census_cost_row(&left, &rrev, ndisp, dint, &mut cost);
        for x in 0..w {
            for d in 0..dint {
                let expect = if d <= x && d < ndisp {
                    (left[x] ^ right[x - d]).count_ones() as u8
                } else {
                    OUT_OF_RANGE_COST
                };
                assert_eq!(cost[x * dint + d], expect, "x={x} d={d}");
            }
        }
        // with the gradient term
        let gl: Vec<u8> = (0..w).map(|i| (i * 13 % 50) as u8).collect();
        let gr: Vec<u8> = (0..w).map(|i| (i * 7 % 40) as u8).collect();
        let mut grev = vec![0u8; w + dint];
        reverse_row_u8(&gr, &mut grev);
        census_ad_cost_row::<true>(&left, &rrev, &gl, &grev, 16, ndisp, dint, &mut cost);
        for x in 0..w {
            for d in 0..=x.min(ndisp - 1) {
                let ad = gl[x].abs_diff(gr[x - d]).min(16);
                assert_eq!(
                    cost[x * dint + d],
                    (left[x] ^ right[x - d]).count_ones() as u8 + ad
                );
            }
        }
    }
}
