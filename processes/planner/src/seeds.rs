//! Guess selection (paper IV-C): a nearest-neighbour search in the space of regrasping phases
//! over examples whose best configuration was found offline by a sparse grid search.

use kiddo::{ImmutableKdTree, SquaredEuclidean};
use serde::{Deserialize, Serialize};

use crate::baselines::brute_force;
use crate::cost::cost;
use crate::grid::Grid;
use crate::pose::PoseVector;
use crate::problem::{Direction, Problem, ProblemSpec};

/// Length of a regrasping-phase descriptor.
pub const DESCRIPTOR_LEN: usize = 15;

/// A regrasping phase as a point for Euclidean search: the giver's grasp point (m), the
/// taker's grasp point (m), the giver hand's x and z axes and the taker hand's z axis (the
/// approach). Positions and unit axes have comparable spreads over a workspace of ~1 m.
pub fn descriptor(spec: &ProblemSpec) -> [f64; DESCRIPTOR_LEN] {
    let g = &spec.giver_grasp;
    let t = &spec.taker_grasp;
    let parts = [
        g.position,
        t.position,
        g.rotation.column(0).into_owned(),
        g.rotation.column(2).into_owned(),
        t.rotation.column(2).into_owned(),
    ];
    std::array::from_fn(|i| parts[i / 3][i % 3])
}

/// One training example.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SeedEntry {
    /// Who gives.
    pub direction: Direction,
    /// Its regrasping phase, [`descriptor`].
    pub descriptor: [f64; DESCRIPTOR_LEN],
    /// Best giver hand pose found offline.
    pub x: PoseVector,
    /// Its cost.
    pub cost: f64,
}

/// A database that cannot be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SeedError {
    /// An entry has a NaN or infinite component.
    #[error("entry {0}: not finite")]
    NotFinite(usize),
    /// The k-d tree could not be built.
    #[error("k-d tree: {0}")]
    Tree(String),
}

/// Training examples with one k-d tree per direction.
#[derive(Debug)]
pub struct SeedDatabase {
    entries: Vec<SeedEntry>,
    /// Per direction (right-to-left, left-to-right): the tree and its entries' indices.
    trees: [Option<(ImmutableKdTree<f64, DESCRIPTOR_LEN>, Vec<usize>)>; 2],
}

fn direction_index(d: Direction) -> usize {
    match d {
        Direction::RightToLeft => 0,
        Direction::LeftToRight => 1,
    }
}

impl SeedDatabase {
    /// Index the entries.
    pub fn new(entries: Vec<SeedEntry>) -> Result<Self, SeedError> {
        for (i, e) in entries.iter().enumerate() {
            if !(e.descriptor.iter().chain(&e.x).all(|v| v.is_finite()) && e.cost.is_finite()) {
                return Err(SeedError::NotFinite(i));
            }
        }
        let mut trees = [None, None];
        for d in [Direction::RightToLeft, Direction::LeftToRight] {
            let idx: Vec<usize> = (0..entries.len())
                .filter(|&i| entries[i].direction == d)
                .collect();
            if idx.is_empty() {
                continue;
            }
            let points: Vec<[f64; DESCRIPTOR_LEN]> =
                idx.iter().map(|&i| entries[i].descriptor).collect();
            let tree = ImmutableKdTree::new_from_slice(&points)
                .map_err(|e| SeedError::Tree(format!("{e:?}")))?;
            trees[direction_index(d)] = Some((tree, idx));
        }
        Ok(Self { entries, trees })
    }

    /// The entries.
    pub fn entries(&self) -> &[SeedEntry] {
        &self.entries
    }

    /// The entry of the same direction nearest `spec`, and the Euclidean distance to it.
    pub fn nearest(&self, spec: &ProblemSpec) -> Option<(&SeedEntry, f64)> {
        let (tree, idx) = self.trees[direction_index(spec.direction)].as_ref()?;
        let q = descriptor(spec);
        let r = tree
            .query(&q)
            .nearest_one::<SquaredEuclidean<f64>>()
            .execute();
        let e = &self.entries[*idx.get(r.item as usize)?];
        Some((e, r.distance.sqrt()))
    }

    /// The `k` entries of the same direction nearest `spec`, nearest first, with their
    /// Euclidean distances.
    pub fn nearest_k(&self, spec: &ProblemSpec, k: usize) -> Vec<(&SeedEntry, f64)> {
        let (Some((tree, idx)), Some(k)) = (
            self.trees[direction_index(spec.direction)].as_ref(),
            std::num::NonZeroUsize::new(k),
        ) else {
            return Vec::new();
        };
        let q = descriptor(spec);
        let found = tree
            .query(&q)
            .nearest_n::<SquaredEuclidean<f64>>(k)
            .execute();
        let mut out: Vec<(&SeedEntry, f64)> = found
            .into_iter()
            .filter_map(|r| Some((&self.entries[*idx.get(r.item as usize)?], r.distance.sqrt())))
            .collect();
        out.sort_by(|a, b| a.1.total_cmp(&b.1));
        out
    }

    /// The poses of the `k` entries nearest `problem`'s phase, nearest first, then the
    /// problem's default guess (the only guess when there is no entry of its direction).
    pub fn guesses(&self, problem: &Problem<'_>, k: usize) -> Vec<PoseVector> {
        let mut g: Vec<PoseVector> = self
            .nearest_k(problem.spec(), k)
            .into_iter()
            .map(|(e, _)| e.x)
            .collect();
        g.push(problem.default_guess());
        g
    }

    /// The guess for `problem`: the nearest entry's pose, or the problem's default guess when
    /// there is no entry of its direction.
    pub fn guess(&self, problem: &Problem<'_>) -> PoseVector {
        self.nearest(problem.spec())
            .map_or_else(|| problem.default_guess(), |(e, _)| e.x)
    }
}

/// A training example: the best cell of a (sparse) grid for `problem`.
pub fn train_entry(problem: &Problem<'_>, grid: &Grid) -> SeedEntry {
    let best = brute_force(grid, |x| cost(problem, x));
    SeedEntry {
        direction: problem.spec().direction,
        descriptor: descriptor(problem.spec()),
        x: best.x,
        cost: best.f,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::Axis;
    use rand::rngs::StdRng;
    use rand::{RngExt, SeedableRng};
    use robot::RobotModel;

    #[test]
    fn nearest_matches_a_linear_scan_and_respects_the_direction() {
        let m = RobotModel::default_herb();
        let spec = Problem::example(&m).unwrap().spec().clone();
        let mut rng = StdRng::seed_from_u64(3);
        let entries: Vec<SeedEntry> = (0..200)
            .map(|k| SeedEntry {
                direction: if k % 3 == 0 {
                    Direction::LeftToRight
                } else {
                    Direction::RightToLeft
                },
                descriptor: std::array::from_fn(|_| rng.random_range(-1.0..1.0)),
                x: [k as f64; 6],
                cost: 1.0,
            })
            .collect();
        let db = SeedDatabase::new(entries.clone()).unwrap();
        let q = descriptor(&spec);
        // the nearest and the k nearest, nearest first, as a sorted linear scan
        let mut sorted: Vec<(f64, &SeedEntry)> = entries
            .iter()
            .filter(|e| e.direction == Direction::RightToLeft)
            .map(|e| {
                let d2: f64 = (0..DESCRIPTOR_LEN)
                    .map(|i| (e.descriptor[i] - q[i]).powi(2))
                    .sum();
                (d2.sqrt(), e)
            })
            .collect();
        sorted.sort_by(|a, b| a.0.total_cmp(&b.0));
        let (e, d) = db.nearest(&spec).unwrap();
        assert_eq!(e, sorted[0].1);
        assert!((d - sorted[0].0).abs() < 1e-12);
        let k = db.nearest_k(&spec, 10);
        assert_eq!(k.len(), 10);
        for (i, (e, d)) in k.iter().enumerate() {
            assert_eq!(*e, sorted[i].1);
            assert!((d - sorted[i].0).abs() < 1e-12);
        }
        assert!(db.nearest_k(&spec, 0).is_empty());
        let p = Problem::example(&m).unwrap();
        let g = db.guesses(&p, 3);
        assert_eq!(g.len(), 4, "3 seeds and the default guess");
        assert_eq!(g[0], e.x);
        assert_eq!(g[3], p.default_guess());
        // no entry of the other direction: no seed, the default guess
        let only_left: Vec<SeedEntry> = entries
            .into_iter()
            .filter(|e| e.direction == Direction::LeftToRight)
            .collect();
        let db = SeedDatabase::new(only_left).unwrap();
        assert!(db.nearest(&spec).is_none());
        assert_eq!(db.guesses(&p, 5), vec![p.default_guess()]);
        assert_eq!(db.guess(&p), p.default_guess());
        let mut bad = db.entries()[0];
        bad.x[2] = f64::NAN;
        assert_eq!(
            SeedDatabase::new(vec![bad]).unwrap_err(),
            SeedError::NotFinite(0)
        );
    }

    #[test]
    fn trained_entry_is_the_sparse_grid_optimum_and_seeds_its_own_phase() {
        let m = RobotModel::default_herb();
        let p = Problem::example(&m).unwrap();
        // a sparse grid (3 values per axis, 20° and 10 cm apart) through the default guess
        let g = p.default_guess();
        let step = |d: usize| if d < 3 { 20f64.to_radians() } else { 0.1 };
        let axes = std::array::from_fn(|d| Axis::around(d, g[d], step(d), step(d), None).unwrap());
        let grid = Grid { axes };
        assert_eq!(grid.len(), 729);
        let e = train_entry(&p, &grid);
        assert_eq!(e.cost, cost(&p, &e.x));
        assert!(e.cost < cost(&p, &g), "{e:?}");
        let db = SeedDatabase::new(vec![e]).unwrap();
        let (found, d) = db.nearest(p.spec()).unwrap();
        assert_eq!(d, 0.0);
        assert_eq!(db.guess(&p), found.x);
    }
}
