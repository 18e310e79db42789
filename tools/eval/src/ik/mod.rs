//! `regrasp eval ik`: the TRAC-IK evaluation protocol on one arm.
//!
//! N configurations are drawn uniformly within the joint limits, forward kinematics gives the
//! target hand pose, and each solver starts from the mid-limits seed. A solve succeeds when it
//! returns a configuration within the limits whose pose is within the position and rotation
//! tolerances (1e-5 m, 1e-5 rad) of the target. Both solvers see the same poses in the same
//! run: ours ([`robot::ik::IkSolver`]) and the `k` crate's `JacobianIkSolver` with random
//! restarts under a time cap (5 ms).
//!
//! Beyond TRAC-IK's protocol, the first poses are also solved by a dense arm-angle sweep
//! ([`dense_reference`]) to check how often each solver returns the solution nearest the
//! seed, which is what the planner asks of the IK.
//!
//! * [`k_solver`]: the `k` crate's solver on a chain built from our DH model.

pub mod k_solver;

use std::collections::BTreeMap;
use std::fmt;
use std::time::{Duration, Instant};

use nalgebra::Isometry3;
use rand::{RngExt, SeedableRng, rngs::StdRng};
use serde::Serialize;

use robot::ik::{IkError, IkOptions, IkSolver, Unreachable};
use robot::math::pose_error;
use robot::{JointVector, RobotModel, Side};

use k_solver::KSolver;

/// Options of the evaluation.
#[derive(Debug, Clone)]
pub struct IkEvalOptions {
    /// Number of random poses.
    pub poses: usize,
    /// Random seed (poses and k's restarts).
    pub seed: u64,
    /// Arm under test.
    pub side: Side,
    /// Success bound on the position error (m).
    pub position_tolerance: f64,
    /// Success bound on the rotation error (rad).
    pub rotation_tolerance: f64,
    /// Time cap of k's random restarts per pose.
    pub k_time_cap: Duration,
    /// Run the k baseline.
    pub run_k: bool,
    /// k: step scale of the Jacobian solver.
    pub k_jacobian_multiplier: f64,
    /// k: steps per attempt before a random restart (15 with step scale 1 gave k its best
    /// success rate and time on this arm among 10/15/20/50/100 steps and scales 0.5/0.8/1).
    pub k_iterations: usize,
    /// Options of our solver (default preset).
    pub ik: IkOptions,
    /// Options of our solver's second row (fast preset).
    pub ik_fast: IkOptions,
    /// Poses (the first ones) also solved by the dense reference sweep, to score how often
    /// a solver returns the nearest solution; 0 skips the check.
    pub nearest_poses: usize,
}

/// A squared joint distance (rad²) within this of the dense sweep's counts as the nearest.
pub const NEAREST_TOLERANCE: f64 = 1e-3;

/// The reference for "nearest": 2,880 arm angles (0.125° apart) with the adaptive
/// subdivision and 8 refined minima of each kind (about 1.5 ms per pose).
pub fn dense_reference() -> IkOptions {
    IkOptions {
        samples: 2880,
        subdivide: 3,
        subdivide_singular: 0.2,
        refine_candidates: 8,
        refine_infeasible: 8,
        ..IkOptions::default()
    }
}

impl Default for IkEvalOptions {
    fn default() -> Self {
        Self {
            poses: 10_000,
            seed: 1,
            side: Side::Right,
            position_tolerance: 1e-5,
            rotation_tolerance: 1e-5,
            k_time_cap: Duration::from_millis(5),
            run_k: true,
            k_jacobian_multiplier: 1.0,
            k_iterations: 15,
            ik: IkOptions::default(),
            ik_fast: IkOptions::fast(),
            nearest_poses: 1000,
        }
    }
}

/// Results of one solver.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SolverStats {
    /// Solver name.
    pub solver: String,
    /// Poses tried.
    pub poses: usize,
    /// Successful solves.
    pub successes: usize,
    /// successes / poses.
    pub success_rate: f64,
    /// Mean wall time per solve, all solves (µs).
    pub mean_us: f64,
    /// Median (µs).
    pub p50_us: f64,
    /// 99th percentile (µs).
    pub p99_us: f64,
    /// Maximum (µs).
    pub max_us: f64,
    /// Mean over successful solves (µs).
    pub mean_success_us: f64,
    /// Failures by reason.
    pub failures: BTreeMap<String, usize>,
    /// Of the poses checked against the dense sweep (`nearest_checked`), the share solved with
    /// a distance to the seed within [`NEAREST_TOLERANCE`] of the nearest known solution.
    pub nearest_rate: f64,
    /// Poses checked against the dense sweep (those it solved).
    pub nearest_checked: usize,
    /// Largest excess of the squared joint distance over the nearest known (rad²), over the
    /// checked poses the solver solved.
    pub nearest_worst_excess: f64,
    /// Every solve time (µs, ascending), for plots; not in the JSON report.
    #[serde(skip)]
    pub times_us: Vec<f64>,
}

/// The evaluation report.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct IkEvalReport {
    /// Arm.
    pub side: Side,
    /// Poses.
    pub poses: usize,
    /// Seed.
    pub seed: u64,
    /// Position tolerance (m).
    pub position_tolerance: f64,
    /// Rotation tolerance (rad).
    pub rotation_tolerance: f64,
    /// k's time cap (ms).
    pub k_time_cap_ms: f64,
    /// Our analytic solver, default options.
    pub ours: SolverStats,
    /// Our analytic solver, fast preset.
    pub ours_fast: SolverStats,
    /// The k baseline, if run.
    pub k: Option<SolverStats>,
    /// Largest FK disagreement between our model and the k chain over the poses (m, rad).
    pub fk_agreement: (f64, f64),
}

/// Errors of the evaluation.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EvalError {
    /// Zero poses requested.
    #[error("the evaluation needs at least one pose")]
    NoPoses,
    /// Our IK cannot be built for this arm.
    #[error(transparent)]
    Ik(#[from] IkError),
}

/// How often `found` (squared distance to the seed per pose, infinite where the solver failed)
/// is within [`NEAREST_TOLERANCE`] of `nearest` (the dense sweep's; infinite: not checked).
fn nearest_score(found: &[f64], nearest: &[f64]) -> (f64, usize, f64) {
    let mut hits = 0;
    let mut checked = 0;
    let mut worst = 0.0f64;
    for (f, n) in found.iter().zip(nearest) {
        if !n.is_finite() {
            continue;
        }
        checked += 1;
        let excess = f - n;
        if excess <= NEAREST_TOLERANCE {
            hits += 1;
        }
        if f.is_finite() {
            worst = worst.max(excess);
        }
    }
    let rate = if checked == 0 {
        f64::NAN
    } else {
        hits as f64 / checked as f64
    };
    (rate, checked, worst)
}

fn stats(
    name: &str,
    times_us: &mut [f64],
    ok: &[bool],
    failures: BTreeMap<String, usize>,
    nearest: (f64, usize, f64),
) -> SolverStats {
    let n = times_us.len();
    let successes = ok.iter().filter(|b| **b).count();
    let mean = times_us.iter().sum::<f64>() / n as f64;
    let succ_times: Vec<f64> = times_us
        .iter()
        .zip(ok)
        .filter(|(_, o)| **o)
        .map(|(t, _)| *t)
        .collect();
    let mean_success = if succ_times.is_empty() {
        f64::NAN
    } else {
        succ_times.iter().sum::<f64>() / succ_times.len() as f64
    };
    times_us.sort_by(|a, b| a.total_cmp(b));
    let pct = |p: f64| times_us[((p * (n - 1) as f64).round() as usize).min(n - 1)];
    SolverStats {
        solver: name.to_string(),
        poses: n,
        successes,
        success_rate: successes as f64 / n as f64,
        mean_us: mean,
        p50_us: pct(0.5),
        p99_us: pct(0.99),
        max_us: times_us[n - 1],
        mean_success_us: mean_success,
        failures,
        nearest_rate: nearest.0,
        nearest_checked: nearest.1,
        nearest_worst_excess: nearest.2,
        times_us: times_us.to_vec(),
    }
}

fn reason_key(e: &IkError) -> String {
    match e {
        IkError::Unreachable { reason, .. } => match reason {
            Unreachable::TooFar { .. } => "too far".into(),
            Unreachable::TooClose { .. } => "too close".into(),
            Unreachable::ElbowLimit { .. } => "elbow limit".into(),
            Unreachable::JointLimits { .. } => "joint limits".into(),
            Unreachable::Inaccurate { .. } => "inaccurate".into(),
        },
        other => other.to_string(),
    }
}

/// Run the protocol.
pub fn run(model: &RobotModel, opts: &IkEvalOptions) -> Result<IkEvalReport, EvalError> {
    if opts.poses == 0 {
        return Err(EvalError::NoPoses);
    }
    let arm = model.arm(opts.side);
    let mut rng = StdRng::seed_from_u64(opts.seed);
    let configs: Vec<JointVector> = (0..opts.poses)
        .map(|_| std::array::from_fn(|i| rng.random_range(arm.lower[i]..=arm.upper[i])))
        .collect();
    let targets: Vec<Isometry3<f64>> = configs
        .iter()
        .map(|q| arm.hand_frame_unchecked(q).to_isometry())
        .collect();
    let seed = arm.mid_limits();
    let accept = |q: &JointVector, target: &Isometry3<f64>| -> bool {
        arm.within_limits(q) && {
            let (dp, dr) = pose_error(&arm.hand_frame_unchecked(q).to_isometry(), target);
            dp <= opts.position_tolerance && dr <= opts.rotation_tolerance
        }
    };

    let solver = IkSolver::new(arm)?;
    // the nearest solution known for the first poses (infinite: not checked)
    let dense = dense_reference();
    let weights = dense.weights;
    let nearest: Vec<f64> = targets
        .iter()
        .take(opts.nearest_poses)
        .map(|t| {
            solver
                .solve(t, &seed, &dense)
                .map_or(f64::INFINITY, |s| s.distance)
        })
        .collect();
    let distance = |q: &JointVector| -> f64 {
        (0..q.len())
            .map(|i| weights[i] * (q[i] - seed[i]).powi(2))
            .sum()
    };

    // ours, default (nearest-solution) and fast presets
    let run_ours = |name: &str, ik: &IkOptions| -> SolverStats {
        let mut times = Vec::with_capacity(opts.poses);
        let mut ok = Vec::with_capacity(opts.poses);
        let mut found = vec![f64::INFINITY; nearest.len()];
        let mut failures = BTreeMap::new();
        for (i, t) in targets.iter().enumerate() {
            let start = Instant::now();
            let res = solver.solve(t, &seed, ik);
            let dt = start.elapsed();
            times.push(dt.as_secs_f64() * 1e6);
            match res {
                Ok(sol) if accept(&sol.q, t) => {
                    ok.push(true);
                    if let Some(f) = found.get_mut(i) {
                        *f = distance(&sol.q);
                    }
                }
                Ok(_) => {
                    ok.push(false);
                    *failures.entry("inaccurate".to_string()).or_insert(0) += 1;
                }
                Err(e) => {
                    ok.push(false);
                    *failures.entry(reason_key(&e)).or_insert(0) += 1;
                }
            }
        }
        stats(
            name,
            &mut times,
            &ok,
            failures,
            nearest_score(&found, &nearest),
        )
    };
    let ours = run_ours("regrasp analytic, default (nearest)", &opts.ik);
    let ours_fast = run_ours("regrasp analytic, fast preset", &opts.ik_fast);

    // k
    let ks = KSolver::new(
        arm,
        0.5 * opts.position_tolerance,
        0.5 * opts.rotation_tolerance,
        opts.k_jacobian_multiplier,
        opts.k_iterations.max(1),
    );
    let mut fk_agreement = (0.0f64, 0.0f64);
    for (q, t) in configs.iter().zip(&targets).take(100) {
        let (dp, dr) = pose_error(&ks.fk(q), t);
        fk_agreement = (fk_agreement.0.max(dp), fk_agreement.1.max(dr));
    }
    let k = if opts.run_k {
        let mut times = Vec::with_capacity(opts.poses);
        let mut ok = Vec::with_capacity(opts.poses);
        let mut failures = BTreeMap::new();
        let mut found = vec![f64::INFINITY; nearest.len()];
        let mut krng = StdRng::seed_from_u64(opts.seed ^ 0x6b5f_7265_7374_6172);
        for (i, t) in targets.iter().enumerate() {
            let start = Instant::now();
            let (res, _attempts) = ks.solve(t, &seed, opts.k_time_cap, &mut krng);
            let dt = start.elapsed();
            times.push(dt.as_secs_f64() * 1e6);
            match res {
                Some(q) if accept(&q, t) => {
                    ok.push(true);
                    if let Some(f) = found.get_mut(i) {
                        *f = distance(&q);
                    }
                }
                Some(_) => {
                    ok.push(false);
                    *failures.entry("inaccurate".to_string()).or_insert(0) += 1;
                }
                None => {
                    ok.push(false);
                    *failures.entry("time cap".to_string()).or_insert(0) += 1;
                }
            }
        }
        Some(stats(
            &format!(
                "k JacobianIkSolver x{} <={} steps, restarts, {} ms cap",
                opts.k_jacobian_multiplier,
                opts.k_iterations,
                opts.k_time_cap.as_secs_f64() * 1e3
            ),
            &mut times,
            &ok,
            failures,
            nearest_score(&found, &nearest),
        ))
    } else {
        None
    };
    Ok(IkEvalReport {
        side: opts.side,
        poses: opts.poses,
        seed: opts.seed,
        position_tolerance: opts.position_tolerance,
        rotation_tolerance: opts.rotation_tolerance,
        k_time_cap_ms: opts.k_time_cap.as_secs_f64() * 1e3,
        ours,
        ours_fast,
        k,
        fk_agreement,
    })
}

impl fmt::Display for IkEvalReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "IK evaluation, {} arm: {} random configurations within limits (seed {}), FK → pose, IK from the mid-limits seed",
            self.side, self.poses, self.seed
        )?;
        writeln!(
            f,
            "success: within limits, position ≤ {:e} m, rotation ≤ {:e} rad",
            self.position_tolerance, self.rotation_tolerance
        )?;
        let checked = self.ours.nearest_checked;
        if checked > 0 {
            writeln!(
                f,
                "nearest: returned the solution nearest the seed (within {NEAREST_TOLERANCE:e} rad² of a dense arm-angle sweep), first {checked} poses"
            )?;
        }
        writeln!(
            f,
            "{:<58} {:>9} {:>10} {:>10} {:>10} {:>10} {:>9}",
            "solver", "success", "mean µs", "p50 µs", "p99 µs", "max µs", "nearest"
        )?;
        for s in [&self.ours, &self.ours_fast]
            .into_iter()
            .chain(self.k.iter())
        {
            let nearest = if s.nearest_checked > 0 {
                format!("{:.1}%", 100.0 * s.nearest_rate)
            } else {
                "-".into()
            };
            writeln!(
                f,
                "{:<58} {:>8.3}% {:>10.2} {:>10.2} {:>10.2} {:>10.1} {:>9}",
                s.solver,
                100.0 * s.success_rate,
                s.mean_us,
                s.p50_us,
                s.p99_us,
                s.max_us,
                nearest
            )?;
            if !s.failures.is_empty() {
                let list: Vec<String> = s
                    .failures
                    .iter()
                    .map(|(k, v)| format!("{k}: {v}"))
                    .collect();
                writeln!(f, "{:<58} failures: {}", "", list.join(", "))?;
            }
        }
        write!(
            f,
            "model vs k chain FK agreement: {:.1e} m, {:.1e} rad",
            self.fk_agreement.0, self.fk_agreement.1
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn text_has_nearest(t: &str) -> bool {
        t.contains("nearest") && t.contains("dense arm-angle sweep")
    }

    #[test]
    fn nearest_score_counts_only_checked_poses() {
        let inf = f64::INFINITY;
        let (rate, checked, worst) = nearest_score(&[1.0, 2.5, inf, 7.0], &[1.0, 2.0, 3.0, inf]);
        assert_eq!(checked, 3);
        assert!((rate - 1.0 / 3.0).abs() < 1e-12);
        assert_eq!(worst, 0.5); // a failed solve is a miss, not an excess
    }

    #[test]
    fn small_evaluation_runs_both_solvers_on_the_same_poses() {
        let m = RobotModel::default_herb();
        let opts = IkEvalOptions {
            poses: 20,
            k_time_cap: Duration::from_millis(20),
            ..IkEvalOptions::default()
        };
        let rep = run(&m, &opts).unwrap();
        assert_eq!(rep.ours.poses, 20);
        assert!(rep.ours.successes >= 19, "{rep}");
        assert!(rep.ours_fast.successes >= 19, "{rep}");
        // the default preset is checked against the dense sweep and finds the nearest mostly
        assert_eq!(rep.ours.nearest_checked, 20, "{rep}");
        assert!(rep.ours.nearest_rate >= 0.8, "{rep}");
        assert!(text_has_nearest(&rep.to_string()));
        let k = rep.k.as_ref().unwrap();
        assert_eq!(k.poses, 20);
        assert!(
            rep.fk_agreement.0 < 1e-12 && rep.fk_agreement.1 < 1e-9,
            "{:?}",
            rep.fk_agreement
        );
        let text = rep.to_string();
        assert!(text.contains("success") && text.contains("k JacobianIkSolver"));
        let json = serde_json::to_value(&rep).unwrap();
        assert!(json["ours"]["success_rate"].as_f64().unwrap() >= 0.95);
        assert!(matches!(
            run(&m, &IkEvalOptions { poses: 0, ..opts }),
            Err(EvalError::NoPoses)
        ));
    }
}
