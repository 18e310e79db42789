//! CMA-ES, (μ/μ_w, λ) with the standard parameters of Hansen's tutorial ("The CMA Evolution
//! Strategy: A Tutorial", 2016): a peer of Nelder–Mead for eq. 5, whose max terms make kinks
//! a simplex can collapse onto, while a sampled population steps over them.
//!
//! Written here rather than taken from the `cmaes` crate, which would bring a second nalgebra
//! and rand into the build. Coordinates are scaled by `scales` (rad and m differ), so `sigma`
//! is in units of those scales.

use nalgebra::{DMatrix, DVector, SymmetricEigen};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};

use crate::nelder_mead::{Minimum, Termination};

/// Options of [`minimize`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CmaesOptions {
    /// Initial step size, in units of the scales.
    pub sigma: f64,
    /// Population size λ (0: the default `4 + ⌊3 ln n⌋`).
    pub population: usize,
    /// Stop when `σ · max √C_ii` (scaled units) falls below it.
    pub tol_x: f64,
    /// Stop when the best costs of the last `10 + ⌈30 n / λ⌉` generations and the current
    /// generation's costs span less than it.
    pub tol_f: f64,
    /// Stop after this many cost evaluations.
    pub max_evaluations: usize,
    /// Seed of the sampling.
    pub seed: u64,
}

impl Default for CmaesOptions {
    /// σ = 2 scales (10°, 10 cm with the pose steps), the default λ, tolerances in the spirit
    /// of Algorithm 1's ε = 0.01, the same 5000-evaluation cap.
    fn default() -> Self {
        Self {
            sigma: 2.0,
            population: 0,
            tol_x: 0.05,
            tol_f: 1e-4,
            max_evaluations: 5000,
            seed: 0,
        }
    }
}

fn standard_normal(rng: &mut StdRng) -> f64 {
    // Box–Muller; 1 − u keeps the logarithm's argument in (0, 1]
    let u: f64 = 1.0 - rng.random::<f64>();
    let v: f64 = rng.random::<f64>();
    (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
}

/// Minimise `f` from `guess`, the search distribution's coordinates scaled by `scales`.
/// Non-finite costs rank last. Returns the best point evaluated.
pub fn minimize<const N: usize, F: FnMut(&[f64; N]) -> f64>(
    mut f: F,
    guess: &[f64; N],
    scales: &[f64; N],
    opts: &CmaesOptions,
) -> Minimum<N> {
    let n = N as f64;
    let lambda = if opts.population >= 2 {
        opts.population
    } else {
        4 + (3.0 * n.ln()).floor() as usize
    };
    let mu = lambda / 2;
    let raw: Vec<f64> = (0..mu)
        .map(|i| (mu as f64 + 0.5).ln() - ((i + 1) as f64).ln())
        .collect();
    let sum: f64 = raw.iter().sum();
    let w: Vec<f64> = raw.iter().map(|v| v / sum).collect();
    let mueff = 1.0 / w.iter().map(|v| v * v).sum::<f64>();
    let cc = (4.0 + mueff / n) / (n + 4.0 + 2.0 * mueff / n);
    let cs = (mueff + 2.0) / (n + mueff + 5.0);
    let c1 = 2.0 / ((n + 1.3).powi(2) + mueff);
    let cmu = (1.0 - c1).min(2.0 * (mueff - 2.0 + 1.0 / mueff) / ((n + 2.0).powi(2) + mueff));
    let damps = 1.0 + 2.0 * (((mueff - 1.0) / (n + 1.0)).sqrt() - 1.0).max(0.0) + cs;
    let chi_n = n.sqrt() * (1.0 - 1.0 / (4.0 * n) + 1.0 / (21.0 * n * n));
    let history_len = 10 + (30.0 * n / lambda as f64).ceil() as usize;

    let scale = DVector::from_column_slice(scales);
    let to_x = |z: &DVector<f64>| -> [f64; N] { std::array::from_fn(|i| z[i] * scale[i]) };
    let mut rng = StdRng::seed_from_u64(opts.seed);
    let mut mean = DVector::from_fn(N, |i, _| guess[i] / scale[i]);
    let mut sigma = opts.sigma;
    let mut c = DMatrix::<f64>::identity(N, N);
    let (mut pc, mut ps) = (DVector::zeros(N), DVector::zeros(N));
    let mut best = (*guess, f64::INFINITY);
    let mut evaluations = 0;
    let mut generations = 0;
    let mut history: Vec<f64> = Vec::new();
    let termination = loop {
        let eig = SymmetricEigen::new(c.clone());
        let d = eig.eigenvalues.map(|v| v.max(1e-300).sqrt());
        let b = eig.eigenvectors;
        let mut pop: Vec<(f64, DVector<f64>, DVector<f64>)> = Vec::with_capacity(lambda);
        for _ in 0..lambda {
            if evaluations >= opts.max_evaluations {
                break;
            }
            let z = DVector::from_fn(N, |_, _| standard_normal(&mut rng));
            let y = &b * z.component_mul(&d);
            let x = &mean + sigma * &y;
            let p = to_x(&x);
            let mut v = f(&p);
            evaluations += 1;
            if !v.is_finite() {
                v = f64::INFINITY;
            }
            if v < best.1 {
                best = (p, v);
            }
            pop.push((v, x, y));
        }
        if pop.len() < lambda {
            break Termination::EvaluationCap;
        }
        generations += 1;
        pop.sort_by(|a, b| a.0.total_cmp(&b.0));
        let old = mean.clone();
        let y_w = pop
            .iter()
            .zip(&w)
            .fold(DVector::zeros(N), |acc, (p, wi)| acc + *wi * &p.2);
        mean = &old + sigma * &y_w;
        // C^(-1/2) y_w = B D⁻¹ Bᵀ y_w
        let c_inv_sqrt_y = &b * (b.transpose() * &y_w).component_div(&d);
        ps = (1.0 - cs) * &ps + (cs * (2.0 - cs) * mueff).sqrt() * c_inv_sqrt_y;
        let gen_decay = 1.0 - (1.0 - cs).powi(2 * generations as i32);
        let hsig = ps.norm() / gen_decay.sqrt() / chi_n < 1.4 + 2.0 / (n + 1.0);
        let h = if hsig { 1.0 } else { 0.0 };
        pc = (1.0 - cc) * &pc + h * (cc * (2.0 - cc) * mueff).sqrt() * &y_w;
        let rank_mu = pop
            .iter()
            .zip(&w)
            .fold(DMatrix::zeros(N, N), |acc, (p, wi)| {
                acc + *wi * &p.2 * p.2.transpose()
            });
        c = (1.0 - c1 - cmu) * &c
            + c1 * (&pc * pc.transpose() + (1.0 - h) * cc * (2.0 - cc) * &c)
            + cmu * rank_mu;
        c = 0.5 * (&c + c.transpose()); // keep it symmetric against round-off
        sigma *= ((cs / damps) * (ps.norm() / chi_n - 1.0)).exp();

        history.push(pop[0].0);
        if history.len() > history_len {
            history.remove(0);
        }
        let spread = |v: &mut dyn Iterator<Item = f64>| {
            let (lo, hi) = v.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), x| {
                (lo.min(x), hi.max(x))
            });
            hi - lo
        };
        let max_sd = sigma * c.diagonal().iter().fold(0.0f64, |m, v| m.max(v.sqrt()));
        let flat = history.len() == history_len
            && spread(&mut history.iter().copied()) < opts.tol_f
            && spread(&mut pop.iter().map(|p| p.0)) < opts.tol_f;
        if max_sd < opts.tol_x || flat || !sigma.is_finite() {
            break Termination::Converged;
        }
    };
    Minimum {
        x: best.0,
        f: best.1,
        evaluations,
        iterations: generations,
        termination,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finds_the_minimum_of_an_ill_scaled_rotated_quadratic() {
        // an ellipsoid with axes 1:100, rotated, its minimum away from the start
        let c = [1.0, -2.0, 0.5, 3.0];
        let f = |x: &[f64; 4]| {
            let d: Vec<f64> = (0..4).map(|i| x[i] - c[i]).collect();
            let (u, v) = (d[0] + d[1], d[0] - d[1]);
            u * u + 100.0 * v * v + d[2] * d[2] + 10.0 * d[3] * d[3]
        };
        let opts = CmaesOptions {
            tol_x: 1e-6,
            tol_f: 1e-12,
            ..CmaesOptions::default()
        };
        let m = minimize(f, &[0.0; 4], &[1.0; 4], &opts);
        assert_eq!(m.termination, Termination::Converged);
        assert!(m.f < 1e-8, "{m:?}");
        for i in 0..4 {
            assert!((m.x[i] - c[i]).abs() < 1e-3, "{m:?}");
        }
        // seeded: the same run twice
        assert_eq!(m, minimize(f, &[0.0; 4], &[1.0; 4], &opts));
    }

    #[test]
    fn handles_a_max_of_absolute_values_and_the_cap() {
        // eq. 5's shape: a sum of max-norms, kinked along many hyperplanes
        let f = |x: &[f64; 6]| {
            let a = (0..3).fold(0.0f64, |m, i| m.max((x[i] - 0.3).abs()));
            let b = (3..6).fold(0.0f64, |m, i| m.max((x[i] + 0.2 * i as f64).abs()));
            a + b
        };
        let m = minimize(f, &[2.0; 6], &[0.5; 6], &CmaesOptions::default());
        assert!(m.f < 0.05, "{m:?}");
        let capped = CmaesOptions {
            max_evaluations: 25,
            ..CmaesOptions::default()
        };
        let m = minimize(f, &[2.0; 6], &[0.5; 6], &capped);
        assert_eq!(m.termination, Termination::EvaluationCap);
        assert_eq!(m.evaluations, 25);
        // NaN costs never win
        let m = minimize(|_: &[f64; 2]| f64::NAN, &[0.0; 2], &[1.0; 2], &capped);
        assert_eq!(m.f, f64::INFINITY);
    }
}
