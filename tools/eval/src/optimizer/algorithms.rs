//! The algorithms of experiment V-A, each run on one problem and timed: the optimisers from a
//! guess (ours: Algorithm 1 from the trained seed) and the grid baselines.

use std::time::Instant;

use planner::baselines::{HierarchicalOptions, hierarchical_search, random_grid_search};
use planner::cmaes::CmaesOptions;
use planner::cost::cost;
use planner::grid::{Grid, Workspace};
use planner::multi_start::{MultiStartOptions, multi_start};
use planner::nelder_mead::{Minimum, NelderMeadOptions, POSE_STEPS};
use planner::plan::{Optimizer, Plan, PlanOptions, optimize, plan};
use planner::pose::PoseVector;
use planner::problem::Problem;
use planner::reachability::{rank_cells, reachability_search};
use planner::seeds::SeedDatabase;

use crate::optimizer::argmin_peer::{self, ArgminOptions};

/// The algorithms compared, in report order.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize)]
pub enum Algorithm {
    /// Algorithm 1 from the best of the nearest trained seeds, restarted at smaller simplices
    /// (`planner::multi_start`, the planner stage's default).
    MultiStart,
    /// The same on one thread.
    MultiStartSerial,
    /// Algorithm 1 from the nearest trained seed (the paper's method).
    NelderMeadSeed,
    /// Algorithm 1 from the geometric default guess.
    NelderMeadGuess,
    /// Algorithm 1 from the seed, restarted from its optimum while it improves (up to 3).
    NelderMeadRestarts,
    /// argmin's Nelder–Mead from the seed.
    ArgminNelderMead,
    /// CMA-ES from the seed.
    CmaesSeed,
    /// Algorithm 1 from the seed, CMA-ES when that ends infeasible.
    NelderMeadThenCmaes,
    /// Every cell of the evaluation grid.
    BruteForce,
    /// Random cells of the grid (anytime).
    RandomGrid,
    /// Cells of the grid ranked by reachability (anytime).
    Reachability,
    /// Three grid layers, coarse to fine.
    Hierarchical,
}

impl Algorithm {
    /// All, in report order.
    pub const ALL: [Algorithm; 12] = [
        Algorithm::MultiStart,
        Algorithm::MultiStartSerial,
        Algorithm::NelderMeadSeed,
        Algorithm::NelderMeadGuess,
        Algorithm::NelderMeadRestarts,
        Algorithm::ArgminNelderMead,
        Algorithm::CmaesSeed,
        Algorithm::NelderMeadThenCmaes,
        Algorithm::BruteForce,
        Algorithm::RandomGrid,
        Algorithm::Reachability,
        Algorithm::Hierarchical,
    ];

    /// Name in tables.
    pub fn name(self) -> &'static str {
        match self {
            Algorithm::MultiStart => "NM multi-start + seeds (ours)",
            Algorithm::MultiStartSerial => "  the same, one thread",
            Algorithm::NelderMeadSeed => "NM + trained seed (paper)",
            Algorithm::NelderMeadGuess => "NM from default guess",
            Algorithm::NelderMeadRestarts => "NM + seed + restarts",
            Algorithm::ArgminNelderMead => "argmin NM + seed",
            Algorithm::CmaesSeed => "CMA-ES + seed",
            Algorithm::NelderMeadThenCmaes => "NM, else CMA-ES",
            Algorithm::BruteForce => "brute force",
            Algorithm::RandomGrid => "random grid search",
            Algorithm::Reachability => "reachability subspace",
            Algorithm::Hierarchical => "hierarchical search",
        }
    }

    /// Name on the chart's axis.
    pub fn short(self) -> &'static str {
        match self {
            Algorithm::MultiStart => "multi-NM",
            Algorithm::MultiStartSerial => "1 thread",
            Algorithm::NelderMeadSeed => "NM+seed",
            Algorithm::NelderMeadGuess => "NM guess",
            Algorithm::NelderMeadRestarts => "NM+restart",
            Algorithm::ArgminNelderMead => "argmin NM",
            Algorithm::CmaesSeed => "CMA-ES",
            Algorithm::NelderMeadThenCmaes => "NM/CMA-ES",
            Algorithm::BruteForce => "brute",
            Algorithm::RandomGrid => "random",
            Algorithm::Reachability => "reach",
            Algorithm::Hierarchical => "hierarch.",
        }
    }

    /// Whether it is anytime (reported at the checkpoint of best quality per time).
    pub fn anytime(self) -> bool {
        matches!(self, Algorithm::RandomGrid | Algorithm::Reachability)
    }
}

/// One run of one algorithm on one problem.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Run {
    /// Best pose.
    pub x: PoseVector,
    /// Its cost.
    pub cost: f64,
    /// Wall time (s).
    pub seconds: f64,
    /// Cost evaluations.
    pub evaluations: u64,
    /// For anytime algorithms: the best cost and the time (s) after each checkpoint's
    /// evaluations (time interpolated from the run's total, evaluations being alike in cost).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub trace: Vec<(u64, f64, f64)>,
}

/// Sizes of the runs.
#[derive(Debug, Clone, PartialEq)]
pub struct RunSizes {
    /// Evaluations of each anytime run.
    pub anytime_evaluations: u64,
    /// Random grid search runs per problem (averaged).
    pub random_runs: usize,
    /// Random configurations per arm for the reachability ranking.
    pub reach_samples: usize,
    /// Hierarchical layers and first steps.
    pub hierarchical: HierarchicalOptions,
    /// Restarts of the restarted Nelder–Mead.
    pub restarts: usize,
    /// Cap of cost evaluations of each continuous optimiser (argmin's counts iterations).
    pub max_evaluations: usize,
}

/// Checkpoints of an anytime run of `total` evaluations: 1, 2, 5 × 10^k up to `total`.
pub fn checkpoints(total: u64) -> Vec<u64> {
    let mut v = Vec::new();
    let mut decade = 1u64;
    while decade <= total {
        for m in [1, 2, 5] {
            let c = m * decade;
            if c <= total && c >= 10 {
                v.push(c);
            }
        }
        decade = decade.saturating_mul(10);
    }
    if v.last() != Some(&total) {
        v.push(total);
    }
    v
}

/// The trace of an anytime run from its improvements.
fn trace_of(
    improvements: &[(u64, f64)],
    total: u64,
    seconds: f64,
    fixed: f64,
) -> Vec<(u64, f64, f64)> {
    checkpoints(total)
        .into_iter()
        .map(|n| {
            let best = improvements
                .iter()
                .take_while(|(k, _)| *k <= n)
                .last()
                .map_or(f64::INFINITY, |(_, f)| *f);
            (n, best, fixed + seconds * n as f64 / total.max(1) as f64)
        })
        .collect()
}

fn nm_options(sizes: &RunSizes) -> NelderMeadOptions {
    NelderMeadOptions {
        max_evaluations: sizes.max_evaluations,
        ..NelderMeadOptions::default()
    }
}

fn from_minimum(m: &Minimum<6>, seconds: f64) -> Run {
    Run {
        x: m.x,
        cost: m.f,
        seconds,
        evaluations: m.evaluations as u64,
        trace: Vec::new(),
    }
}

/// Everything one problem's runs need.
pub struct Context<'a, 'm> {
    /// The problem.
    pub problem: &'a Problem<'m>,
    /// The trained seeds.
    pub seeds: &'a SeedDatabase,
    /// The grid of the experiment (brute force's, also searched by the random and
    /// reachability baselines, as in the paper where all search one grid).
    pub grid: &'a Grid,
    /// The handover box (hierarchical search).
    pub workspace: &'a Workspace,
    /// Sizes.
    pub sizes: &'a RunSizes,
}

/// The run of a planner optimiser's plan `r`, started at `t`.
fn from_plan(r: &Plan, t: Instant) -> Run {
    Run {
        x: r.x,
        cost: r.evaluation.cost,
        seconds: t.elapsed().as_secs_f64(),
        evaluations: r.evaluations as u64,
        trace: Vec::new(),
    }
}

/// Run `algorithm` (not brute force, which is cached: see `optimizer::cache`); the random grid
/// search returns one run per seed.
pub fn run(ctx: &Context<'_, '_>, algorithm: Algorithm) -> Vec<Run> {
    let p = ctx.problem;
    let f = |x: &PoseVector| cost(p, x);
    let t = Instant::now();
    match algorithm {
        Algorithm::NelderMeadSeed | Algorithm::NelderMeadRestarts => {
            let restarts = if algorithm == Algorithm::NelderMeadSeed {
                0
            } else {
                ctx.sizes.restarts
            };
            // the seed query is part of the method's time
            let guess = ctx.seeds.guess(p);
            let r = plan(
                p,
                &guess,
                &PlanOptions {
                    restarts,
                    nelder_mead: nm_options(ctx.sizes),
                },
            );
            vec![from_plan(&r, t)]
        }
        Algorithm::NelderMeadGuess => {
            let opts = PlanOptions {
                nelder_mead: nm_options(ctx.sizes),
                ..PlanOptions::default()
            };
            let r = plan(p, &p.default_guess(), &opts);
            vec![from_plan(&r, t)]
        }
        Algorithm::ArgminNelderMead => {
            let guess = ctx.seeds.guess(p);
            let opts = ArgminOptions {
                max_iterations: ctx.sizes.max_evaluations as u64,
                ..ArgminOptions::default()
            };
            match argmin_peer::minimize(&f, &guess, &POSE_STEPS, &opts) {
                Ok(m) => vec![from_minimum(&m, t.elapsed().as_secs_f64())],
                // valid default options: not expected; the seed itself is the answer then
                Err(_) => vec![Run {
                    x: guess,
                    cost: f(&guess),
                    seconds: t.elapsed().as_secs_f64(),
                    evaluations: 1,
                    trace: Vec::new(),
                }],
            }
        }
        Algorithm::MultiStart | Algorithm::MultiStartSerial => {
            // the seed query is part of the method's time
            // the budget of the single-start optimisers, shared by the starts (as the stage)
            let d = MultiStartOptions::default();
            let opts = MultiStartOptions {
                nelder_mead: NelderMeadOptions {
                    max_evaluations: (ctx.sizes.max_evaluations / d.starts).max(1),
                    ..d.nelder_mead
                },
                parallel: algorithm == Algorithm::MultiStart,
                ..d
            };
            let guesses = ctx.seeds.guesses(p, opts.candidates);
            let r = multi_start(p, &guesses, &opts);
            vec![from_plan(&r, t)]
        }
        Algorithm::CmaesSeed | Algorithm::NelderMeadThenCmaes => {
            let guess = ctx.seeds.guess(p);
            // `plan::optimize`, capped like the others
            let cma = CmaesOptions {
                max_evaluations: ctx.sizes.max_evaluations,
                ..CmaesOptions::default()
            };
            let opts = if algorithm == Algorithm::CmaesSeed {
                Optimizer::Cmaes(cma)
            } else {
                Optimizer::NelderMeadThenCmaes(
                    PlanOptions {
                        nelder_mead: nm_options(ctx.sizes),
                        ..PlanOptions::default()
                    },
                    cma,
                )
            };
            let r = optimize(p, &guess, &opts);
            vec![from_plan(&r, t)]
        }
        Algorithm::RandomGrid => (0..ctx.sizes.random_runs)
            .map(|seed| {
                let t = Instant::now();
                let n = ctx.sizes.anytime_evaluations;
                let r = random_grid_search(ctx.grid, f, n, seed as u64);
                let s = t.elapsed().as_secs_f64();
                Run {
                    x: r.best.x,
                    cost: r.best.f,
                    seconds: s,
                    evaluations: n,
                    trace: trace_of(&r.improvements, n, s, 0.0),
                }
            })
            .collect(),
        Algorithm::Reachability => {
            let ranking = rank_cells(p, ctx.grid, ctx.sizes.reach_samples, 1);
            let ranked = t.elapsed().as_secs_f64();
            let n = ctx.sizes.anytime_evaluations;
            let t2 = Instant::now();
            let r = reachability_search(ctx.grid, &ranking, f, n as usize);
            let s = t2.elapsed().as_secs_f64();
            match r {
                Some(r) => vec![Run {
                    x: r.best.x,
                    cost: r.best.f,
                    seconds: ranked + s,
                    evaluations: r.best.evaluations,
                    trace: trace_of(&r.improvements, r.best.evaluations, s, ranked),
                }],
                // no cell both arms reach: nothing found
                None => vec![Run {
                    x: p.default_guess(),
                    cost: f64::INFINITY,
                    seconds: ranked + s,
                    evaluations: 0,
                    trace: Vec::new(),
                }],
            }
        }
        Algorithm::Hierarchical => {
            match hierarchical_search(ctx.workspace, f, &ctx.sizes.hierarchical) {
                Ok(r) => vec![Run {
                    x: r.x,
                    cost: r.f,
                    seconds: t.elapsed().as_secs_f64(),
                    evaluations: r.evaluations,
                    trace: Vec::new(),
                }],
                // the workspace box is valid by construction; report "nothing found" regardless
                Err(_) => vec![Run {
                    x: p.default_guess(),
                    cost: f64::INFINITY,
                    seconds: t.elapsed().as_secs_f64(),
                    evaluations: 0,
                    trace: Vec::new(),
                }],
            }
        }
        Algorithm::BruteForce => Vec::new(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn checkpoints_are_increasing_and_end_at_the_total() {
        assert_eq!(
            checkpoints(5000),
            vec![10, 20, 50, 100, 200, 500, 1000, 2000, 5000]
        );
        assert_eq!(checkpoints(300), vec![10, 20, 50, 100, 200, 300]);
        assert_eq!(checkpoints(3), vec![3]);
        let t = trace_of(&[(1, 9.0), (15, 4.0), (40, 2.0)], 50, 1.0, 0.5);
        let expect = [(10, 9.0, 0.7), (20, 4.0, 0.9), (50, 2.0, 1.5)];
        assert_eq!(t.len(), 3);
        for (a, b) in t.iter().zip(expect) {
            assert_eq!((a.0, a.1), (b.0, b.1));
            assert!((a.2 - b.2).abs() < 1e-12);
        }
    }
}
