//! Speckle filter: connected regions of similar disparity smaller than a size are invalidated.
//! Same rule as OpenCV's `filterSpeckles` (4-connectivity, neighbours joined when their
//! disparities differ by at most `max_diff`), on `f32` disparities with NaN = invalid.

/// Preallocated buffers of [`filter_speckles`] for one image size.
///
/// The filter works on runs: maximal horizontal segments of valid pixels whose neighbours are
/// within `max_diff`. Runs of adjacent rows are joined (union-find) where some column of their
/// overlap is within `max_diff` vertically, which gives exactly the 4-connected regions.
#[derive(Debug, Clone)]
pub struct SpeckleWorkspace {
    /// Per run: first column, one past the last column, row.
    runs: Vec<(u32, u32, u32)>,
    parent: Vec<u32>,
    /// Per run: its length; after the unions, per root: the region size.
    size: Vec<u32>,
    pinned: Vec<bool>,
    cap: usize,
}

impl SpeckleWorkspace {
    /// Buffers for images of `width * height` pixels.
    pub fn new(width: usize, height: usize) -> Self {
        // every pixel may be a run of its own
        let cap = width * height;
        Self {
            runs: Vec::with_capacity(cap),
            parent: Vec::with_capacity(cap),
            size: Vec::with_capacity(cap),
            pinned: Vec::with_capacity(cap),
            cap,
        }
    }
}

#[inline(always)]
fn find(parent: &mut [u32], mut i: u32) -> u32 {
    while parent[i as usize] != i {
        let p = parent[i as usize];
        parent[i as usize] = parent[p as usize];
        i = p;
    }
    i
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
    if max_size == 0 || disp.len() != n || ws.cap != n {
        return 0;
    }
    let SpeckleWorkspace {
        runs,
        parent,
        size,
        pinned,
        ..
    } = ws;
    runs.clear();
    parent.clear();
    size.clear();
    pinned.clear();
    let mut prev_row = 0..0;
    for y in 0..height {
        let row = &disp[y * width..(y + 1) * width];
        let first = runs.len();
        let pin = (keep_top && y == 0) || (keep_bottom && y + 1 == height);
        let mut x = 0;
        while x < width {
            if row[x].is_nan() {
                x += 1;
                continue;
            }
            let start = x;
            x += 1;
            while x < width && (row[x] - row[x - 1]).abs() <= max_diff {
                x += 1;
            }
            let id = runs.len() as u32;
            runs.push((start as u32, x as u32, y as u32));
            parent.push(id);
            size.push((x - start) as u32);
            pinned.push(pin);
        }
        let cur_row = first..runs.len();
        if y > 0 {
            let up = &disp[(y - 1) * width..y * width];
            let (mut i, mut j) = (prev_row.start, cur_row.start);
            while i < prev_row.end && j < cur_row.end {
                let (a0, a1, _) = runs[i];
                let (b0, b1, _) = runs[j];
                let (lo, hi) = (a0.max(b0) as usize, a1.min(b1) as usize);
                if lo < hi && (lo..hi).any(|x| (row[x] - up[x]).abs() <= max_diff) {
                    let (ra, rb) = (find(parent, i as u32), find(parent, j as u32));
                    if ra != rb {
                        parent[ra.max(rb) as usize] = ra.min(rb);
                    }
                }
                if a1 < b1 {
                    i += 1;
                } else {
                    j += 1;
                }
            }
        }
        prev_row = cur_row;
    }
    // region sizes and pins at the roots (a root's index is below its members')
    for r in 0..runs.len() {
        let root = find(parent, r as u32) as usize;
        parent[r] = root as u32;
        if root != r {
            size[root] += size[r];
            pinned[root] |= pinned[r];
        }
    }
    let mut removed = 0;
    for (r, &(x0, x1, y)) in runs.iter().enumerate() {
        let root = parent[r] as usize;
        if (size[root] as usize) < max_size && !pinned[root] {
            let o = y as usize * width;
            disp[o + x0 as usize..o + x1 as usize].fill(f32::NAN);
            removed += (x1 - x0) as usize;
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

#[cfg(test)]
mod reference_tests {
    use super::*;

    /// The flood fill the run-based filter replaced.
    fn flood(
        disp: &mut [f32],
        w: usize,
        h: usize,
        max_size: usize,
        max_diff: f32,
        top: bool,
        bottom: bool,
    ) -> usize {
        let n = w * h;
        let mut labels = vec![0u32; n];
        let mut bad = vec![false];
        let mut removed = 0;
        for start in 0..n {
            if labels[start] != 0 || disp[start].is_nan() {
                continue;
            }
            let label = bad.len() as u32;
            labels[start] = label;
            let mut stack = vec![start];
            let (mut count, mut pinned) = (0, false);
            while let Some(p) = stack.pop() {
                count += 1;
                let (x, y) = (p % w, p / w);
                pinned |= (top && y == 0) || (bottom && y + 1 == h);
                let mut nb = Vec::new();
                if x > 0 {
                    nb.push(p - 1);
                }
                if x + 1 < w {
                    nb.push(p + 1);
                }
                if y > 0 {
                    nb.push(p - w);
                }
                if y + 1 < h {
                    nb.push(p + w);
                }
                for q in nb {
                    if labels[q] == 0 && !disp[q].is_nan() && (disp[q] - disp[p]).abs() <= max_diff
                    {
                        labels[q] = label;
                        stack.push(q);
                    }
                }
            }
            let b = count < max_size && !pinned;
            bad.push(b);
            if b {
                removed += count;
            }
        }
        for (d, &l) in disp.iter_mut().zip(&labels) {
            if bad[l as usize] {
                *d = f32::NAN;
            }
        }
        removed
    }

    #[test]
    fn runs_equal_flood_fill() {
        let (w, h) = (37, 23);
        let mut seed = 12345u64;
        let mut rnd = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 33) as u32
        };
        let mut ws = SpeckleWorkspace::new(w, h);
        for trial in 0..40 {
            let levels = 2 + trial % 5;
            let d: Vec<f32> = (0..w * h)
                .map(|_| {
                    let r = rnd();
                    if r % 9 == 0 {
                        f32::NAN
                    } else {
                        (r % levels as u32) as f32 * 1.5 + (r % 3) as f32 * 0.3
                    }
                })
                .collect();
            for (top, bottom) in [(false, false), (true, false), (true, true)] {
                let (mut a, mut b) = (d.clone(), d.clone());
                let ra = filter_speckles_band(&mut a, w, h, 6, 1.0, top, bottom, &mut ws);
                let rb = flood(&mut b, w, h, 6, 1.0, top, bottom);
                assert_eq!(ra, rb, "trial {trial}");
                assert!(
                    a.iter().zip(&b).all(|(x, y)| x.to_bits() == y.to_bits()),
                    "trial {trial}"
                );
            }
        }
    }
}
