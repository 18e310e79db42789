//! Scores of a left disparity map against ground truth: bad-1, bad-2, mean absolute error and
//! density on the scored pixels, invalid disparities counted as bad.

use super::scene::EvalError;
use serde::Serialize;

/// Scores of one disparity map; percentages in `0..=100`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Scores {
    /// Scored pixels with error > 1 px or no disparity (%).
    pub bad1: f64,
    /// Scored pixels with error > 2 px or no disparity (%).
    pub bad2: f64,
    /// Mean absolute error over scored pixels that have a disparity (px).
    pub mae_px: f64,
    /// Scored pixels that have a disparity (%).
    pub density: f64,
    /// Number of scored pixels.
    pub eval_pixels: usize,
}

/// Score `disp` (NaN = invalid) against `gt` on the pixels where `mask` is true and `gt` is known.
/// Invalid disparities count as bad.
pub fn score(disp: &[f32], gt: &[f32], mask: &[bool]) -> Result<Scores, EvalError> {
    if disp.len() != gt.len() || mask.len() != gt.len() {
        return Err(EvalError::ScoreSize {
            got: disp.len(),
            expected: gt.len(),
        });
    }
    let (mut n, mut valid, mut b1, mut b2) = (0usize, 0usize, 0usize, 0usize);
    let mut abs = 0f64;
    for ((&d, &g), &m) in disp.iter().zip(gt).zip(mask) {
        if !m || !g.is_finite() {
            continue;
        }
        n += 1;
        if !d.is_finite() {
            b1 += 1;
            b2 += 1;
            continue;
        }
        valid += 1;
        let e = (d - g).abs() as f64;
        abs += e;
        b1 += (e > 1.0) as usize;
        b2 += (e > 2.0) as usize;
    }
    let pct = |k: usize| {
        if n == 0 {
            0.0
        } else {
            100.0 * k as f64 / n as f64
        }
    };
    Ok(Scores {
        bad1: pct(b1),
        bad2: pct(b2),
        mae_px: if valid == 0 {
            f64::NAN
        } else {
            abs / valid as f64
        },
        density: pct(valid),
        eval_pixels: n,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn score_counts_invalid_as_bad_and_ignores_masked() {
        let gt = [10.0, 10.0, 10.0, 10.0, f32::NAN, 10.0];
        let d = [10.4, 11.5, 13.0, f32::NAN, 3.0, 0.0];
        let m = [true, true, true, true, true, false];
        let s = score(&d, &gt, &m).unwrap();
        assert_eq!(s.eval_pixels, 4);
        assert_eq!(s.bad1, 75.0);
        assert_eq!(s.bad2, 50.0);
        assert_eq!(s.density, 75.0);
        assert!((s.mae_px - (0.4 + 1.5 + 3.0) / 3.0).abs() < 1e-6);
        assert!(score(&d[..5], &gt, &m).is_err());
    }
}
