//! The Reachability Subspace baseline of experiment V-A: grid cells ranked by how many sampled
//! arm configurations reach them, then evaluated best-ranked first (anytime).
//!
//! Both arms must reach a handover, so a cell's rank is the smaller of two counts: random
//! giver configurations whose hand falls in the cell, and random taker configurations whose
//! hand implies (through the grasp pair) a giver hand in the cell. Cells either arm never
//! reached are not ranked.

use std::collections::HashMap;

use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use robot::{ArmModel, JointVector};

use crate::baselines::{AnytimeResult, SearchResult};
use crate::grid::Grid;
use crate::pose::{PoseVector, pose_vector};
use crate::problem::Problem;

/// A ranked cell.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RankedCell {
    /// Cell index in the grid.
    pub cell: u64,
    /// Giver configurations that reach it.
    pub giver: u32,
    /// Taker configurations that reach it.
    pub taker: u32,
}

fn random_q(arm: &ArmModel, rng: &mut StdRng) -> JointVector {
    std::array::from_fn(|i| rng.random_range(arm.lower[i]..=arm.upper[i]))
}

/// Rank the cells of `grid` from `samples` random configurations of each arm (seeded):
/// decreasing `min(giver, taker)`, then decreasing total, then cell index.
pub fn rank_cells(
    problem: &Problem<'_>,
    grid: &Grid,
    samples: usize,
    seed: u64,
) -> Vec<RankedCell> {
    let m = problem.model();
    let spec = problem.spec();
    let giver = m.arm(spec.direction.giver());
    let taker = m.arm(spec.direction.taker());
    let giver_from_taker = problem.taker_in_giver().inverse();
    let mut rng = StdRng::seed_from_u64(seed);
    let mut counts: HashMap<u64, (u32, u32)> = HashMap::new();
    for _ in 0..samples {
        let h = giver.hand_frame_unchecked(&random_q(giver, &mut rng));
        if let Some(c) = grid.cell_of(&pose_vector(&h.r, &h.p)) {
            counts.entry(c).or_default().0 += 1;
        }
        let t = taker.hand_frame_unchecked(&random_q(taker, &mut rng));
        let g = t.mul(&giver_from_taker);
        if let Some(c) = grid.cell_of(&pose_vector(&g.r, &g.p)) {
            counts.entry(c).or_default().1 += 1;
        }
    }
    let mut ranked: Vec<RankedCell> = counts
        .into_iter()
        .filter(|(_, (g, t))| *g > 0 && *t > 0)
        .map(|(cell, (giver, taker))| RankedCell { cell, giver, taker })
        .collect();
    ranked.sort_by_key(|r| {
        (
            std::cmp::Reverse((r.giver.min(r.taker), r.giver + r.taker)),
            r.cell,
        )
    });
    ranked
}

/// Evaluate the ranked cells in order, at most `evaluations` of them; `None` when no cell is
/// ranked.
pub fn reachability_search<F: FnMut(&PoseVector) -> f64>(
    grid: &Grid,
    ranking: &[RankedCell],
    mut f: F,
    evaluations: usize,
) -> Option<AnytimeResult> {
    let mut best: Option<SearchResult> = None;
    let mut improvements = Vec::new();
    for (n, r) in ranking.iter().take(evaluations).enumerate() {
        let x = grid.point(r.cell);
        let mut v = f(&x);
        if v.is_nan() {
            v = f64::INFINITY;
        }
        let n = n as u64 + 1;
        if best.is_none_or(|b| v < b.f) {
            best = Some(SearchResult {
                x,
                f: v,
                evaluations: n,
            });
            improvements.push((n, v));
        }
        if let Some(b) = best.as_mut() {
            b.evaluations = n;
        }
    }
    best.map(|best| AnytimeResult { best, improvements })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::Workspace;
    use robot::RobotModel;

    #[test]
    fn ranked_cells_are_reached_by_both_arms_and_ordered() {
        let m = RobotModel::default_herb();
        let p = Problem::example(&m).unwrap();
        let ws = Workspace::handover(&m).unwrap();
        let grid = Grid::over(&ws, std::f64::consts::FRAC_PI_2, 0.3).unwrap();
        let ranking = rank_cells(&p, &grid, 20_000, 5);
        assert!(!ranking.is_empty());
        assert_eq!(ranking, rank_cells(&p, &grid, 20_000, 5));
        let key = |r: &RankedCell| (r.giver.min(r.taker), r.giver + r.taker);
        assert!(ranking.windows(2).all(|w| key(&w[0]) >= key(&w[1])));
        assert!(ranking.iter().all(|r| r.giver > 0 && r.taker > 0));
        // the top cells are more often feasible than random ones: at least one of the top 20
        let r = reachability_search(&grid, &ranking, |x| crate::cost::cost(&p, x), 20).unwrap();
        assert!(r.best.f < crate::cost::COLLISION_PENALTY, "{r:?}");
        assert_eq!(r.best.evaluations, 20.min(ranking.len()) as u64);
        assert!(reachability_search(&grid, &[], |_| 0.0, 10).is_none());
    }
}
