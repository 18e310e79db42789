//! Algorithm 1 from several trained seeds, each run refined by restarts at smaller simplices.
//!
//! Eq. 5's landscape is rugged: the nearest IK solution switches branches, the max terms make
//! kinks a simplex collapses onto, and the best handover usually lies on a collision boundary
//! where the penalty jumps. One run from the nearest seed reached the paper grid's optimum in
//! under 10% of `regrasp eval optimizer`'s problems. Two cheap remedies, both measured there:
//!
//! * **Score several seeds.** The nearest phase's optimum often collides in the new phase,
//!   while one of the next few nearest does not: each of the `candidates` nearest seeds costs
//!   one evaluation, and Algorithm 1 runs from the best `starts` of them.
//! * **Restart at smaller scales.** After each run, Algorithm 1 restarts from its best point
//!   with the simplex (and ε) scaled by each of `restart_scales` in turn, keeping what improves:
//!   a fresh simplex leaves the kink the old one collapsed on, and a small one follows a
//!   boundary a large one steps over.
//!
//! When `parallel`, the scores are computed on two threads and the starts on threads of their
//! own: a plan then takes about half its scoring and its longest start on a host with a core
//! free per start, with the same result as serial.

use crate::cost::{cost, evaluate};
use crate::nelder_mead::{NelderMeadOptions, POSE_STEPS, minimize};
use crate::plan::Plan;
use crate::pose::PoseVector;
use crate::problem::Problem;

/// Restart scales of [`MultiStartOptions::default`]: one run at half the paper's simplex. On
/// `regrasp eval optimizer`'s 40 problems (64 candidates) restarts at 1 and ½ found the grid's
/// optimum no more often (35 of 40 either way) at 1.3× the evaluations, and their longest plan
/// took 1.3× as many.
pub const DEFAULT_RESTART_SCALES: &[f64] = &[0.5];

/// Options of [`multi_start`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MultiStartOptions {
    /// Nearest seeds the caller passes ([`crate::seeds::SeedDatabase::guesses`]); every guess
    /// given is scored (one evaluation each).
    pub candidates: usize,
    /// Algorithm 1 runs from the best this many scored guesses.
    pub starts: usize,
    /// After each start's first run, restarts from its best point with the simplex steps
    /// and ε multiplied by each of these in turn.
    pub restart_scales: &'static [f64],
    /// Algorithm 1's coefficients and ε; `max_evaluations` caps each start (its runs together).
    pub nelder_mead: NelderMeadOptions,
    /// Run the starts on threads of their own.
    pub parallel: bool,
}

impl Default for MultiStartOptions {
    /// 64 candidates, 2 starts, a restart at ½ of the paper's simplex, 1500 evaluations a
    /// start, in parallel. 64 candidates rather than 32: on the 40 problems the better starts
    /// saved more evaluations than the 32 extra scores cost (the longest plan took 0.6× as
    /// many), and the optimum was found as often.
    fn default() -> Self {
        Self {
            candidates: 64,
            starts: 2,
            restart_scales: DEFAULT_RESTART_SCALES,
            nelder_mead: NelderMeadOptions {
                max_evaluations: 1500,
                ..NelderMeadOptions::default()
            },
            parallel: true,
        }
    }
}

/// One start: Algorithm 1 from `guess`, then the restarts. Returns the best point, its cost,
/// the evaluations, iterations and runs.
pub fn refine(
    problem: &Problem<'_>,
    guess: &PoseVector,
    scales: &[f64],
    nm: &NelderMeadOptions,
) -> (PoseVector, f64, usize, usize, usize) {
    let cap = nm.max_evaluations;
    let first = minimize(|x| cost(problem, x), guess, &POSE_STEPS, nm);
    let (mut x, mut f) = (first.x, first.f);
    let (mut evaluations, mut iterations, mut runs) = (first.evaluations, first.iterations, 1);
    for &scale in scales {
        if evaluations >= cap {
            break;
        }
        let opts = NelderMeadOptions {
            epsilon: nm.epsilon * scale,
            max_evaluations: cap - evaluations,
            ..*nm
        };
        let m = minimize(
            |v| cost(problem, v),
            &x,
            &POSE_STEPS.map(|s| s * scale),
            &opts,
        );
        evaluations += m.evaluations;
        iterations += m.iterations;
        runs += 1;
        if m.f < f {
            (x, f) = (m.x, m.f);
        }
    }
    (x, f, evaluations, iterations, runs)
}

/// Minimise the cost of `problem` from the best of `guesses` (see the module docs). With no
/// guess, the problem's default guess is the only one.
pub fn multi_start(
    problem: &Problem<'_>,
    guesses: &[PoseVector],
    opts: &MultiStartOptions,
) -> Plan {
    let default = [problem.default_guess()];
    let guesses = if guesses.is_empty() {
        &default[..]
    } else {
        guesses
    };
    let score = |gs: &[PoseVector]| -> Vec<(PoseVector, f64)> {
        gs.iter().map(|g| (*g, cost(problem, g))).collect()
    };
    let mut scored = if opts.parallel && guesses.len() > 1 {
        let (a, b) = guesses.split_at(guesses.len() / 2);
        std::thread::scope(|s| {
            let second = s.spawn(|| score(b));
            let mut first = score(a);
            // a panicking thread (not expected: the cost never panics) is scored again here
            first.extend(second.join().unwrap_or_else(|_| score(b)));
            first
        })
    } else {
        score(guesses)
    };
    let scoring = scored.len();
    // stable: among equal costs the nearer seed first
    scored.sort_by(|a, b| a.1.total_cmp(&b.1));
    scored.truncate(opts.starts.max(1));
    let run = |g: &PoseVector| refine(problem, g, opts.restart_scales, &opts.nelder_mead);
    let results: Vec<_> = if opts.parallel && scored.len() > 1 {
        std::thread::scope(|s| {
            let handles: Vec<_> = scored
                .iter()
                .map(|(g, _)| s.spawn(move || run(g)))
                .collect();
            handles
                .into_iter()
                .zip(&scored)
                // a panicking start (not expected: the cost never panics) is run again here
                .map(|(h, (g, _))| h.join().unwrap_or_else(|_| run(g)))
                .collect()
        })
    } else {
        scored.iter().map(|(g, _)| run(g)).collect()
    };
    let mut best = (scored[0].0, scored[0].1);
    let (mut evaluations, mut iterations, mut runs) = (scoring, 0, 0);
    for (x, f, e, i, r) in results {
        evaluations += e;
        iterations += i;
        runs += r;
        if f < best.1 {
            best = (x, f);
        }
    }
    Plan {
        x: best.0,
        evaluation: evaluate(problem, &best.0),
        evaluations,
        iterations,
        runs,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plan::tests::fast_example;
    use crate::plan::{PlanOptions, plan};
    use robot::RobotModel;

    #[test]
    fn it_is_at_least_as_good_as_one_run_from_the_best_guess() {
        let m = RobotModel::default_herb();
        let p = fast_example(&m);
        let g = p.default_guess();
        let mut far = g;
        far[3] += 0.6; // unreachable: scored last
        let mut near = g;
        near[5] += 0.05;
        let guesses = [far, g, near];
        let opts = MultiStartOptions {
            candidates: 3,
            starts: 2,
            ..MultiStartOptions::default()
        };
        let r = multi_start(&p, &guesses, &opts);
        assert!(r.evaluation.feasible);
        assert_eq!(r.evaluation.cost, cost(&p, &r.x));
        let single = plan(&p, &g, &PlanOptions::default());
        let single_near = plan(&p, &near, &PlanOptions::default());
        assert!(r.evaluation.cost <= single.evaluation.cost.min(single_near.evaluation.cost));
        // 2 starts, each its first run and its restart
        assert_eq!(r.runs, 2 * (1 + DEFAULT_RESTART_SCALES.len()));
        assert!(r.evaluations > 3);
        // the threads change nothing but the time
        let serial = multi_start(
            &p,
            &guesses,
            &MultiStartOptions {
                parallel: false,
                ..opts
            },
        );
        assert_eq!(serial, r);
    }

    #[test]
    fn no_guess_means_the_default_guess_and_the_cap_bounds_each_start() {
        let m = RobotModel::default_herb();
        let p = fast_example(&m);
        let opts = MultiStartOptions {
            nelder_mead: NelderMeadOptions {
                max_evaluations: 30,
                ..NelderMeadOptions::default()
            },
            ..MultiStartOptions::default()
        };
        let r = multi_start(&p, &[], &opts);
        // one guess scored, one start capped at 30
        assert_eq!(r.evaluations, 31);
        assert!(r.evaluation.cost <= cost(&p, &p.default_guess()));
    }
}
