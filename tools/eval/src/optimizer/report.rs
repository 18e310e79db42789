//! Fig. 5's numbers from the runs: each problem's costs normalised to the best solution any
//! algorithm found (100%), times as median and p99, how often each beats brute force; the
//! anytime baselines taken at the checkpoint of best mean quality per mean time.

use std::fmt::Write as _;

use serde::Serialize;

use planner::cost::COLLISION_PENALTY;
use training::phases::WorldPhase;

use crate::optimizer::algorithms::{Algorithm, Run};

/// The runs on one problem.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ProblemRuns {
    /// Which phase.
    pub phase: WorldPhase,
    /// Runs of each algorithm (several for the random grid search).
    pub runs: Vec<(Algorithm, Vec<Run>)>,
}

impl ProblemRuns {
    fn of(&self, a: Algorithm) -> &[Run] {
        self.runs
            .iter()
            .find(|(b, _)| *b == a)
            .map_or(&[], |(_, r)| r.as_slice())
    }

    /// The lowest cost any run found.
    pub fn best_cost(&self) -> f64 {
        self.runs
            .iter()
            .flat_map(|(_, r)| r)
            .map(|r| r.cost)
            .fold(f64::INFINITY, f64::min)
    }
}

/// One algorithm's line of the report.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AlgorithmSummary {
    /// Which.
    pub algorithm: Algorithm,
    /// Its name.
    pub name: String,
    /// Mean solution quality (% of the best cost found on each problem).
    pub quality_mean_pct: f64,
    /// Worst quality.
    pub quality_min_pct: f64,
    /// Median computation time (s).
    pub time_median_s: f64,
    /// 99th percentile of the computation time (s), nearest rank.
    pub time_p99_s: f64,
    /// Runs strictly better than brute force (%).
    pub beats_brute_force_pct: f64,
    /// Runs at least as good as brute force (%, within 1e-9 relative; the paper's 84.61% for
    /// Nelder–Mead from the trained seed).
    pub as_good_as_brute_force_pct: f64,
    /// Mean excess cost over brute force of the other runs (%).
    pub behind_brute_force_pct: f64,
    /// Runs ending at a feasible handover (%).
    pub feasible_pct: f64,
    /// Median cost evaluations.
    pub evaluations_median: f64,
    /// Anytime algorithms: the evaluations at which they are reported.
    pub reported_at_evaluations: Option<u64>,
}

/// The report of `regrasp eval optimizer`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EvalReport {
    /// The brute-force grid, e.g. `"45deg/0.15m"`.
    pub grid: String,
    /// Brute-force cells per problem.
    pub grid_cells: u64,
    /// Worker threads of the grid searches.
    pub threads: usize,
    /// Problems evaluated.
    pub problems: usize,
    /// Of which no algorithm found a feasible handover: left out of the summaries (a
    /// quality relative to the least penalised collision means nothing).
    pub infeasible_problems: usize,
    /// Seeds in the trained database.
    pub seeds: usize,
    /// One line per algorithm.
    pub algorithms: Vec<AlgorithmSummary>,
    /// Every run.
    pub per_problem: Vec<ProblemRuns>,
}

fn quality(best: f64, cost: f64) -> f64 {
    if !cost.is_finite() {
        0.0
    } else if cost <= best || cost <= 0.0 {
        100.0
    } else {
        100.0 * best / cost
    }
}

/// Median of `v` (0 when empty).
pub fn median(v: &[f64]) -> f64 {
    percentile(v, 50.0)
}

/// Nearest-rank percentile (0 when empty).
pub fn percentile(v: &[f64], pct: f64) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let rank = ((pct / 100.0) * s.len() as f64).ceil() as usize;
    s[rank.clamp(1, s.len()) - 1]
}

fn mean(v: &[f64]) -> f64 {
    if v.is_empty() {
        0.0
    } else {
        v.iter().sum::<f64>() / v.len() as f64
    }
}

/// A run cut at `n` evaluations: its best cost and time then (the whole run if it is shorter).
fn at(run: &Run, n: u64) -> (f64, f64) {
    run.trace
        .iter()
        .find(|(k, _, _)| *k >= n)
        .or(run.trace.last())
        .map_or((run.cost, run.seconds), |&(_, f, s)| (f, s))
}

/// The checkpoint of best mean quality per mean time over all problems' runs, among those
/// where every run has found a feasible handover (an answer the robot can use; all
/// checkpoints when there is none such).
fn best_checkpoint(problems: &[ProblemRuns], a: Algorithm) -> Option<u64> {
    let mut candidates: Vec<u64> = problems
        .iter()
        .flat_map(|p| p.of(a).iter().flat_map(|r| r.trace.iter().map(|t| t.0)))
        .collect();
    candidates.sort_unstable();
    candidates.dedup();
    let score = |n: u64| {
        let (mut q, mut t) = (Vec::new(), Vec::new());
        for p in problems {
            let best = p.best_cost();
            for r in p.of(a) {
                let (f, s) = at(r, n);
                q.push(quality(best, f));
                t.push(s);
            }
        }
        mean(&q) / mean(&t).max(1e-12)
    };
    let usable = |n: &u64| {
        problems
            .iter()
            .all(|p| p.of(a).iter().all(|r| at(r, *n).0 < COLLISION_PENALTY))
    };
    if candidates.iter().any(usable) {
        candidates.retain(usable);
    }
    candidates
        .into_iter()
        .map(|n| (score(n), n))
        .max_by(|x, y| x.0.total_cmp(&y.0).then(y.1.cmp(&x.1)))
        .map(|(_, n)| n)
}

/// Whether some algorithm found a feasible handover.
pub fn solvable(p: &ProblemRuns) -> bool {
    p.best_cost() < COLLISION_PENALTY
}

/// Summarise one algorithm over the problems that are [`solvable`].
pub fn summarise(all: &[ProblemRuns], a: Algorithm) -> AlgorithmSummary {
    let problems: Vec<ProblemRuns> = all.iter().filter(|p| solvable(p)).cloned().collect();
    let problems = problems.as_slice();
    let cut = if a.anytime() {
        best_checkpoint(problems, a)
    } else {
        None
    };
    let (mut qualities, mut times, mut evals) = (Vec::new(), Vec::new(), Vec::new());
    let (mut runs, mut beats, mut feasible, mut as_good) = (0usize, 0usize, 0usize, 0usize);
    let mut behind = Vec::new();
    for p in problems {
        let best = p.best_cost();
        let bf = p.of(Algorithm::BruteForce).first().map(|r| r.cost);
        let (mut q, mut t) = (Vec::new(), Vec::new());
        for r in p.of(a) {
            let (f, s) = cut.map_or((r.cost, r.seconds), |n| at(r, n));
            q.push(quality(best, f));
            t.push(s);
            evals.push(cut.map_or(r.evaluations, |n| n.min(r.evaluations)) as f64);
            runs += 1;
            feasible += usize::from(f < COLLISION_PENALTY);
            if let Some(bf) = bf.filter(|_| a != Algorithm::BruteForce) {
                if f <= bf + 1e-9 * bf.abs() {
                    as_good += 1;
                }
                if f < bf - 1e-9 * bf.abs() {
                    beats += 1;
                } else if bf.is_finite() && bf > 0.0 && f.is_finite() {
                    behind.push(100.0 * (f / bf - 1.0));
                }
            }
        }
        // several runs of one problem (random search) count as their average, as in the paper
        if !q.is_empty() {
            qualities.push(mean(&q));
            times.push(mean(&t));
        }
    }
    let pct = |k: usize| 100.0 * k as f64 / runs.max(1) as f64;
    AlgorithmSummary {
        algorithm: a,
        name: a.name().to_string(),
        quality_mean_pct: mean(&qualities),
        quality_min_pct: qualities
            .iter()
            .copied()
            .fold(f64::INFINITY, f64::min)
            .min(100.0),
        time_median_s: median(&times),
        time_p99_s: percentile(&times, 99.0),
        beats_brute_force_pct: pct(beats),
        as_good_as_brute_force_pct: pct(as_good),
        behind_brute_force_pct: mean(&behind),
        feasible_pct: pct(feasible),
        evaluations_median: median(&evals),
        reported_at_evaluations: cut,
    }
}

fn time(s: f64) -> String {
    if s < 1.0 {
        format!("{:.2} ms", s * 1e3)
    } else {
        format!("{s:.2} s")
    }
}

impl EvalReport {
    /// The text table.
    pub fn table(&self) -> String {
        let mut out = String::new();
        let _ = writeln!(
            out,
            "{} problems ({} without any feasible handover left out), {} seeds, brute force on {} ({} cells, {} threads)",
            self.problems,
            self.infeasible_problems,
            self.seeds,
            self.grid,
            self.grid_cells,
            self.threads
        );
        let _ = writeln!(
            out,
            "{:<30} {:>8} {:>8} {:>11} {:>11} {:>8} {:>8} {:>8} {:>8} {:>9}",
            "algorithm",
            "quality",
            "worst",
            "time med",
            "time p99",
            ">=BF",
            "beatsBF",
            "behind",
            "feasible",
            "evals"
        );
        for s in &self.algorithms {
            let name = match s.reported_at_evaluations {
                Some(n) => format!("{} @{n}", s.name),
                None => s.name.clone(),
            };
            let (as_good, beats, behind) = if s.algorithm == Algorithm::BruteForce {
                ("-".to_string(), "-".to_string(), "-".to_string())
            } else {
                (
                    format!("{:.0}%", s.as_good_as_brute_force_pct),
                    format!("{:.0}%", s.beats_brute_force_pct),
                    format!("{:.1}%", s.behind_brute_force_pct),
                )
            };
            let _ = writeln!(
                out,
                "{:<30} {:>7.1}% {:>7.1}% {:>11} {:>11} {:>8} {:>8} {:>8} {:>7.0}% {:>9.0}",
                name,
                s.quality_mean_pct,
                s.quality_min_pct,
                time(s.time_median_s),
                time(s.time_p99_s),
                as_good,
                beats,
                behind,
                s.feasible_pct,
                s.evaluations_median
            );
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(cost: f64, seconds: f64) -> Run {
        Run {
            x: [0.0; 6],
            cost,
            seconds,
            evaluations: 10,
            trace: Vec::new(),
        }
    }

    fn phase() -> WorldPhase {
        WorldPhase {
            object: "coffee_can".into(),
            direction: synth::Direction::RightToLeft,
            placement: synth::objects::Placement::Upright,
            scene: 0,
            position: [0.7, -0.5, 0.7],
            yaw: 0.0,
            giver_region: "body".into(),
            taker_region: "body".into(),
        }
    }

    #[test]
    fn quality_is_normalised_per_problem_and_anytime_runs_are_cut() {
        // the best cost is 1.0 on the first problem, 2.0 on the second
        let anytime = |scale: f64| Run {
            trace: vec![(10, 4.0 * scale, 0.01), (100, 1.25 * scale, 0.1)],
            ..run(1.25 * scale, 0.1)
        };
        let problems = vec![
            ProblemRuns {
                phase: phase(),
                runs: vec![
                    (Algorithm::NelderMeadSeed, vec![run(1.0, 0.001)]),
                    (Algorithm::BruteForce, vec![run(1.1, 10.0)]),
                    (Algorithm::RandomGrid, vec![anytime(1.0), anytime(1.0)]),
                ],
            },
            ProblemRuns {
                phase: phase(),
                runs: vec![
                    (Algorithm::NelderMeadSeed, vec![run(2.5, 0.003)]),
                    (Algorithm::BruteForce, vec![run(2.0, 12.0)]),
                    (Algorithm::RandomGrid, vec![anytime(2.0), anytime(2.0)]),
                ],
            },
        ];
        let nm = summarise(&problems, Algorithm::NelderMeadSeed);
        assert!((nm.quality_mean_pct - 90.0).abs() < 1e-9, "{nm:?}"); // (100 + 80) / 2
        assert_eq!(nm.quality_min_pct, 80.0);
        assert_eq!(nm.beats_brute_force_pct, 50.0);
        assert_eq!(nm.as_good_as_brute_force_pct, 50.0);
        assert!((nm.behind_brute_force_pct - 25.0).abs() < 1e-9);
        assert_eq!(nm.feasible_pct, 100.0);
        let bf = summarise(&problems, Algorithm::BruteForce);
        assert!((bf.quality_mean_pct - (100.0 / 1.1 + 100.0) / 2.0).abs() < 1e-9);
        // quality per time: 25% / 0.01 s at 10 evaluations beats 80% / 0.1 s at 100
        let rgs = summarise(&problems, Algorithm::RandomGrid);
        assert_eq!(rgs.reported_at_evaluations, Some(10));
        assert!((rgs.quality_mean_pct - 25.0).abs() < 1e-9, "{rgs:?}");
        assert!((rgs.time_median_s - 0.01).abs() < 1e-12);
        assert_eq!(percentile(&[3.0, 1.0, 2.0], 99.0), 3.0);
        assert_eq!(median(&[3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(&[]), 0.0);
    }
}
