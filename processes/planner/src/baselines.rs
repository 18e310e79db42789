//! The baselines of experiment V-A over the grid: Brute Force (exhaustive, parallel), Random
//! Grid Search (anytime, seeded) and Hierarchical Search (coarse to fine).

use std::f64::consts::{FRAC_PI_2, PI};

use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use rayon::prelude::*;

use crate::grid::{Axis, Grid, GridError, Workspace};
use crate::pose::PoseVector;

/// Best cell found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SearchResult {
    /// Pose.
    pub x: PoseVector,
    /// Cost.
    pub f: f64,
    /// Cost evaluations.
    pub evaluations: u64,
}

fn finite_or_inf(v: f64) -> f64 {
    if v.is_nan() { f64::INFINITY } else { v }
}

/// Every cell of `grid`, on all rayon threads; ties go to the lowest cell index, so the
/// result does not depend on the thread count.
pub fn brute_force<F: Fn(&PoseVector) -> f64 + Sync>(grid: &Grid, f: F) -> SearchResult {
    brute_force_with_progress(grid, f, |_| {})
}

/// Cells per progress report of [`brute_force_with_progress`].
pub const PROGRESS_CHUNK: u64 = 4096;

/// [`brute_force`], calling `progress(cells)` after each chunk of cells (from any thread).
pub fn brute_force_with_progress<F, P>(grid: &Grid, f: F, progress: P) -> SearchResult
where
    F: Fn(&PoseVector) -> f64 + Sync,
    P: Fn(u64) + Sync,
{
    let n = grid.len();
    let (fb, ib) = (0..n.div_ceil(PROGRESS_CHUNK))
        .into_par_iter()
        .map(|c| {
            let cells = c * PROGRESS_CHUNK..((c + 1) * PROGRESS_CHUNK).min(n);
            let len = cells.end - cells.start;
            // strict < keeps the lowest index within the chunk
            let best = cells.fold((f64::INFINITY, u64::MAX), |a, i| {
                let v = finite_or_inf(f(&grid.point(i)));
                if (v, i) < a { (v, i) } else { a }
            });
            progress(len);
            best
        })
        .reduce(
            || (f64::INFINITY, u64::MAX),
            |a, b| if (b.0, b.1) < (a.0, a.1) { b } else { a },
        );
    SearchResult {
        x: grid.point(if ib == u64::MAX { 0 } else { ib }),
        f: fb,
        evaluations: n,
    }
}

/// An anytime result: the best cell and when the best improved.
#[derive(Debug, Clone, PartialEq)]
pub struct AnytimeResult {
    /// Best cell after all evaluations.
    pub best: SearchResult,
    /// `(evaluations so far, best cost)` at each improvement.
    pub improvements: Vec<(u64, f64)>,
}

/// Cells drawn uniformly at random (with replacement) from `grid`, `evaluations` of them (at
/// least 1), reproducible from `seed`.
pub fn random_grid_search<F: FnMut(&PoseVector) -> f64>(
    grid: &Grid,
    mut f: F,
    evaluations: u64,
    seed: u64,
) -> AnytimeResult {
    let mut rng = StdRng::seed_from_u64(seed);
    let mut best = SearchResult {
        x: grid.point(0),
        f: f64::INFINITY,
        evaluations: 0,
    };
    let mut improvements = Vec::new();
    for n in 1..=evaluations.max(1) {
        let x: PoseVector =
            std::array::from_fn(|d| grid.axes[d].value(rng.random_range(0..grid.axes[d].count)));
        let v = finite_or_inf(f(&x));
        if n == 1 || v < best.f {
            best.x = x;
            best.f = v;
            improvements.push((n, v));
        }
        best.evaluations = n;
    }
    AnytimeResult { best, improvements }
}

/// Layers and resolution of the hierarchical search.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HierarchicalOptions {
    /// Number of layers.
    pub layers: usize,
    /// Angle step of the first layer (rad).
    pub angle_step: f64,
    /// Position step of the first layer (m).
    pub position_step: f64,
}

impl Default for HierarchicalOptions {
    /// The paper's: 3 layers, 60° and 25 cm, halved per layer.
    fn default() -> Self {
        Self {
            layers: 3,
            angle_step: PI / 3.0,
            position_step: 0.25,
        }
    }
}

/// Hierarchical search: the first layer brute-forces the coarse grid over `ws`; each next
/// layer halves the steps and brute-forces the cells within one previous step of the best so
/// far (5 values per axis, clipped to `ws` and to pitch ∈ [−π/2, π/2]).
pub fn hierarchical_search<F: Fn(&PoseVector) -> f64 + Sync>(
    ws: &Workspace,
    f: F,
    opts: &HierarchicalOptions,
) -> Result<SearchResult, GridError> {
    let grid = Grid::over(ws, opts.angle_step, opts.position_step)?;
    let mut best = brute_force(&grid, &f);
    let mut steps: [f64; 6] = std::array::from_fn(|d| grid.axes[d].step);
    for _ in 1..opts.layers {
        let next = steps.map(|s| 0.5 * s);
        let bounds = |d: usize| match d {
            0 | 2 => None,
            1 => Some((-FRAC_PI_2, FRAC_PI_2)),
            _ => Some((ws.lower[d - 3], ws.upper[d - 3])),
        };
        let mut axes = [grid.axes[0]; 6];
        for d in 0..6 {
            axes[d] = Axis::around(d, best.x[d], steps[d], next[d], bounds(d))?;
        }
        let layer = brute_force(&Grid { axes }, &f);
        let evaluations = best.evaluations + layer.evaluations;
        if layer.f < best.f {
            best = layer;
        }
        best.evaluations = evaluations;
        steps = next;
    }
    Ok(best)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ws() -> Workspace {
        Workspace {
            lower: [0.3, -0.6, 0.55],
            upper: [1.1, 0.6, 1.4],
        }
    }

    /// A bowl with its minimum off the grids' points.
    fn bowl(x: &PoseVector) -> f64 {
        let c = [0.33, -0.41, 1.27, 0.71, -0.13, 0.96];
        (0..6).map(|i| (x[i] - c[i]).powi(2)).sum()
    }

    #[test]
    fn brute_force_finds_the_best_cell() {
        let g = Grid::over(&ws(), PI / 4.0, 0.2).unwrap();
        let r = brute_force(&g, bowl);
        assert_eq!(r.evaluations, g.len());
        let serial = (0..g.len())
            .map(|i| (bowl(&g.point(i)), i))
            .min_by(|a, b| a.0.total_cmp(&b.0))
            .unwrap();
        assert_eq!(r.f, serial.0);
        assert_eq!(r.x, g.point(serial.1));
        let seen = std::sync::atomic::AtomicU64::new(0);
        let p = brute_force_with_progress(&g, bowl, |n| {
            seen.fetch_add(n, std::sync::atomic::Ordering::Relaxed);
        });
        assert_eq!((p.x, p.f), (r.x, r.f));
        assert_eq!(seen.into_inner(), g.len());
        // a NaN cost never wins
        let r = brute_force(&g, |x| if x[3] < 0.5 { f64::NAN } else { bowl(x) });
        assert!(r.f.is_finite());
    }

    #[test]
    fn random_search_is_seeded_anytime_and_never_better_than_brute_force() {
        let g = Grid::over(&ws(), PI / 4.0, 0.2).unwrap();
        let a = random_grid_search(&g, bowl, 3000, 7);
        let b = random_grid_search(&g, bowl, 3000, 7);
        assert_eq!(a, b);
        let c = random_grid_search(&g, bowl, 3000, 8);
        assert_ne!(a.improvements, c.improvements);
        assert_eq!(a.best.evaluations, 3000);
        assert!(
            a.improvements
                .windows(2)
                .all(|w| w[0].0 < w[1].0 && w[1].1 < w[0].1)
        );
        assert_eq!(a.improvements.last().unwrap().1, a.best.f);
        let bf = brute_force(&g, bowl);
        assert!(a.best.f >= bf.f);
        // the points drawn lie on the grid
        let on = |v: f64, ax: &Axis| {
            let k = (v - ax.start) / ax.step;
            (k - k.round()).abs() < 1e-9 && k.round() >= 0.0 && (k.round() as usize) < ax.count
        };
        assert!((0..6).all(|d| on(a.best.x[d], &g.axes[d])));
    }

    #[test]
    fn hierarchical_search_refines_toward_the_minimum() {
        let one = HierarchicalOptions {
            layers: 1,
            ..HierarchicalOptions::default()
        };
        let r1 = hierarchical_search(&ws(), bowl, &one).unwrap();
        let r3 = hierarchical_search(&ws(), bowl, &HierarchicalOptions::default()).unwrap();
        assert!(r3.f < r1.f, "{r1:?} {r3:?}");
        let coarse = Grid::over(&ws(), PI / 3.0, 0.25).unwrap();
        assert_eq!(r1.evaluations, coarse.len());
        // two refinement layers of at most 5^6 cells each
        assert!(r3.evaluations > r1.evaluations && r3.evaluations <= r1.evaluations + 2 * 15625);
        // the last layer's steps are 15° and 6.25 cm: the best lies within them of the minimum
        let c = [0.33, -0.41, 1.27, 0.71, -0.13, 0.96];
        for d in 0..3 {
            assert!((r3.x[d] - c[d]).abs() <= PI / 12.0, "{d}: {r3:?}");
        }
        for d in 3..6 {
            assert!((r3.x[d] - c[d]).abs() <= 0.0625 + 1e-9, "{d}: {r3:?}");
        }
    }
}
