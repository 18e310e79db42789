//! The optimisation component: Algorithm 1 on a [`Problem`] from a guess, with optional
//! restarts (a fresh paper simplex around the best point: Nelder–Mead's simplex can collapse
//! onto a kink of eq. 5's max terms before reaching a local minimum).

use crate::cost::{Evaluation, cost, evaluate};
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::problem::CostOptions;
    use robot::{IkOptions, RobotModel};

    #[test]
    fn plan_improves_on_the_guess_and_restarts_do_not_hurt() {
        let m = RobotModel::default_herb();
        // the fast IK keeps the debug-build test short
        let fast = CostOptions {
            ik: IkOptions::fast(),
            ..CostOptions::default()
        };
        let p = Problem::example(&m)
            .unwrap()
            .with_cost_options(fast)
            .unwrap();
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
