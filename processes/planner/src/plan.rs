//! The optimisation component: Algorithm 1 on a [`Problem`] from a guess, with optional
//! restarts (a fresh paper simplex around the best point: Nelder–Mead's simplex can collapse
//! onto a kink of eq. 5's max terms before reaching a local minimum).
//!
//! [`optimize`] runs any of them. On experiment V-A's 40 held-out configurations (`regrasp
//! eval optimizer`, trained seeds) CMA-ES reached 98% of the best solution found against
//! Algorithm 1's 89%, and was feasible wherever any algorithm was (Algorithm 1 ended in a
//! collision on 2 of 35), but took ~40 ms median against ~5 ms under load. Our optimisation
//! target is 10 ms, so the default ([`Optimizer::default`]) is Algorithm 1, with CMA-ES only
//! when Algorithm 1's best is infeasible. [`plan`] remains the paper's Algorithm 1.

use crate::cmaes::{self, CmaesOptions};
use crate::cost::{Evaluation, cost, evaluate};
use crate::multi_start::{MultiStartOptions, multi_start};
use crate::nelder_mead::{NelderMeadOptions, POSE_STEPS, minimize};
use crate::pose::PoseVector;
use crate::problem::Problem;

/// Options of [`plan`] (default: the paper's single run).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PlanOptions {
    /// Algorithm 1's coefficients, ε and the evaluation cap (shared by all runs).
    pub nelder_mead: NelderMeadOptions,
    /// Extra runs after the first, each from the best point so far; they stop early when a
    /// run does not improve. 0 is the paper's single run.
    pub restarts: usize,
}

/// The planned handover.
#[derive(Debug, Clone, PartialEq)]
pub struct Plan {
    /// Best giver hand pose.
    pub x: PoseVector,
    /// Its evaluation (configurations of both arms, feasibility).
    pub evaluation: Evaluation,
    /// Cost evaluations over all runs.
    pub evaluations: usize,
    /// Nelder–Mead iterations over all runs.
    pub iterations: usize,
    /// Runs made (1 + restarts used).
    pub runs: usize,
}

/// Minimise the cost of `problem` from `guess`.
pub fn plan(problem: &Problem<'_>, guess: &PoseVector, opts: &PlanOptions) -> Plan {
    let mut nm = opts.nelder_mead;
    let cap = nm.max_evaluations;
    let (mut evaluations, mut iterations, mut runs) = (0, 0, 0);
    let mut best: Option<(PoseVector, f64)> = None;
    let mut start = *guess;
    while runs <= opts.restarts && evaluations < cap {
        nm.max_evaluations = cap - evaluations;
        let m = minimize(|x| cost(problem, x), &start, &POSE_STEPS, &nm);
        evaluations += m.evaluations;
        iterations += m.iterations;
        runs += 1;
        let improved = best.is_none_or(|(_, f)| m.f < f - 1e-9);
        if improved {
            best = Some((m.x, m.f));
            start = m.x;
        } else {
            break;
        }
    }
    let x = best.map_or(*guess, |b| b.0);
    Plan {
        x,
        evaluation: evaluate(problem, &x),
        evaluations,
        iterations,
        runs,
    }
}

/// The optimiser of [`optimize`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Optimizer {
    /// Algorithm 1, optionally restarted ([`plan`]).
    NelderMead(PlanOptions),
    /// CMA-ES, its search distribution scaled by the paper's simplex steps (5°, 5 cm).
    Cmaes(CmaesOptions),
    /// Algorithm 1, then CMA-ES from the same guess when Algorithm 1's best is infeasible
    /// (Nelder–Mead's speed, CMA-ES's feasibility).
    NelderMeadThenCmaes(PlanOptions, CmaesOptions),
    /// Algorithm 1 from the best of several guesses, each run restarted at smaller simplices
    /// ([`multi_start`]; the planner stage's default).
    MultiStart(MultiStartOptions),
}

impl Default for Optimizer {
    /// Algorithm 1, CMA-ES when that ends infeasible (see the module docs for why).
    fn default() -> Self {
        Optimizer::NelderMeadThenCmaes(PlanOptions::default(), CmaesOptions::default())
    }
}

/// Minimise the cost of `problem` from `guess` (the trained seed, or the default guess) with
/// `optimizer`.
pub fn optimize(problem: &Problem<'_>, guess: &PoseVector, optimizer: &Optimizer) -> Plan {
    optimize_from(problem, std::slice::from_ref(guess), optimizer)
}

/// Minimise the cost of `problem` with `optimizer` from `guesses`, nearest seed first: the
/// multi-start scores several, the others start from the first (the default guess when there
/// is none).
pub fn optimize_from(problem: &Problem<'_>, guesses: &[PoseVector], optimizer: &Optimizer) -> Plan {
    let guess = &guesses
        .first()
        .copied()
        .unwrap_or_else(|| problem.default_guess());
    match optimizer {
        Optimizer::MultiStart(opts) => multi_start(problem, guesses, opts),
        Optimizer::NelderMead(opts) => plan(problem, guess, opts),
        Optimizer::NelderMeadThenCmaes(nm, cma) => {
            let first = plan(problem, guess, nm);
            if first.evaluation.feasible {
                return first;
            }
            let second = optimize(problem, guess, &Optimizer::Cmaes(*cma));
            Plan {
                evaluations: first.evaluations + second.evaluations,
                ..second
            }
        }
        Optimizer::Cmaes(opts) => {
            let m = cmaes::minimize(|x| cost(problem, x), guess, &POSE_STEPS, opts);
            // the guess itself when nothing was evaluated (a zero cap)
            let x = if m.f.is_finite() { m.x } else { *guess };
            Plan {
                x,
                evaluation: evaluate(problem, &x),
                evaluations: m.evaluations,
                iterations: m.iterations,
                runs: 1,
            }
        }
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::problem::CostOptions;
    use robot::{IkOptions, RobotModel};

    /// The example problem with the fast IK, which keeps the debug-build tests short.
    pub(crate) fn fast_example(m: &RobotModel) -> Problem<'_> {
        let fast = CostOptions {
            ik: IkOptions::fast(),
            ..CostOptions::default()
        };
        Problem::example(m)
            .unwrap()
            .with_cost_options(fast)
            .unwrap()
    }

    #[test]
    fn plan_improves_on_the_guess_and_restarts_do_not_hurt() {
        let m = RobotModel::default_herb();
        let p = fast_example(&m);
        let guess = p.default_guess();
        let f0 = cost(&p, &guess);
        let one = plan(&p, &guess, &PlanOptions::default());
        assert_eq!(one.runs, 1);
        assert!(one.evaluation.feasible);
        assert!(one.evaluation.cost < f0, "{} vs {f0}", one.evaluation.cost);
        let more = plan(
            &p,
            &guess,
            &PlanOptions {
                restarts: 3,
                ..PlanOptions::default()
            },
        );
        assert!(more.evaluation.cost <= one.evaluation.cost);
        assert!(more.runs >= 2 && more.evaluations > one.evaluations);
    }

    #[test]
    fn the_default_optimizer_improves_on_the_guess_within_its_cap() {
        let m = RobotModel::default_herb();
        let p = fast_example(&m);
        let guess = p.default_guess();
        let capped = Optimizer::Cmaes(CmaesOptions {
            max_evaluations: 300,
            ..CmaesOptions::default()
        });
        let r = optimize(&p, &guess, &capped);
        assert!(r.evaluation.feasible);
        assert!(r.evaluation.cost < cost(&p, &guess));
        assert!(r.evaluations <= 300 && r.runs == 1);
        assert_eq!(r.evaluation.cost, cost(&p, &r.x));
        let nm = optimize(&p, &guess, &Optimizer::NelderMead(PlanOptions::default()));
        assert_eq!(nm, plan(&p, &guess, &PlanOptions::default()));
        assert!(matches!(
            Optimizer::default(),
            Optimizer::NelderMeadThenCmaes(..)
        ));
        // the fallback keeps a feasible Nelder–Mead result as it is...
        let cma = CmaesOptions {
            max_evaluations: 300,
            ..CmaesOptions::default()
        };
        let both = Optimizer::NelderMeadThenCmaes(PlanOptions::default(), cma);
        assert_eq!(optimize(&p, &guess, &both), nm);
        // ...and runs CMA-ES after an infeasible one (3 m out of reach, one evaluation)
        let mut far = guess;
        far[3] += 3.0;
        let one = PlanOptions {
            nelder_mead: NelderMeadOptions {
                max_evaluations: 1,
                ..NelderMeadOptions::default()
            },
            ..PlanOptions::default()
        };
        let first = plan(&p, &far, &one);
        assert!(!first.evaluation.feasible);
        let r = optimize(&p, &far, &Optimizer::NelderMeadThenCmaes(one, cma));
        assert!(r.evaluations > first.evaluations, "CMA-ES ran");
    }

    #[test]
    fn the_cap_bounds_all_runs() {
        let m = RobotModel::default_herb();
        let p = Problem::example(&m).unwrap();
        let opts = PlanOptions {
            nelder_mead: NelderMeadOptions {
                max_evaluations: 40,
                ..NelderMeadOptions::default()
            },
            restarts: 5,
        };
        let r = plan(&p, &p.default_guess(), &opts);
        assert_eq!(r.evaluations, 40);
        assert_eq!(r.runs, 1);
    }

    #[test]
    fn penalties_steer_an_unreachable_guess_back_to_a_feasible_handover() {
        let m = RobotModel::default_herb();
        let p = Problem::example(&m).unwrap();
        let mut guess = p.default_guess();
        guess[3] += 0.6; // both hands beyond reach, in front of the robot
        let start = evaluate(&p, &guess);
        assert!(matches!(
            start.reason,
            Some(crate::cost::Infeasibility::Unreachable { .. })
        ));
        let r = plan(&p, &guess, &PlanOptions::default());
        assert!(r.evaluation.feasible, "{:?}", r.evaluation);
        assert!(r.evaluation.cost < crate::cost::COLLISION_PENALTY);
    }
}
