//! Speckle filter: connected regions of similar disparity smaller than a size are invalidated.
//! Same rule as OpenCV's `filterSpeckles` (4-connectivity, neighbours joined when their
//! disparities differ by at most `max_diff`), on `f32` disparities with NaN = invalid.

/// Preallocated buffers of [`filter_speckles`] for one image size.
#[derive(Debug, Clone)]
pub struct SpeckleWorkspace {
    labels: Vec<u32>,
    stack: Vec<u32>,
    bad: Vec<bool>,
}

impl SpeckleWorkspace {
    /// Buffers for images of `width * height` pixels.
    pub fn new(width: usize, height: usize) -> Self {
        let n = width * height;
        Self {
            labels: vec![0; n],
            stack: Vec::with_capacity(n),
            bad: Vec::with_capacity(n + 1),
        }
    }
}

/// Invalidate (set to NaN) every 4-connected region with fewer than `max_size` pixels, where
/// neighbours belong together when `|d1 - d2| <= max_diff`. Returns the number of pixels removed.
/// Does nothing when `max_size == 0` or the workspace does not match `width * height`.
pub fn filter_speckles(
    disp: &mut [f32],
    width: usize,
    height: usize,
    max_size: usize,
    max_diff: f32,
    ws: &mut SpeckleWorkspace,
) -> usize {
    filter_speckles_band(disp, width, height, max_size, max_diff, false, false, ws)
}

/// [`filter_speckles`] on a horizontal band of a larger map: regions touching the band's first
/// row (`keep_top`) or last row (`keep_bottom`) may continue in the neighbouring band, so they
/// are kept whatever their size here. Lets bands be filtered in parallel; a region is then
/// removed only if it is small and lies entirely inside one band.
#[allow(clippy::too_many_arguments)]
pub fn filter_speckles_band(
    disp: &mut [f32],
    width: usize,
    height: usize,
    max_size: usize,
    max_diff: f32,
    keep_top: bool,
    keep_bottom: bool,
    ws: &mut SpeckleWorkspace,
) -> usize {
    let n = width * height;
    if max_size == 0 || disp.len() != n || ws.labels.len() != n {
        return 0;
    }
    ws.labels.fill(0);
    ws.bad.clear();
    ws.bad.push(false); // label 0 = unlabelled
    let mut removed = 0;
    for start in 0..n {
        if ws.labels[start] != 0 || disp[start].is_nan() {
            continue;
        }
        let label = ws.bad.len() as u32;
        ws.labels[start] = label;
        ws.stack.clear();
        ws.stack.push(start as u32);
        let mut count = 0usize;
        let mut pinned = false;
        while let Some(p) = ws.stack.pop() {
            let p = p as usize;
            count += 1;
            let dp = disp[p];
            let (x, y) = (p % width, p / width);
            pinned |= (keep_top && y == 0) || (keep_bottom && y + 1 == height);
            let visit = |q: usize, labels: &mut [u32], stack: &mut Vec<u32>| {
                let dq = disp[q];
                if labels[q] == 0 && !dq.is_nan() && (dq - dp).abs() <= max_diff {
                    labels[q] = label;
                    stack.push(q as u32);
                }
            };
            if x > 0 {
                visit(p - 1, &mut ws.labels, &mut ws.stack);
            }
            if x + 1 < width {
                visit(p + 1, &mut ws.labels, &mut ws.stack);
            }
            if y > 0 {
                visit(p - width, &mut ws.labels, &mut ws.stack);
            }
            if y + 1 < height {
                visit(p + width, &mut ws.labels, &mut ws.stack);
            }
        }
        let is_bad = count < max_size && !pinned;
        ws.bad.push(is_bad);
        if is_bad {
            removed += count;
        }
    }
    if removed > 0 {
        for (d, &l) in disp.iter_mut().zip(&ws.labels) {
            if ws.bad[l as usize] {
                *d = f32::NAN;
            }
        }
    }
    removed
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn removes_small_blobs_keeps_large_regions() {
        let (w, h) = (12, 10);
        let mut d = vec![5.0f32; w * h];
        // a 2x2 blob at disparity 20 and an isolated pixel at 9
        for (x, y) in [(3, 3), (4, 3), (3, 4), (4, 4)] {
            d[y * w + x] = 20.0;
        }
        d[8 * w + 9] = 9.0;
        d[0] = f32::NAN;
        let mut ws = SpeckleWorkspace::new(w, h);
        let removed = filter_speckles(&mut d, w, h, 5, 1.0, &mut ws);
        assert_eq!(removed, 5);
        assert!(d[3 * w + 3].is_nan() && d[8 * w + 9].is_nan());
        assert_eq!(d[1], 5.0);
        assert_eq!(d.iter().filter(|v| v.is_nan()).count(), 6);
        // a gentle slope is one region
        let mut s: Vec<f32> = (0..w * h).map(|i| (i % w) as f32 * 0.5).collect();
        assert_eq!(filter_speckles(&mut s, w, h, 50, 1.0, &mut ws), 0);
        // in a band, a small region touching a kept edge survives; an inner one does not
        let mut b = vec![5.0f32; w * h];
        b[3] = 30.0; // top row
        b[4 * w + 6] = 30.0; // inside
        b[(h - 1) * w + 2] = 30.0; // bottom row
        assert_eq!(
            filter_speckles_band(&mut b, w, h, 5, 1.0, true, false, &mut ws),
            2
        );
        assert_eq!(b[3], 30.0);
        assert!(b[4 * w + 6].is_nan() && b[(h - 1) * w + 2].is_nan());
    }
}
