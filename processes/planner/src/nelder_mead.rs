//! Nelder–Mead simplex minimisation exactly as the paper's Algorithm 1: reflection,
//! expansion, contraction and deflation (shrink toward the best vertex), stopped when the mean
//! distance of the vertices to their centroid falls below ε, or at an evaluation cap.

use crate::pose::PoseVector;

/// Coefficients and stopping rule.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NelderMeadOptions {
    /// γr.
    pub reflection: f64,
    /// γe.
    pub expansion: f64,
    /// γc.
    pub contraction: f64,
    /// ε: stop when the mean vertex distance to the centroid is below it (units of x: rad and
    /// m for a pose).
    pub epsilon: f64,
    /// Stop after this many cost evaluations (the initial simplex counts).
    pub max_evaluations: usize,
}

impl Default for NelderMeadOptions {
    /// The paper's γr = 1, γe = 2, γc = 0.5, ε = 0.01; a cap of 5000 evaluations.
    fn default() -> Self {
        Self {
            reflection: 1.0,
            expansion: 2.0,
            contraction: 0.5,
            epsilon: 0.01,
            max_evaluations: 5000,
        }
    }
}

/// The paper's initial simplex offsets for a pose: 5° for each angle, 5 cm for each coordinate.
pub const POSE_STEPS: PoseVector = [
    5.0 * std::f64::consts::PI / 180.0,
    5.0 * std::f64::consts::PI / 180.0,
    5.0 * std::f64::consts::PI / 180.0,
    0.05,
    0.05,
    0.05,
];

/// Why the search stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Termination {
    /// The simplex shrank below ε.
    Converged,
    /// The evaluation cap was reached.
    EvaluationCap,
}

/// The result.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Minimum<const N: usize> {
    /// Best point evaluated.
    pub x: [f64; N],
    /// Its cost.
    pub f: f64,
    /// Cost evaluations.
    pub evaluations: usize,
    /// Iterations of the main loop.
    pub iterations: usize,
    /// Why it stopped.
    pub termination: Termination,
}

/// The initial simplex: the guess, then the guess with `steps[i]` added to coordinate `i`.
pub fn initial_simplex<const N: usize>(guess: &[f64; N], steps: &[f64; N]) -> Vec<[f64; N]> {
    let mut v = vec![*guess];
    for i in 0..N {
        let mut x = *guess;
        x[i] += steps[i];
        v.push(x);
    }
    v
}

/// Minimise `f` from the simplex of `guess` and `steps` (see [`initial_simplex`]).
pub fn minimize<const N: usize, F: FnMut(&[f64; N]) -> f64>(
    f: F,
    guess: &[f64; N],
    steps: &[f64; N],
    opts: &NelderMeadOptions,
) -> Minimum<N> {
    minimize_from(f, initial_simplex(guess, steps), opts)
}

/// The cap was reached (unwinds the iteration).
struct CapReached;

/// Counts evaluations and keeps the best point ever evaluated (with the paper's expansion
/// test, `f(xe) < f(x1)`, a better reflection point can be dropped for the expansion point).
struct Counted<const N: usize, F> {
    f: F,
    evaluations: usize,
    cap: usize,
    best: Option<([f64; N], f64)>,
}

impl<const N: usize, F: FnMut(&[f64; N]) -> f64> Counted<N, F> {
    fn eval(&mut self, x: &[f64; N]) -> Result<f64, CapReached> {
        if self.evaluations >= self.cap {
            return Err(CapReached);
        }
        self.evaluations += 1;
        let mut v = (self.f)(x);
        if v.is_nan() {
            v = f64::INFINITY; // NaN would break every comparison
        }
        if self.best.is_none_or(|(_, b)| v < b) {
            self.best = Some((*x, v));
        }
        Ok(v)
    }
}

/// Minimise `f` from the given vertices (`N + 1` of them; missing ones are filled in from the
/// first with unit steps, extra ones ignored).
pub fn minimize_from<const N: usize, F: FnMut(&[f64; N]) -> f64>(
    f: F,
    mut simplex: Vec<[f64; N]>,
    opts: &NelderMeadOptions,
) -> Minimum<N> {
    if simplex.is_empty() {
        simplex.push([0.0; N]);
    }
    while simplex.len() < N + 1 {
        let mut x = simplex[0];
        x[simplex.len() - 1] += 1.0;
        simplex.push(x);
    }
    simplex.truncate(N + 1);
    let mut c = Counted {
        f,
        evaluations: 0,
        cap: opts.max_evaluations,
        best: None,
    };
    let mut iterations = 0;
    let termination = run(&mut c, simplex, opts, &mut iterations);
    let (x, f) = c.best.unwrap_or(([f64::NAN; N], f64::INFINITY));
    Minimum {
        x,
        f,
        evaluations: c.evaluations,
        iterations,
        termination,
    }
}

fn run<const N: usize, F: FnMut(&[f64; N]) -> f64>(
    c: &mut Counted<N, F>,
    xs: Vec<[f64; N]>,
    opts: &NelderMeadOptions,
    iterations: &mut usize,
) -> Termination {
    let mut v: Vec<([f64; N], f64)> = Vec::with_capacity(N + 1);
    for x in xs {
        match c.eval(&x) {
            Ok(fx) => v.push((x, fx)),
            Err(CapReached) => return Termination::EvaluationCap,
        }
    }
    loop {
        *iterations += 1;
        if step(c, &mut v, opts).is_err() {
            return Termination::EvaluationCap;
        }
        if spread(&v) < opts.epsilon {
            return Termination::Converged;
        }
    }
}

/// Mean distance of the vertices to their centroid (line 17).
pub fn spread<const N: usize>(v: &[([f64; N], f64)]) -> f64 {
    let k = v.len() as f64;
    let centroid: [f64; N] = std::array::from_fn(|d| v.iter().map(|(x, _)| x[d]).sum::<f64>() / k);
    v.iter().map(|(x, _)| dist(x, &centroid)).sum::<f64>() / k
}

fn dist<const N: usize>(a: &[f64; N], b: &[f64; N]) -> f64 {
    (0..N).map(|i| (a[i] - b[i]).powi(2)).sum::<f64>().sqrt()
}

/// `(1 − g) a + g b`: the affine combinations of lines 3, 6 and 11.
fn along<const N: usize>(a: &[f64; N], b: &[f64; N], g: f64) -> [f64; N] {
    std::array::from_fn(|i| (1.0 - g) * a[i] + g * b[i])
}

/// One iteration of Algorithm 1 (lines 1–16).
fn step<const N: usize, F: FnMut(&[f64; N]) -> f64>(
    c: &mut Counted<N, F>,
    v: &mut [([f64; N], f64)],
    o: &NelderMeadOptions,
) -> Result<(), CapReached> {
    // line 1 (stable: ties keep their order)
    v.sort_by(|a, b| a.1.total_cmp(&b.1));
    let n = N;
    // line 2: centroid of the n best
    let xhat: [f64; N] =
        std::array::from_fn(|d| v[..n].iter().map(|(x, _)| x[d]).sum::<f64>() / n as f64);
    let f1 = v[0].1;
    let fnth = v[n - 1].1;
    // line 3: xr = (1 + γr) x̂ − γr x_{n+1}
    let xr = along(&xhat, &v[n].0, -o.reflection);
    let fr = c.eval(&xr)?;
    if fr < f1 {
        // lines 5–8: expansion xe = (1 − γe) x̂ + γe xr
        let xe = along(&xhat, &xr, o.expansion);
        let fe = c.eval(&xe)?;
        v[n] = if fe < f1 { (xe, fe) } else { (xr, fr) };
    } else if fr > fnth {
        // lines 9–13
        if fr <= v[n].1 {
            v[n] = (xr, fr);
        }
        let xc = along(&xhat, &v[n].0, o.contraction);
        let fc = c.eval(&xc)?;
        if fc <= v[n].1 {
            v[n] = (xc, fc);
        } else {
            // deflation: x_i ← x_1 + ½ (x_i − x_1)
            let x1 = v[0].0;
            for vi in v.iter_mut().skip(1) {
                let x = along(&x1, &vi.0, 0.5);
                *vi = (x, c.eval(&x)?);
            }
        }
    } else {
        // line 14
        v[n] = (xr, fr);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn bowl(x: &[f64; 6]) -> f64 {
        let c = [0.3, -1.0, 2.0, 0.5, 0.1, -0.4];
        let w = [1.0, 2.0, 0.5, 4.0, 1.0, 3.0];
        (0..6).map(|i| w[i] * (x[i] - c[i]).powi(2)).sum()
    }

    #[test]
    fn converges_to_the_minimum_of_a_quadratic_bowl() {
        let opts = NelderMeadOptions {
            epsilon: 1e-6,
            ..NelderMeadOptions::default()
        };
        let m = minimize(bowl, &[0.0; 6], &[0.2; 6], &opts);
        assert_eq!(m.termination, Termination::Converged);
        assert!(m.f < 1e-9, "{m:?}");
        let c = [0.3, -1.0, 2.0, 0.5, 0.1, -0.4];
        for i in 0..6 {
            assert!((m.x[i] - c[i]).abs() < 1e-4, "{m:?}");
        }
        assert!(m.evaluations <= opts.max_evaluations);
    }

    #[test]
    fn rosenbrock_in_two_dimensions() {
        let rosen = |x: &[f64; 2]| (1.0 - x[0]).powi(2) + 100.0 * (x[1] - x[0] * x[0]).powi(2);
        let opts = NelderMeadOptions {
            epsilon: 1e-8,
            ..NelderMeadOptions::default()
        };
        let m = minimize(rosen, &[-1.2, 1.0], &[0.1, 0.1], &opts);
        assert_eq!(m.termination, Termination::Converged);
        assert!(
            (m.x[0] - 1.0).abs() < 1e-3 && (m.x[1] - 1.0).abs() < 1e-3,
            "{m:?}"
        );
    }

    #[test]
    fn stopping_rule_is_the_mean_distance_to_the_centroid() {
        // a coarse ε stops early, far from the optimum; the final simplex is below ε
        let mut evals = Vec::new();
        let coarse = NelderMeadOptions {
            epsilon: 0.5,
            ..NelderMeadOptions::default()
        };
        let m = minimize(
            |x: &[f64; 6]| {
                evals.push(*x);
                bowl(x)
            },
            &[0.0; 6],
            &[1.0; 6],
            &coarse,
        );
        assert_eq!(m.termination, Termination::Converged);
        let fine = minimize(bowl, &[0.0; 6], &[1.0; 6], &NelderMeadOptions::default());
        assert!(fine.evaluations > m.evaluations);
        assert!(fine.f < m.f);
        // the initial simplex of size 1 alone has spread above 0.5
        let init: Vec<_> = initial_simplex(&[0.0; 6], &[1.0; 6])
            .into_iter()
            .map(|x| (x, 0.0))
            .collect();
        assert!(spread(&init) > 0.5);
        assert_eq!(evals.len(), m.evaluations);
    }

    #[test]
    fn evaluation_cap_is_respected() {
        let mut calls = 0;
        let opts = NelderMeadOptions {
            epsilon: 0.0, // never converges
            max_evaluations: 57,
            ..NelderMeadOptions::default()
        };
        let m = minimize(
            |x: &[f64; 6]| {
                calls += 1;
                bowl(x)
            },
            &[0.0; 6],
            &POSE_STEPS,
            &opts,
        );
        assert_eq!(m.termination, Termination::EvaluationCap);
        assert_eq!(m.evaluations, 57);
        assert_eq!(calls, 57);
        assert!(m.f < bowl(&[0.0; 6]));
        // a cap smaller than the simplex returns the best of what was evaluated
        let tiny = NelderMeadOptions {
            max_evaluations: 3,
            ..opts
        };
        let m = minimize(bowl, &[0.0; 6], &POSE_STEPS, &tiny);
        assert_eq!((m.evaluations, m.iterations), (3, 0));
        assert!(m.f.is_finite());
    }

    #[test]
    fn initial_simplex_is_the_papers() {
        let g = [0.1, 0.2, 0.3, 0.4, 0.5, 0.6];
        let s = initial_simplex(&g, &POSE_STEPS);
        assert_eq!(s.len(), 7);
        assert_eq!(s[0], g);
        assert!((s[3][2] - 0.3 - 5f64.to_radians()).abs() < 1e-15);
        assert!((s[6][5] - 0.65).abs() < 1e-15);
        assert_eq!(s[6][..5], g[..5]);
    }

    #[test]
    fn nan_costs_are_treated_as_worst() {
        // NaN outside the unit ball: the search stays inside and finds the minimum
        let f = |x: &[f64; 2]| {
            if x[0] * x[0] + x[1] * x[1] > 1.0 {
                f64::NAN
            } else {
                (x[0] - 0.5).powi(2) + (x[1] + 0.2).powi(2)
            }
        };
        let opts = NelderMeadOptions {
            epsilon: 1e-7,
            ..NelderMeadOptions::default()
        };
        let m = minimize(f, &[0.0, 0.0], &[0.3, 0.3], &opts);
        assert!(m.f < 1e-8 && m.f.is_finite(), "{m:?}");
    }

    #[test]
    fn deflation_shrinks_toward_the_best() {
        // |x| has a kink: contraction fails near it and the simplex must deflate to converge
        let f = |x: &[f64; 1]| x[0].abs();
        let opts = NelderMeadOptions {
            epsilon: 1e-9,
            ..NelderMeadOptions::default()
        };
        let m = minimize(f, &[0.3], &[1.0], &opts);
        assert_eq!(m.termination, Termination::Converged);
        assert!(m.x[0].abs() < 1e-8, "{m:?}");
    }

    #[test]
    fn failed_contraction_deflates_every_vertex_halfway_to_the_best() {
        let f = |x: &[f64; 2]| match (x[0], x[1]) {
            (0.0, 0.0) => 0.0,
            (1.0, 0.0) => 1.0,
            (0.0, 1.0) => 2.0,
            _ => 10.0,
        };
        let mut c = Counted {
            f,
            evaluations: 0,
            cap: 100,
            best: None,
        };
        let mut v = vec![([0.0, 1.0], 2.0), ([0.0, 0.0], 0.0), ([1.0, 0.0], 1.0)];
        assert!(step(&mut c, &mut v, &NelderMeadOptions::default()).is_ok());
        // reflection (1, -1) and contraction (0.25, 0.5) both cost 10, then 2 re-evaluations
        assert_eq!(c.evaluations, 4);
        let xs: Vec<[f64; 2]> = v.iter().map(|p| p.0).collect();
        assert_eq!(xs, vec![[0.0, 0.0], [0.5, 0.0], [0.0, 0.5]]);
    }

    #[test]
    fn a_short_simplex_is_completed_with_unit_steps() {
        let mut seen = Vec::new();
        let opts = NelderMeadOptions {
            max_evaluations: 3,
            ..NelderMeadOptions::default()
        };
        minimize_from(
            |x: &[f64; 2]| {
                seen.push(*x);
                0.0
            },
            vec![[2.0, 3.0]],
            &opts,
        );
        assert_eq!(seen, vec![[2.0, 3.0], [3.0, 3.0], [2.0, 4.0]]);
    }
}
