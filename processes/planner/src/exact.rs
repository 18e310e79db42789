//! The paper's brute force (experiment V-A), exact and fast: the grid's true optimum, found by
//! branch and bound instead of evaluating every cell.
//!
//! The optimum of a grid is the cell of lowest cost, ties to the lowest index, as
//! [`crate::baselines::brute_force`] defines it. A feasible cell always costs less than an
//! infeasible one (see [`crate::cost`]), so once one feasible cell is known only feasible
//! cells can win, and under eq. 5 a cell's cost is at least the sum of the two arms'
//! [`robot::ik::IkSolver::displacement_bound`]s. The search:
//!
//! 1. **Bounds.** Every cell's two bounds, from closed-form elbow angles and rotation
//!    distances, a few hundred flops a cell (no arm-angle sweep). A cell where either arm has
//!    no solution at all (wrist out of reach, elbow outside its limits) can never be feasible
//!    and is dropped. The rotation of each orientation and the taker's rotation are computed
//!    once for all positions (the same arithmetic as [`Vertex::of`], so the same bits). After
//!    the coarse pass most reachable cells' bounds exceed the incumbent, and
//!    [`robot::ik::IkSolver::bound_exceeds`] tells so from dot products before the bound's
//!    inverse trigonometry runs.
//! 2. **Order.** The survivors sorted by bound, then cell index.
//! 3. **Search.** Cells in that order on every rayon thread, sharing the incumbent: the
//!    giver's IK first, the taker's only if the giver's displacement plus the taker's bound
//!    can still beat the incumbent, the collision check only if the motion does. Before each
//!    solve, [`robot::ik::IkSolver::may_have_solution_within`] proves for most cells that no
//!    solution is near enough to win (no arm angle puts J2 and J6 within the displacement
//!    left), at a fraction of the solve's cost. The search ends when the next cell's bound
//!    exceeds the incumbent.
//!
//! The same functions as [`crate::cost::evaluate`] compute each step, so the optimum is the
//! exhaustive search's, bit for bit (a test checks it against [`crate::baselines::brute_force`]
//! on small grids). The bounds only order and prune: any valid lower bound keeps the result.
//! Only when no cell is feasible does it fall back to the exhaustive search (the optimum is
//! then an infeasible cell, ranked by its penalty). Under [`CostMetric::MoveTime`] the bounds
//! are zero (reach pruning only), so the search is exact but slower.

use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::time::Instant;

use nalgebra::{Rotation3, Translation3, UnitQuaternion, Vector3};
use rayon::prelude::*;
use robot::ik::{BoundLimit, BoundReference};
use robot::math::Frame;
use robot::timing::max_displacement;

use crate::baselines::{SearchResult, brute_force_with_progress};
use crate::cost::{Vertex, motion_cost, with_contacts};
use crate::grid::Grid;
use crate::problem::{CostMetric, Problem};

/// Bounds within this (rad) of the incumbent are still searched: the IK's Newton polish may
/// move a joint by ~1e-9 from the closed-form elbow, and bounds carry rounding.
const BOUND_SLACK: f64 = 1e-6;
/// Sorted cells a worker takes at a time.
const CHUNK: usize = 64;

/// What the search did.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ExactStats {
    /// Cells of the grid.
    pub cells: u64,
    /// Cells where an arm has no solution at all (dropped by the bounds; a cell whose giver
    /// bound alone exceeds the incumbent is not checked for the taker and counts as bounded).
    pub unreachable: u64,
    /// Reachable cells never evaluated: their bound exceeded the incumbent.
    pub bounded: u64,
    /// Cells where no giver solution near enough to win can exist (no solve).
    pub giver_skipped: u64,
    /// Giver IK solves.
    pub giver_solves: u64,
    /// Giver IK solves that found no solution.
    pub giver_failures: u64,
    /// Cells where no taker solution near enough to win can exist (no taker solve).
    pub taker_skipped: u64,
    /// Taker IK solves.
    pub taker_solves: u64,
    /// Collision checks.
    pub contact_checks: u64,
    /// Seconds computing the bounds and sorting.
    pub bound_seconds: f64,
    /// Seconds of the search.
    pub search_seconds: f64,
    /// No cell was feasible: the exhaustive search ran.
    pub exhaustive_fallback: bool,
}

/// The optimum and how it was found.
#[derive(Debug, Clone, PartialEq)]
pub struct ExactResult {
    /// The optimum (its `evaluations` are the cost evaluations actually made: giver solves).
    pub best: SearchResult,
    /// Counters.
    pub stats: ExactStats,
}

/// Progress callbacks of [`exact_brute_force`].
pub struct ExactProgress<'a> {
    /// A phase starts: its name and how many units it has.
    pub phase: &'a (dyn Fn(&'static str, u64) + Sync),
    /// Units done (from any thread).
    pub advance: &'a (dyn Fn(u64) + Sync),
}

impl ExactProgress<'_> {
    /// No reporting.
    pub fn none() -> ExactProgress<'static> {
        ExactProgress {
            phase: &|_, _| {},
            advance: &|_| {},
        }
    }
}

/// The shared incumbent: the best feasible `(cost, cell)`, with its cost readable without the
/// lock (costs are positive, so their bits order like the values).
struct Incumbent {
    cost_bits: AtomicU64,
    best: Mutex<(f64, u64)>,
}

impl Incumbent {
    fn new() -> Self {
        Self {
            cost_bits: AtomicU64::new(f64::INFINITY.to_bits()),
            best: Mutex::new((f64::INFINITY, u64::MAX)),
        }
    }

    fn cost(&self) -> f64 {
        f64::from_bits(self.cost_bits.load(Ordering::Relaxed))
    }

    /// Whether `(cost, cell)` would beat the incumbent.
    fn beaten_by(&self, cost: f64, cell: u64) -> bool {
        let b = self.best.lock().unwrap_or_else(|e| e.into_inner());
        (cost, cell) < *b
    }

    fn offer(&self, cost: f64, cell: u64) {
        let mut b = self.best.lock().unwrap_or_else(|e| e.into_inner());
        if (cost, cell) < *b {
            *b = (cost, cell);
            self.cost_bits.store(cost.to_bits(), Ordering::Relaxed);
        }
    }
}

/// One orientation of the grid, computed once for all its positions.
struct Orientation {
    giver_rotation: UnitQuaternion<f64>,
    giver_matrix: nalgebra::Matrix3<f64>,
    taker_rotation: UnitQuaternion<f64>,
    /// The taker's offset from the giver's hand, in the torso frame (`R · rel.p`).
    taker_offset: Vector3<f64>,
}

impl Orientation {
    fn new(problem: &Problem<'_>, angles: [f64; 3]) -> Self {
        let rel = problem.taker_in_giver();
        // as in `Vertex::of`: `rotation_of`, `isometry_of` and `Frame::to_isometry`
        let giver_matrix = *Rotation3::from_euler_angles(angles[0], angles[1], angles[2]).matrix();
        let taker_r = giver_matrix * rel.r;
        Self {
            giver_rotation: UnitQuaternion::from_euler_angles(angles[0], angles[1], angles[2]),
            giver_matrix,
            taker_rotation: UnitQuaternion::from_rotation_matrix(
                &Rotation3::from_matrix_unchecked(taker_r),
            ),
            taker_offset: giver_matrix * rel.p,
        }
    }

    /// [`Vertex::of`] for the position `p` (the same values, bit for bit).
    fn vertex(&self, problem: &Problem<'_>, p: Vector3<f64>) -> Vertex {
        let giver = Frame {
            r: self.giver_matrix,
            p,
        };
        let taker = Frame {
            r: self.giver_matrix * problem.taker_in_giver().r,
            p: p + self.taker_offset,
        };
        Vertex {
            giver,
            taker,
            giver_target: nalgebra::Isometry3::from_parts(
                Translation3::from(p),
                self.giver_rotation,
            ),
            taker_target: nalgebra::Isometry3::from_parts(
                Translation3::from(taker.p),
                self.taker_rotation,
            ),
        }
    }
}

/// One branch-and-bound run: the problem, its grid, the counters.
struct Search<'a, 'm> {
    problem: &'a Problem<'m>,
    grid: &'a Grid,
    /// Whether the bounds apply (eq. 5); otherwise every reachable cell has bound 0.
    max_disp: bool,
    rg: BoundReference,
    rt: BoundReference,
    unreachable: AtomicU64,
    giver_skipped: AtomicU64,
    giver_solves: AtomicU64,
    giver_failures: AtomicU64,
    taker_skipped: AtomicU64,
    taker_solves: AtomicU64,
    contact_checks: AtomicU64,
    examined: AtomicU64,
}

/// Cell `index` of an axis of `count` values visited with `stride` (all when `stride` is 1;
/// with a coarser stride every `stride`-th, from the first).
fn strided(count: usize, stride: usize) -> impl Iterator<Item = usize> + Clone {
    (0..count).step_by(stride)
}

impl<'a, 'm> Search<'a, 'm> {
    fn new(problem: &'a Problem<'m>, grid: &'a Grid) -> Self {
        let spec = problem.spec();
        Self {
            problem,
            grid,
            max_disp: problem.options().metric == CostMetric::MaxDisplacement,
            rg: problem.giver_ik().bound_reference(&spec.q_giver),
            rt: problem.taker_ik().bound_reference(&spec.q_taker),
            unreachable: AtomicU64::new(0),
            giver_skipped: AtomicU64::new(0),
            giver_solves: AtomicU64::new(0),
            giver_failures: AtomicU64::new(0),
            taker_skipped: AtomicU64::new(0),
            taker_solves: AtomicU64::new(0),
            contact_checks: AtomicU64::new(0),
            examined: AtomicU64::new(0),
        }
    }

    /// Sort keys `(bound, cell)` of the cells visited with `stride` whose bound is at most
    /// `cutoff` (plus the slack), skipping those a pass with `skip_stride` visited; cells an
    /// arm cannot reach are counted, not kept.
    fn bounds(
        &self,
        stride: usize,
        skip_stride: Option<usize>,
        cutoff: f64,
        progress: &ExactProgress<'_>,
    ) -> Vec<(f64, u64)> {
        let a = &self.grid.axes;
        let n = |d: usize| a[d].count as u64;
        let orientations: Vec<[usize; 3]> = strided(a[0].count, stride)
            .flat_map(|r| {
                strided(a[1].count, stride)
                    .flat_map(move |p| strided(a[2].count, stride).map(move |y| [r, p, y]))
            })
            .collect();
        let on = |k: usize, s: usize| k.is_multiple_of(s);
        // every cell is kept under `CostMetric::MoveTime` (its bounds are 0)
        let limit = if self.max_disp {
            cutoff + BOUND_SLACK
        } else {
            f64::INFINITY
        };
        let giver_limit = BoundLimit::new(limit);
        let mut keys: Vec<(f64, u64)> = orientations
            .par_iter()
            .map(|&[r, p, y]| {
                let angles = [a[0].value(r), a[1].value(p), a[2].value(y)];
                let o = Orientation::new(self.problem, angles);
                let taker_r = o.giver_matrix * self.problem.taker_in_giver().r;
                let bo_g = self
                    .problem
                    .giver_ik()
                    .bound_orientation(&o.giver_matrix, &self.rg);
                let bo_t = self
                    .problem
                    .taker_ik()
                    .bound_orientation(&taker_r, &self.rt);
                let base = ((r as u64 * n(1) + p as u64) * n(2) + y as u64) * n(3);
                let orientation_on_coarse =
                    skip_stride.is_some_and(|s| on(r, s) && on(p, s) && on(y, s));
                let mut out = Vec::new();
                let (mut lost, mut visited) = (0u64, 0u64);
                for ix in strided(a[3].count, stride) {
                    for iy in strided(a[4].count, stride) {
                        for iz in strided(a[5].count, stride) {
                            if orientation_on_coarse
                                && skip_stride.is_some_and(|s| on(ix, s) && on(iy, s) && on(iz, s))
                            {
                                continue;
                            }
                            visited += 1;
                            let pos = Vector3::new(a[3].value(ix), a[4].value(iy), a[5].value(iz));
                            let ik = (self.problem.giver_ik(), self.problem.taker_ik());
                            // most reachable cells cannot win: tell so without the bound's
                            // inverse trigonometry (`bound_exceeds`), then compute it
                            match ik.0.bound_exceeds(&bo_g, &pos, &self.rg, &giver_limit) {
                                None => {
                                    lost += 1;
                                    continue;
                                }
                                Some(true) => continue, // reachable perhaps, but it cannot win
                                Some(false) => {}
                            }
                            let Some(bg) = ik.0.displacement_bound_at(&bo_g, &pos, &self.rg) else {
                                lost += 1; // not expected: `bound_exceeds` tests the same reach
                                continue;
                            };
                            if bg > limit {
                                continue;
                            }
                            let pt = pos + o.taker_offset;
                            let taker_limit = BoundLimit::new(limit - bg);
                            match ik.1.bound_exceeds(&bo_t, &pt, &self.rt, &taker_limit) {
                                None => {
                                    lost += 1;
                                    continue;
                                }
                                Some(true) => continue,
                                Some(false) => {}
                            }
                            let Some(bt) = ik.1.displacement_bound_at(&bo_t, &pt, &self.rt) else {
                                lost += 1;
                                continue;
                            };
                            let b = if self.max_disp { bg + bt } else { 0.0 };
                            if b <= limit {
                                let cell =
                                    ((base + ix as u64) * n(4) + iy as u64) * n(5) + iz as u64;
                                out.push((b, cell));
                            }
                        }
                    }
                }
                self.unreachable.fetch_add(lost, Ordering::Relaxed);
                (progress.advance)(visited);
                out
            })
            .flatten()
            .collect();
        keys.par_sort_unstable_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        keys
    }

    /// Search `keys` in order on every rayon thread, improving `inc`.
    fn search(&self, keys: &[(f64, u64)], inc: &Incumbent, progress: &ExactProgress<'_>) {
        let next = AtomicUsize::new(0);
        let done = AtomicBool::new(false);
        let worker = || {
            while !done.load(Ordering::Relaxed) {
                let start = next.fetch_add(CHUNK, Ordering::Relaxed);
                if start >= keys.len() {
                    return;
                }
                let chunk = &keys[start..(start + CHUNK).min(keys.len())];
                for (n, &(bound, cell)) in chunk.iter().enumerate() {
                    if bound > inc.cost() + BOUND_SLACK {
                        done.store(true, Ordering::Relaxed);
                        self.examined.fetch_add(n as u64, Ordering::Relaxed);
                        (progress.advance)(n as u64);
                        return;
                    }
                    self.evaluate(cell, inc);
                }
                self.examined
                    .fetch_add(chunk.len() as u64, Ordering::Relaxed);
                (progress.advance)(chunk.len() as u64);
            }
        };
        rayon::scope(|s| {
            for _ in 0..rayon::current_num_threads() {
                s.spawn(|_| worker());
            }
        });
    }

    /// Evaluate one cell as far as it can still beat the incumbent.
    fn evaluate(&self, cell: u64, inc: &Incumbent) {
        let (problem, spec) = (self.problem, self.problem.spec());
        let x = self.grid.point(cell);
        let v = Orientation::new(problem, [x[0], x[1], x[2]])
            .vertex(problem, Vector3::new(x[3], x[4], x[5]));
        // under eq. 5, the taker's bound (0 under the move time, where bounds do not apply)
        let bt = if self.max_disp {
            problem
                .taker_ik()
                .displacement_bound(&v.taker_target, &self.rt)
                .unwrap_or(0.0)
        } else {
            0.0
        };
        // a solve only where a solution near enough to win may exist (a proof over the arm
        // angle, `IkSolver::may_have_solution_within`): the giver's within the incumbent less
        // the taker's bound
        if self.max_disp {
            let reach = inc.cost() + BOUND_SLACK - bt;
            if !problem
                .giver_ik()
                .may_have_solution_within(&v.giver_target, &spec.q_giver, reach)
            {
                self.giver_skipped.fetch_add(1, Ordering::Relaxed);
                return;
            }
        }
        self.giver_solves.fetch_add(1, Ordering::Relaxed);
        let Ok(g) = v.solve_giver(problem) else {
            self.giver_failures.fetch_add(1, Ordering::Relaxed);
            return;
        };
        if self.max_disp {
            let dg = max_displacement(&spec.q_giver, &g.q);
            if dg + bt > inc.cost() + BOUND_SLACK {
                return;
            }
            let reach = inc.cost() + BOUND_SLACK - dg;
            if !problem
                .taker_ik()
                .may_have_solution_within(&v.taker_target, &spec.q_taker, reach)
            {
                self.taker_skipped.fetch_add(1, Ordering::Relaxed);
                return;
            }
        }
        self.taker_solves.fetch_add(1, Ordering::Relaxed);
        let Ok(t) = v.solve_taker(problem) else {
            return;
        };
        let motion = motion_cost(problem, &g.q, &t.q);
        if !inc.beaten_by(motion, cell) {
            return;
        }
        self.contact_checks.fetch_add(1, Ordering::Relaxed);
        let e = with_contacts(problem, g.q, t.q, motion);
        if e.feasible {
            inc.offer(e.cost, cell);
        }
    }
}

/// Grids with more cells than this first search every [`COARSE_STRIDE`]-th value of each axis,
/// for an incumbent that prunes most cells before their bounds are even stored.
const COARSE_ABOVE: u64 = 1_000_000;
/// See [`COARSE_ABOVE`].
const COARSE_STRIDE: usize = 3;

/// The optimum of `grid` for `problem`: the cell [`crate::baselines::brute_force`] returns with
/// [`crate::cost::cost`], found by branch and bound (see the module docs). Runs on the
/// current rayon pool.
pub fn exact_brute_force(
    problem: &Problem<'_>,
    grid: &Grid,
    progress: &ExactProgress<'_>,
) -> ExactResult {
    let search = Search::new(problem, grid);
    let inc = Incumbent::new();
    let t0 = Instant::now();
    let mut bound_seconds = 0.0;
    let mut candidates = 0u64;
    let mut skip = None;
    if grid.len() > COARSE_ABOVE {
        // every third value of each axis: a grid of the same cells, 3⁶ times fewer
        let coarse: u64 = grid
            .axes
            .iter()
            .map(|a| a.count.div_ceil(COARSE_STRIDE) as u64)
            .product();
        (progress.phase)("coarse bounds", coarse);
        let keys = search.bounds(COARSE_STRIDE, None, f64::INFINITY, progress);
        bound_seconds += t0.elapsed().as_secs_f64();
        candidates += keys.len() as u64;
        (progress.phase)("coarse search", keys.len() as u64);
        search.search(&keys, &inc, progress);
        skip = Some(COARSE_STRIDE);
    }
    let t1 = Instant::now();
    (progress.phase)("bounds", grid.len());
    let keys = search.bounds(1, skip, inc.cost(), progress);
    bound_seconds += t1.elapsed().as_secs_f64();
    candidates += keys.len() as u64;
    (progress.phase)("search", keys.len() as u64);
    search.search(&keys, &inc, progress);
    drop(keys);
    let examined = search.examined.load(Ordering::Relaxed);
    let mut stats = ExactStats {
        cells: grid.len(),
        unreachable: search.unreachable.load(Ordering::Relaxed),
        bounded: grid.len() - search.unreachable.load(Ordering::Relaxed) - examined.min(candidates),
        giver_skipped: search.giver_skipped.load(Ordering::Relaxed),
        giver_solves: search.giver_solves.load(Ordering::Relaxed),
        giver_failures: search.giver_failures.load(Ordering::Relaxed),
        taker_skipped: search.taker_skipped.load(Ordering::Relaxed),
        taker_solves: search.taker_solves.load(Ordering::Relaxed),
        contact_checks: search.contact_checks.load(Ordering::Relaxed),
        bound_seconds,
        search_seconds: (t0.elapsed().as_secs_f64() - bound_seconds).max(0.0),
        exhaustive_fallback: false,
    };
    let (f, cell) = *inc.best.lock().unwrap_or_else(|e| e.into_inner());
    if cell == u64::MAX {
        // nothing feasible: the optimum is the least-penalised infeasible cell
        stats.exhaustive_fallback = true;
        (progress.phase)("exhaustive", grid.len());
        let r = brute_force_with_progress(
            grid,
            |x| crate::cost::cost(problem, x),
            |n| (progress.advance)(n),
        );
        return ExactResult { best: r, stats };
    }
    ExactResult {
        best: SearchResult {
            x: grid.point(cell),
            f,
            evaluations: stats.giver_solves,
        },
        stats,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::baselines::brute_force;
    use crate::cost::cost;
    use crate::grid::Workspace;
    use crate::problem::CostOptions;
    use robot::{IkOptions, RobotModel};

    fn check(problem: &Problem<'_>, grid: &Grid) -> ExactResult {
        let plain = brute_force(grid, |x| cost(problem, x));
        let fast = exact_brute_force(problem, grid, &ExactProgress::none());
        assert_eq!(fast.best.x, plain.x, "{:?}", fast.stats);
        assert_eq!(fast.best.f, plain.f);
        assert!(fast.stats.giver_solves <= grid.len());
        fast
    }

    #[test]
    fn finds_the_exhaustive_optimum_on_small_grids() {
        let m = RobotModel::default_herb();
        let ws = Workspace::handover(&m).unwrap();
        let opts = CostOptions {
            ik: IkOptions::fast(),
            ..CostOptions::default()
        };
        let mut pruned = 0;
        let example = Problem::example(&m).unwrap().spec().clone();
        for spec in [example.mirrored(&m).unwrap(), example] {
            let p = Problem::with_options(&m, spec, opts.clone()).unwrap();
            for (angle, step) in [(60f64.to_radians(), 0.25), (90f64.to_radians(), 0.2)] {
                let grid = Grid::over(&ws, angle, step).unwrap();
                let r = check(&p, &grid);
                assert!(!r.stats.exhaustive_fallback);
                assert_eq!(r.stats.cells, grid.len());
                pruned += grid.len() - r.stats.giver_solves;
            }
        }
        // not a plain exhaustive search in disguise
        assert!(pruned > 0);
    }

    #[test]
    fn the_coarse_pass_keeps_the_optimum() {
        // a grid large enough for the coarse pass: the 45° / 0.15 m grid less some positions
        let m = RobotModel::default_herb();
        let p = Problem::example(&m)
            .unwrap()
            .with_cost_options(CostOptions {
                ik: IkOptions::fast(),
                ..CostOptions::default()
            })
            .unwrap();
        let mut ws = Workspace::handover(&m).unwrap();
        ws.upper[1] = ws.lower[1] + 0.9;
        let grid = Grid::over(&ws, 30f64.to_radians(), 0.1).unwrap();
        assert!(grid.len() > COARSE_ABOVE, "{}", grid.len());
        let plain = brute_force(&grid, |x| cost(&p, x));
        let fast = exact_brute_force(&p, &grid, &ExactProgress::none());
        assert_eq!((fast.best.x, fast.best.f), (plain.x, plain.f));
    }

    #[test]
    fn falls_back_to_the_exhaustive_search_when_nothing_is_feasible() {
        let m = RobotModel::default_herb();
        let p = Problem::example(&m).unwrap();
        // a box out of both arms' reach
        let ws = Workspace {
            lower: [2.0, -0.2, 1.0],
            upper: [2.2, 0.2, 1.2],
        };
        let grid = Grid::over(&ws, 120f64.to_radians(), 0.2).unwrap();
        let r = check(&p, &grid);
        assert!(r.stats.exhaustive_fallback);
        assert_eq!(r.stats.unreachable, grid.len());
    }
}
