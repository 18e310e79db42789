//! argmin's Nelder–Mead as a peer of Algorithm 1 on the same cost and the same initial
//! simplex. It differs from the paper's variant in its contraction (inside and outside) and
//! its stopping rule: the standard deviation of the simplex's costs, not its size.

use std::cell::Cell;

use argmin::core::{CostFunction, Executor};
use argmin::solver::neldermead::NelderMead;

use planner::nelder_mead::{Minimum, Termination, initial_simplex};

/// Options of [`minimize`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArgminOptions {
    /// Stop when the standard deviation of the vertex costs falls below it.
    pub sd_tolerance: f64,
    /// Iteration cap (each iteration costs 1 to N + 2 evaluations).
    pub max_iterations: u64,
}

impl Default for ArgminOptions {
    /// 1e-4 (well below the differences of eq. 5 that matter), 2000 iterations.
    fn default() -> Self {
        Self {
            sd_tolerance: 1e-4,
            max_iterations: 2000,
        }
    }
}

/// argmin could not run (invalid options).
#[derive(Debug, thiserror::Error)]
#[error("argmin: {0}")]
pub struct ArgminError(String);

/// The cost for argmin; the counters live outside, since the executor owns the objective.
struct Objective<'f, const N: usize> {
    f: &'f dyn Fn(&[f64; N]) -> f64,
    evaluations: &'f Cell<usize>,
    best: &'f Cell<Option<([f64; N], f64)>>,
}

impl<const N: usize> CostFunction for Objective<'_, N> {
    type Param = Vec<f64>;
    type Output = f64;

    fn cost(&self, p: &Vec<f64>) -> Result<f64, argmin::core::Error> {
        let x: [f64; N] = std::array::from_fn(|i| p.get(i).copied().unwrap_or(f64::NAN));
        let mut v = (self.f)(&x);
        if !v.is_finite() {
            v = f64::MAX; // argmin sorts with partial_cmp: keep NaN out
        }
        self.evaluations.set(self.evaluations.get() + 1);
        if self.best.get().is_none_or(|(_, b)| v < b) {
            self.best.set(Some((x, v)));
        }
        Ok(v)
    }
}

/// Minimise `f` with argmin's Nelder–Mead from the simplex of `guess` and `steps` (as
/// [`planner::nelder_mead::minimize`]). Returns the best point evaluated.
pub fn minimize<const N: usize>(
    f: &dyn Fn(&[f64; N]) -> f64,
    guess: &[f64; N],
    steps: &[f64; N],
    opts: &ArgminOptions,
) -> Result<Minimum<N>, ArgminError> {
    let err = |e: argmin::core::Error| ArgminError(e.to_string());
    let simplex = initial_simplex(guess, steps)
        .into_iter()
        .map(|v| v.to_vec())
        .collect();
    let solver = NelderMead::new(simplex)
        .with_sd_tolerance(opts.sd_tolerance)
        .map_err(err)?;
    let (evaluations, best) = (Cell::new(0), Cell::new(None));
    let objective = Objective {
        f,
        evaluations: &evaluations,
        best: &best,
    };
    let result = Executor::new(objective, solver)
        .configure(|s| s.max_iters(opts.max_iterations))
        .run()
        .map_err(err)?;
    let iterations = result.state().iter as usize;
    let (x, f) = best.get().unwrap_or(([f64::NAN; N], f64::INFINITY));
    Ok(Minimum {
        x,
        f,
        evaluations: evaluations.get(),
        iterations,
        termination: if result.state().iter >= opts.max_iterations {
            Termination::EvaluationCap
        } else {
            Termination::Converged
        },
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn minimises_a_quadratic_and_counts_evaluations() {
        let f = |x: &[f64; 3]| (x[0] - 1.0).powi(2) + 2.0 * (x[1] + 0.5).powi(2) + x[2] * x[2];
        let m = minimize(&f, &[0.0; 3], &[0.1; 3], &ArgminOptions::default()).unwrap();
        assert_eq!(m.termination, Termination::Converged);
        assert!(m.f < 1e-3, "{m:?}");
        assert!(m.evaluations > m.iterations);
        let bad = ArgminOptions {
            sd_tolerance: -1.0,
            ..ArgminOptions::default()
        };
        assert!(minimize(&f, &[0.0; 3], &[0.1; 3], &bad).is_err());
    }
}
