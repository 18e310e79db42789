//! Canny edges on an 8-bit grey image, as OpenCV's `Canny(img, low, high, 3, L2gradient)`:
//! 3x3 Sobel with replicated borders, L1 (or L2) magnitude, non-maximum suppression in four
//! direction sectors (the tan 22.5° rule), double threshold and hysteresis over 8-neighbours.
//! No smoothing inside (OpenCV's does none either); the crop it runs on is small, so plain
//! integer loops the compiler vectorises suffice.

/// Thresholds of [`canny`] on the gradient magnitude.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CannyParams {
    /// Lower hysteresis threshold.
    pub low: f32,
    /// Upper hysteresis threshold.
    pub high: f32,
    /// `sqrt(gx² + gy²)` instead of `|gx| + |gy|`.
    pub l2_gradient: bool,
}

impl Default for CannyParams {
    /// 40 / 100 on the L1 magnitude: object outlines of a 640x480 camera image, not its texture.
    fn default() -> Self {
        CannyParams {
            low: 40.0,
            high: 100.0,
            l2_gradient: false,
        }
    }
}

/// Input [`canny`] refuses.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CannyError {
    /// A buffer does not hold `width * height` pixels.
    #[error("{what} has {got} bytes, expected {expected} for the image size")]
    Size {
        /// Which buffer.
        what: &'static str,
        /// Its length.
        got: usize,
        /// `width * height`.
        expected: usize,
    },
    /// Thresholds that are not finite or not `0 <= low <= high`.
    #[error("thresholds low = {low}, high = {high}: need finite 0 <= low <= high")]
    Thresholds {
        /// Lower.
        low: f32,
        /// Upper.
        high: f32,
    },
}

/// Buffers reused across calls.
#[derive(Debug, Default)]
pub struct CannyScratch {
    gx: Vec<i32>,
    gy: Vec<i32>,
    mag: Vec<i32>,
    /// 0: not an edge, 1: weak candidate, 2: edge.
    state: Vec<u8>,
    stack: Vec<u32>,
}

/// Edges of `gray` (`width * height`, row-major) into `out`: 255 on an edge, 0 elsewhere.
pub fn canny(
    gray: &[u8],
    width: usize,
    height: usize,
    params: &CannyParams,
    s: &mut CannyScratch,
    out: &mut [u8],
) -> Result<(), CannyError> {
    let n = width * height;
    for (what, got) in [("image", gray.len()), ("output", out.len())] {
        if got != n {
            return Err(CannyError::Size {
                what,
                got,
                expected: n,
            });
        }
    }
    let (low, high) = (params.low, params.high);
    if !(low.is_finite() && high.is_finite() && 0.0 <= low && low <= high) {
        return Err(CannyError::Thresholds { low, high });
    }
    out.fill(0);
    if n == 0 {
        return Ok(());
    }
    // Integer thresholds as OpenCV takes them (L2 compares squared magnitudes).
    let (lo, hi) = if params.l2_gradient {
        ((low * low) as i64, (high * high) as i64)
    } else {
        (low.floor() as i64, high.floor() as i64)
    };
    for v in [&mut s.gx, &mut s.gy, &mut s.mag] {
        v.clear();
        v.resize(n, 0);
    }
    let at = |x: usize, y: usize| gray[y * width + x] as i32;
    for y in 0..height {
        let (ym, yp) = (y.saturating_sub(1), (y + 1).min(height - 1));
        for x in 0..width {
            let (xm, xp) = (x.saturating_sub(1), (x + 1).min(width - 1));
            let gx =
                (at(xp, ym) - at(xm, ym)) + 2 * (at(xp, y) - at(xm, y)) + (at(xp, yp) - at(xm, yp));
            let gy =
                (at(xm, yp) - at(xm, ym)) + 2 * (at(x, yp) - at(x, ym)) + (at(xp, yp) - at(xp, ym));
            let i = y * width + x;
            s.gx[i] = gx;
            s.gy[i] = gy;
            s.mag[i] = if params.l2_gradient {
                gx * gx + gy * gy
            } else {
                gx.abs() + gy.abs()
            };
        }
    }
    s.state.clear();
    s.state.resize(n, 0);
    s.stack.clear();
    // tan(22.5°) and tan(67.5°) in 15-bit fixed point, as OpenCV.
    const TG22: i64 = 13573;
    for y in 0..height {
        for x in 0..width {
            let i = y * width + x;
            let m = s.mag[i] as i64;
            if m <= lo {
                continue;
            }
            let (gx, gy) = (s.gx[i] as i64, s.gy[i] as i64);
            let (ax, ay) = (gx.abs(), gy.abs());
            let tg22x = ax * TG22;
            let ay15 = ay << 15;
            let mag = |xx: isize, yy: isize| -> i64 {
                if xx < 0 || yy < 0 || xx as usize >= width || yy as usize >= height {
                    0
                } else {
                    s.mag[yy as usize * width + xx as usize] as i64
                }
            };
            let (xi, yi) = (x as isize, y as isize);
            // OpenCV's tie rule: strictly greater than one neighbour, at least the other.
            let is_max = if ay15 < tg22x {
                m > mag(xi - 1, yi) && m >= mag(xi + 1, yi)
            } else {
                let tg67x = tg22x + (ax << 16);
                if ay15 > tg67x {
                    m > mag(xi, yi - 1) && m >= mag(xi, yi + 1)
                } else {
                    let d = if (gx ^ gy) < 0 { -1 } else { 1 };
                    m > mag(xi - d, yi - 1) && m > mag(xi + d, yi + 1)
                }
            };
            if is_max {
                if m > hi {
                    s.state[i] = 2;
                    s.stack.push(i as u32);
                } else {
                    s.state[i] = 1;
                }
            }
        }
    }
    while let Some(i) = s.stack.pop() {
        let (x, y) = (i as usize % width, i as usize / width);
        out[i as usize] = 255;
        for yy in y.saturating_sub(1)..(y + 2).min(height) {
            for xx in x.saturating_sub(1)..(x + 2).min(width) {
                let j = yy * width + xx;
                if s.state[j] == 1 {
                    s.state[j] = 2;
                    s.stack.push(j as u32);
                }
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_square_has_a_closed_outline_and_flat_areas_none() {
        let (w, h) = (32, 24);
        let img: Vec<u8> = (0..w * h)
            .map(|i| {
                let (x, y) = (i % w, i / w);
                if (8..20).contains(&x) && (6..16).contains(&y) {
                    200
                } else {
                    30
                }
            })
            .collect();
        let mut out = vec![0; w * h];
        canny(
            &img,
            w,
            h,
            &CannyParams::default(),
            &mut CannyScratch::default(),
            &mut out,
        )
        .unwrap();
        let edges = out.iter().filter(|&&v| v == 255).count();
        // One pixel wide around the 12 x 10 square.
        assert!((36..=48).contains(&edges), "{edges}");
        assert_eq!(out[0], 0);
        assert_eq!(out[12 * w + 14], 0);
        let flat = vec![90; w * h];
        canny(
            &flat,
            w,
            h,
            &CannyParams::default(),
            &mut CannyScratch::default(),
            &mut out,
        )
        .unwrap();
        assert!(out.iter().all(|&v| v == 0));
    }

    #[test]
    fn bad_input_is_refused() {
        let mut s = CannyScratch::default();
        let mut out = vec![0; 4];
        let p = CannyParams::default();
        assert!(matches!(
            canny(&[0; 3], 2, 2, &p, &mut s, &mut out),
            Err(CannyError::Size { .. })
        ));
        let bad = CannyParams {
            low: 5.0,
            high: 1.0,
            l2_gradient: false,
        };
        assert!(canny(&[0; 4], 2, 2, &bad, &mut s, &mut out).is_err());
        let nan = CannyParams { low: f32::NAN, ..p };
        assert!(canny(&[0; 4], 2, 2, &nan, &mut s, &mut out).is_err());
    }
}
