//! Post-filters on the disparity map: a NaN-aware 3x3 median that removes isolated outliers
//! without filling invalid pixels.

/// (Lower) median of the valid (non-NaN) values in the 3x3 window of each valid pixel; invalid pixels
/// stay invalid. Writes columns `x0..x0+nx` of rows `y0..y1` of a `width x height` map into `dst`,
/// laid out with row stride `width` starting at `(y0, x0)` (pass `0, width` for whole rows).
pub fn median3x3_rows(
    src: &[f32],
    width: usize,
    height: usize,
    y0: usize,
    y1: usize,
    dst: &mut [f32],
    x0: usize,
    nx: usize,
) {
    for y in y0..y1 {
        let ya = y.saturating_sub(1);
        let yb = (y + 1).min(height - 1);
        for x in x0..x0 + nx {
            let c = src[y * width + x];
            let o = &mut dst[(y - y0) * width + x - x0];
            if c.is_nan() {
                *o = f32::NAN;
                continue;
            }
            let xa = x.saturating_sub(1);
            let xb = (x + 1).min(width - 1);
            let mut v = [0f32; 9];
            let mut n = 0;
            for yy in ya..=yb {
                for xx in xa..=xb {
                    let s = src[yy * width + xx];
                    if !s.is_nan() {
                        v[n] = s;
                        n += 1;
                    }
                }
            }
            // insertion sort of at most 9 values
            for i in 1..n {
                let mut j = i;
                while j > 0 && v[j - 1] > v[j] {
                    v.swap(j - 1, j);
                    j -= 1;
                }
            }
            // lower median: always one of the observed values, so no blending across an edge
            *o = v[(n - 1) / 2];
        }
    }
}

/// Invalidate pixels inside saturated plateaus: the 7x7 neighbourhood of the pixel in the left
/// image is all 255 (clipped highlights) or all 0 (crushed blacks, NaN quantised to 0). There the
/// images carry no measurement, whatever the aggregation propagated. `padded` is the padded gray
/// left image of [`crate::census`]; `out` holds rows `y0..y1`; `scratch` needs `2 * (width + 6)`
/// bytes. Separable min / max, so the cost is a few vector operations per pixel.
#[inline(always)]
pub fn invalidate_saturated_rows(
    padded: &[u8],
    width: usize,
    y0: usize,
    y1: usize,
    scratch: &mut [u8],
    out: &mut [f32],
) {
    use crate::census::{RX, RY, padded_width};
    const R: usize = 3; // half window, <= RX and RY
    let pw = padded_width(width);
    let n = width + 2 * R;
    let (vmin, rest) = scratch.split_at_mut(n);
    let vmax = &mut rest[..n];
    for y in y0..y1 {
        // vertical min / max over rows y-R..=y+R, columns x-R..x+width+R
        let first = (y + RY - R) * pw + RX - R;
        vmin.copy_from_slice(&padded[first..first + n]);
        vmax.copy_from_slice(&padded[first..first + n]);
        for yy in 1..=2 * R {
            let row = &padded[first + yy * pw..first + yy * pw + n];
            for ((lo, hi), &v) in vmin.iter_mut().zip(vmax.iter_mut()).zip(row) {
                *lo = (*lo).min(v);
                *hi = (*hi).max(v);
            }
        }
        // horizontal min / max in place by window doubling: after shifts 1 and 2 each entry
        // covers 4 columns, shift 3 joins two of them into the 7 columns x..x+6
        const _: () = assert!(R == 3);
        for k in [1, 2, 3] {
            for x in 0..width {
                vmin[x] = vmin[x].min(vmin[x + k]);
                vmax[x] = vmax[x].max(vmax[x + k]);
            }
        }
        let o = &mut out[(y - y0) * width..(y - y0 + 1) * width];
        for ((d, &lo), &hi) in o.iter_mut().zip(vmin.iter()).zip(vmax.iter()) {
            if lo == 255 || hi == 0 {
                *d = f32::NAN;
            }
        }
    }
}

/// Order-preserving integer key of a non-negative disparity; NaN maps above `+inf`'s key.
#[inline(always)]
fn key(v: f32) -> u32 {
    if v.is_nan() { NAN_KEY } else { v.to_bits() }
}
const NAN_KEY: u32 = 0x7f80_0001;

/// Convert disparities (non-negative or NaN) to sortable keys for [`median3x3_keys_rows`].
pub fn to_keys(src: &[f32], keys: &mut [u32]) {
    for (k, &v) in keys.iter_mut().zip(src) {
        *k = key(v);
    }
}

#[inline(always)]
fn sort2(a: &mut [u32; 16], b: &mut [u32; 16]) {
    for i in 0..16 {
        let (x, y) = (a[i], b[i]);
        a[i] = x.min(y);
        b[i] = x.max(y);
    }
}

/// Sort nine key vectors lane-wise (a 25-exchange sorting network).
#[inline(always)]
fn sort9(q: &mut [[u32; 16]; 9]) {
    const NET: [(usize, usize); 25] = [
        (0, 3),
        (1, 7),
        (2, 5),
        (4, 8),
        (0, 7),
        (2, 4),
        (3, 8),
        (5, 6),
        (0, 2),
        (1, 3),
        (4, 5),
        (7, 8),
        (1, 4),
        (3, 6),
        (5, 7),
        (0, 1),
        (2, 4),
        (3, 5),
        (6, 8),
        (2, 3),
        (4, 5),
        (6, 7),
        (1, 2),
        (3, 4),
        (5, 6),
    ];
    for (a, b) in NET {
        let (lo, hi) = q.split_at_mut(b);
        sort2(&mut lo[a], &mut hi[0]);
    }
}

#[inline(always)]
/// [`median3x3_rows`] on keys from [`to_keys`] (non-negative disparities): a 19-exchange
/// median-of-9 network over 16 pixels at a time; blocks with invalid pixels take a full 25-exchange
/// sort and the lower median of their valid values. The first and last row and column use the
/// scalar median.
pub fn median3x3_keys_rows(
    keys: &[u32],
    src: &[f32],
    width: usize,
    height: usize,
    y0: usize,
    y1: usize,
    dst: &mut [f32],
) {
    for y in y0..y1 {
        if y == 0 || y + 1 == height {
            // border rows have 6-pixel windows: scalar path
            median3x3_rows(
                src,
                width,
                height,
                y,
                y + 1,
                &mut dst[(y - y0) * width..(y - y0 + 1) * width],
                0,
                width,
            );
            continue;
        }
        let (ya, yb) = (y - 1, y + 1);
        let rows = [
            &keys[ya * width..(ya + 1) * width],
            &keys[y * width..(y + 1) * width],
            &keys[yb * width..(yb + 1) * width],
        ];
        let orow = &mut dst[(y - y0) * width..(y - y0 + 1) * width];
        let mut x = 1;
        while x + 16 < width {
            median_block(&rows, x, &mut orow[x..x + 16]);
            x += 16;
        }
        if x < width - 1 && width >= 18 {
            // the last block overlaps the previous one; recomputing those pixels is harmless
            x = width - 17;
            median_block(&rows, x, &mut orow[x..x + 16]);
            x = width - 1;
        }
        median3x3_rows(src, width, height, y, y + 1, &mut orow[..1], 0, 1);
        if x < width {
            let n = width - x;
            median3x3_rows(src, width, height, y, y + 1, &mut orow[x..], x, n);
        }
    }
}

/// Medians of pixels `x..x+16` of the middle row of `rows` (`1 <= x`, `x + 17 <= width`).
#[inline(always)]
fn median_block(rows: &[&[u32]; 3], x: usize, out: &mut [f32]) {
    let mut p = [[0u32; 16]; 9];
    for (r, row) in rows.iter().enumerate() {
        for (dx, slot) in p[r * 3..r * 3 + 3].iter_mut().enumerate() {
            slot.copy_from_slice(&row[x + dx - 1..x + dx + 15]);
        }
    }
    let mut mx = [0u32; 16];
    for q in &p {
        for i in 0..16 {
            mx[i] = mx[i].max(q[i]);
        }
    }
    let [
        mut p0,
        mut p1,
        mut p2,
        mut p3,
        mut p4,
        mut p5,
        mut p6,
        mut p7,
        mut p8,
    ] = p;
    sort2(&mut p1, &mut p2);
    sort2(&mut p4, &mut p5);
    sort2(&mut p7, &mut p8);
    sort2(&mut p0, &mut p1);
    sort2(&mut p3, &mut p4);
    sort2(&mut p6, &mut p7);
    sort2(&mut p1, &mut p2);
    sort2(&mut p4, &mut p5);
    sort2(&mut p7, &mut p8);
    sort2(&mut p0, &mut p3);
    sort2(&mut p5, &mut p8);
    sort2(&mut p4, &mut p7);
    sort2(&mut p3, &mut p6);
    sort2(&mut p1, &mut p4);
    sort2(&mut p2, &mut p5);
    sort2(&mut p4, &mut p7);
    sort2(&mut p4, &mut p2);
    sort2(&mut p6, &mut p4);
    sort2(&mut p4, &mut p2);
    let any_nan = mx.iter().any(|&m| m >= NAN_KEY);
    if !any_nan {
        for i in 0..16 {
            out[i] = f32::from_bits(p4[i]);
        }
    } else {
        // windows with holes: the lower median of the valid values, from a full sort
        // (invalid keys sort last) and the count of invalid values
        let mut q = [[0u32; 16]; 9];
        for (r, row) in rows.iter().enumerate() {
            for (dx, slot) in q[r * 3..r * 3 + 3].iter_mut().enumerate() {
                slot.copy_from_slice(&row[x + dx - 1..x + dx + 15]);
            }
        }
        let centre = q[4];
        let mut nan = [0u32; 16];
        for v in &q {
            for i in 0..16 {
                nan[i] += (v[i] >= NAN_KEY) as u32;
            }
        }
        sort9(&mut q);
        for i in 0..16 {
            let k = (9 - nan[i]).max(1);
            let mut m = q[0][i];
            for (j, v) in q.iter().enumerate().take(5).skip(1) {
                m = if (k - 1) / 2 == j as u32 { v[i] } else { m };
            }
            out[i] = if centre[i] >= NAN_KEY {
                f32::NAN
            } else {
                f32::from_bits(m)
            };
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn median_removes_outlier_keeps_edges_and_invalid() {
        let (w, h) = (5, 4);
        let mut d = vec![3.0f32; w * h];
        for y in 0..h {
            for x in 3..w {
                d[y * w + x] = 9.0; // a vertical step edge
            }
        }
        d[w + 1] = 40.0; // outlier
        d[2 * w + 1] = f32::NAN;
        let mut out = vec![0f32; w * h];
        median3x3_rows(&d, w, h, 0, h, &mut out, 0, w);
        assert_eq!(out[w + 1], 3.0);
        assert!(out[2 * w + 1].is_nan());
        assert_eq!(out[2], 3.0);
        assert_eq!(out[3], 9.0);
        // partial rows
        let mut part = vec![0f32; 2 * w];
        median3x3_rows(&d, w, h, 1, 3, &mut part, 0, w);
        assert!(
            part.iter()
                .zip(&out[w..3 * w])
                .all(|(a, b)| a.to_bits() == b.to_bits())
        );
    }

    #[test]
    fn vector_median_equals_scalar_median() {
        let (w, h) = (53, 7);
        let mut d: Vec<f32> = (0..w * h)
            .map(|i| ((i * 7919) % 97) as f32 * 0.37)
            .collect();
        for i in (0..w * h).step_by(11) {
            d[i] = f32::NAN;
        }
        let mut keys = vec![0u32; w * h];
        to_keys(&d, &mut keys);
        let mut a = vec![0f32; w * h];
        let mut b = vec![0f32; w * h];
        median3x3_rows(&d, w, h, 0, h, &mut a, 0, w);
        median3x3_keys_rows(&keys, &d, w, h, 0, h, &mut b);
        for (i, (x, y)) in a.iter().zip(&b).enumerate() {
            assert_eq!(x.to_bits(), y.to_bits(), "i={i} {x} {y}");
        }
        // a map without holes takes the vector path everywhere but the borders
        let d: Vec<f32> = (0..w * h).map(|i| ((i * 31) % 13) as f32).collect();
        to_keys(&d, &mut keys);
        median3x3_rows(&d, w, h, 0, h, &mut a, 0, w);
        median3x3_keys_rows(&keys, &d, w, h, 0, h, &mut b);
        assert!(a.iter().zip(&b).all(|(x, y)| x.to_bits() == y.to_bits()));
    }

    #[test]
    fn saturated_plateaus_are_invalidated() {
        use crate::census::{pad_replicate, padded_height, padded_width};
        let (w, h) = (10, 4);
        let mut img: Vec<u8> = (0..w * h).map(|i| (i * 37 % 200) as u8 + 20).collect();
        for y in 0..h {
            for x in 0..6 {
                img[y * w + x] = 255;
            }
        }
        let mut pad = vec![0u8; padded_width(w) * padded_height(h)];
        pad_replicate(&img, 1, w, h, &mut pad);
        let mut d = vec![1.0f32; w * h];
        let mut scratch = vec![0u8; 2 * (w + 6)];
        invalidate_saturated_rows(&pad, w, 0, h, &mut scratch, &mut d);
        for y in 0..h {
            // columns 0..=2 have an all-255 7x7 window (border replicated), column 3 touches texture
            assert!((0..3).all(|x| d[y * w + x].is_nan()));
            assert!((3..w).all(|x| d[y * w + x] == 1.0));
        }
    }
}
