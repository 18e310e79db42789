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
//! seed, which is what the planner asks of the IK. "Nearest" is judged under both
//! [`NearestMetric`]s, each against a dense sweep ranking by that metric: the weighted squared
//! joint distance (the IK's default ranking) and the largest joint displacement (the planner's
//! cost, eq. 5). Our solver runs once per metric and preset, so the report gives each
//! metric's own rate (the solver ranking by it, judged by it) and the cross figures (e.g. the
//! L2 solver's answer judged by the largest displacement).
//!
//! * [`k_solver`]: the `k` crate's solver on a chain built from our DH model.

pub mod k_solver;

use std::collections::BTreeMap;
use std::fmt;
use std::time::{Duration, Instant};

use nalgebra::Isometry3;
use rand::{RngExt, SeedableRng, rngs::StdRng};
use serde::Serialize;

use robot::ik::{IkError, IkOptions, IkSolver, NearestMetric, Unreachable};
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
    /// Options of our solver (default preset); its metric is set per row: weighted L2 for
    /// `ours`, each of [`IkEvalOptions::other_metrics`] for `ours_other_metrics`.
    pub ik: IkOptions,
    /// Options of our solver's fast preset rows (metric set per row as above).
    pub ik_fast: IkOptions,
    /// Metrics our solver also ranks by, beyond the weighted L2 of the first two rows: two
    /// more rows (default and fast preset) for each.
    pub other_metrics: Vec<NearestMetric>,
    /// Poses (the first ones) also solved by the dense reference sweep, to score how often
    /// a solver returns the nearest solution; 0 skips the check.
    pub nearest_poses: usize,
}

/// A squared joint distance (rad²) within this of the dense sweep's counts as the nearest.
pub const NEAREST_TOLERANCE: f64 = 1e-3;

/// A largest joint displacement (rad) within this of the dense sweep's counts as the nearest
/// under [`NearestMetric::MaxDisplacement`].
pub const NEAREST_MAX_TOLERANCE: f64 = 1e-3;

/// The tolerance of "nearest" under `metric`.
pub fn nearest_tolerance(metric: NearestMetric) -> f64 {
    match metric {
        NearestMetric::WeightedL2 => NEAREST_TOLERANCE,
        NearestMetric::MaxDisplacement => NEAREST_MAX_TOLERANCE,
    }
}

/// The reference for "nearest" (weighted L2): 2,880 arm angles (0.125° apart) with the
/// adaptive subdivision and 8 refined minima of each kind (about 1.5 ms per pose).
pub fn dense_reference() -> IkOptions {
    dense_reference_for(NearestMetric::WeightedL2)
}

/// [`dense_reference`] ranking by `metric`.
pub fn dense_reference_for(metric: NearestMetric) -> IkOptions {
    IkOptions::dense_reference(metric)
}

/// A short name of a metric for solver names and tables.
pub fn metric_name(metric: NearestMetric) -> &'static str {
    match metric {
        NearestMetric::WeightedL2 => "L2",
        NearestMetric::MaxDisplacement => "max-displacement",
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
            other_metrics: vec![NearestMetric::MaxDisplacement],
            nearest_poses: 1000,
        }
    }
}

/// How often a solver returned the nearest solution under one metric.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct NearestScore {
    /// The metric judged by (the dense sweep ranks by it too).
    pub metric: NearestMetric,
    /// Of the poses checked against the dense sweep (`checked`), the share solved with a
    /// distance to the seed within [`nearest_tolerance`] of the nearest known solution.
    pub rate: f64,
    /// Poses checked against the dense sweep (those it solved).
    pub checked: usize,
    /// Largest excess of the distance over the nearest known (rad² or rad), over the checked
    /// poses the solver solved.
    pub worst_excess: f64,
}

/// Results of one solver.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SolverStats {
    /// Solver name.
    pub solver: String,
    /// The metric our solver ranked its solutions by (`None`: the k baseline, which returns
    /// the first solution its restarts find).
    pub metric: Option<NearestMetric>,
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
    /// a squared distance to the seed within [`NEAREST_TOLERANCE`] of the nearest known
    /// solution (weighted L2; the same as `nearest[0]`, kept for existing readers).
    pub nearest_rate: f64,
    /// Poses checked against the dense sweep (those it solved).
    pub nearest_checked: usize,
    /// Largest excess of the squared joint distance over the nearest known (rad²), over the
    /// checked poses the solver solved.
    pub nearest_worst_excess: f64,
    /// The nearest-solution score under each metric evaluated (weighted L2 first, then the
    /// largest joint displacement), whatever metric the solver ranked by.
    pub nearest: Vec<NearestScore>,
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
    /// Our analytic solver, default options (weighted L2 metric).
    pub ours: SolverStats,
    /// Our analytic solver, fast preset (weighted L2 metric).
    pub ours_fast: SolverStats,
    /// Our analytic solver ranking by each of [`IkEvalOptions::other_metrics`], default then
    /// fast preset for each.
    pub ours_other_metrics: Vec<SolverStats>,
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

/// How often `found` (distance to the seed per pose, infinite where the solver failed) is
/// within `tolerance` of `nearest` (the dense sweep's; infinite: not checked).
fn nearest_score(found: &[f64], nearest: &[f64], tolerance: f64) -> (f64, usize, f64) {
    let mut hits = 0;
    let mut checked = 0;
    let mut worst = 0.0f64;
    for (f, n) in found.iter().zip(nearest) {
        if !n.is_finite() {
            continue;
        }
        checked += 1;
        let excess = f - n;
        if excess <= tolerance {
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

/// The dense sweep's nearest distance per checked pose under one metric.
struct DenseNearest {
    metric: NearestMetric,
    weights: JointVector,
    /// Per pose (the first `nearest_poses`), infinite where the dense sweep found none.
    distance: Vec<f64>,
}

impl DenseNearest {
    /// The score of a solver's answers (`None` where it failed) on the checked poses.
    fn score(&self, seed: &JointVector, answers: &[Option<JointVector>]) -> NearestScore {
        let found: Vec<f64> = answers
            .iter()
            .map(|a| {
                a.as_ref().map_or(f64::INFINITY, |q| {
                    self.metric.distance(q, seed, &self.weights)
                })
            })
            .collect();
        let (rate, checked, worst_excess) =
            nearest_score(&found, &self.distance, nearest_tolerance(self.metric));
        NearestScore {
            metric: self.metric,
            rate,
            checked,
            worst_excess,
        }
    }
}

/// Scores under every reference; the L2 one first (`nearest_rate` & co. of [`SolverStats`]).
fn scores(
    dense: &[DenseNearest],
    seed: &JointVector,
    answers: &[Option<JointVector>],
) -> Vec<NearestScore> {
    dense.iter().map(|d| d.score(seed, answers)).collect()
}

fn stats(
    name: &str,
    metric: Option<NearestMetric>,
    times_us: &mut [f64],
    ok: &[bool],
    failures: BTreeMap<String, usize>,
    nearest: Vec<NearestScore>,
) -> SolverStats {
    let l2 = nearest
        .iter()
        .find(|s| s.metric == NearestMetric::WeightedL2)
        .copied();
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
        metric,
        poses: n,
        successes,
        success_rate: successes as f64 / n as f64,
        mean_us: mean,
        p50_us: pct(0.5),
        p99_us: pct(0.99),
        max_us: times_us[n - 1],
        mean_success_us: mean_success,
        failures,
        nearest_rate: l2.map_or(f64::NAN, |s| s.rate),
        nearest_checked: l2.map_or(0, |s| s.checked),
        nearest_worst_excess: l2.map_or(0.0, |s| s.worst_excess),
        nearest,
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
    // the nearest solution known for the first poses under each metric (infinite: not
    // checked), L2 first
    let mut metrics = vec![NearestMetric::WeightedL2];
    for m in &opts.other_metrics {
        if !metrics.contains(m) {
            metrics.push(*m);
        }
    }
    let dense: Vec<DenseNearest> = metrics
        .iter()
        .map(|&metric| {
            let o = dense_reference_for(metric);
            let distance = targets
                .iter()
                .take(opts.nearest_poses)
                .map(|t| {
                    solver
                        .solve(t, &seed, &o)
                        .map_or(f64::INFINITY, |s| s.distance)
                })
                .collect();
            DenseNearest {
                metric,
                weights: o.weights,
                distance,
            }
        })
        .collect();
    let checked = opts.nearest_poses.min(targets.len());

    // ours: for each metric, the default (nearest-solution) and fast presets
    let run_ours = |name: &str, ik: &IkOptions| -> SolverStats {
        let mut times = Vec::with_capacity(opts.poses);
        let mut ok = Vec::with_capacity(opts.poses);
        let mut answers = vec![None; checked];
        let mut failures = BTreeMap::new();
        for (i, t) in targets.iter().enumerate() {
            let start = Instant::now();
            let res = solver.solve(t, &seed, ik);
            let dt = start.elapsed();
            times.push(dt.as_secs_f64() * 1e6);
            match res {
                Ok(sol) if accept(&sol.q, t) => {
                    ok.push(true);
                    if let Some(a) = answers.get_mut(i) {
                        *a = Some(sol.q);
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
            Some(ik.metric),
            &mut times,
            &ok,
            failures,
            scores(&dense, &seed, &answers),
        )
    };
    let with_metric = |o: &IkOptions, metric| IkOptions {
        metric,
        ..o.clone()
    };
    let l2 = NearestMetric::WeightedL2;
    let ours = run_ours(
        "regrasp analytic, default (nearest)",
        &with_metric(&opts.ik, l2),
    );
    let ours_fast = run_ours(
        "regrasp analytic, fast preset",
        &with_metric(&opts.ik_fast, l2),
    );
    let mut ours_other_metrics = Vec::new();
    for &m in metrics.iter().skip(1) {
        let name = metric_name(m);
        ours_other_metrics.push(run_ours(
            &format!("regrasp analytic, default, {name}"),
            &with_metric(&opts.ik, m),
        ));
        ours_other_metrics.push(run_ours(
            &format!("regrasp analytic, fast preset, {name}"),
            &with_metric(&opts.ik_fast, m),
        ));
    }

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
        let mut answers = vec![None; checked];
        let mut krng = StdRng::seed_from_u64(opts.seed ^ 0x6b5f_7265_7374_6172);
        for (i, t) in targets.iter().enumerate() {
            let start = Instant::now();
            let (res, _attempts) = ks.solve(t, &seed, opts.k_time_cap, &mut krng);
            let dt = start.elapsed();
            times.push(dt.as_secs_f64() * 1e6);
            match res {
                Some(q) if accept(&q, t) => {
                    ok.push(true);
                    if let Some(a) = answers.get_mut(i) {
                        *a = Some(q);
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
            None,
            &mut times,
            &ok,
            failures,
            scores(&dense, &seed, &answers),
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
        ours_other_metrics,
        k,
        fk_agreement,
    })
}

impl IkEvalReport {
    /// Every solver row in table order: our L2 default and fast rows, our other metrics' rows,
    /// the k baseline.
    pub fn solvers(&self) -> impl Iterator<Item = &SolverStats> {
        [&self.ours, &self.ours_fast]
            .into_iter()
            .chain(&self.ours_other_metrics)
            .chain(self.k.iter())
    }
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
        // the metrics judged by, from the first row's scores (every row has the same)
        let judged: Vec<(NearestMetric, usize)> = self
            .ours
            .nearest
            .iter()
            .filter(|s| s.checked > 0)
            .map(|s| (s.metric, s.checked))
            .collect();
        for (metric, checked) in &judged {
            let (tol, unit) = match metric {
                NearestMetric::WeightedL2 => {
                    (NEAREST_TOLERANCE, "rad² (weighted squared joint distance)")
                }
                NearestMetric::MaxDisplacement => {
                    (NEAREST_MAX_TOLERANCE, "rad (largest joint displacement)")
                }
            };
            writeln!(
                f,
                "nearest {}: returned the solution nearest the seed under this metric (within {tol:e} {unit} of a dense arm-angle sweep ranking by it), first {checked} poses",
                metric_name(*metric)
            )?;
        }
        write!(
            f,
            "{:<58} {:>9} {:>10} {:>10} {:>10} {:>10}",
            "solver", "success", "mean µs", "p50 µs", "p99 µs", "max µs"
        )?;
        for (metric, _) in &judged {
            write!(f, " {:>22}", format!("nearest {}", metric_name(*metric)))?;
        }
        writeln!(f)?;
        for s in self.solvers() {
            write!(
                f,
                "{:<58} {:>8.3}% {:>10.2} {:>10.2} {:>10.2} {:>10.1}",
                s.solver,
                100.0 * s.success_rate,
                s.mean_us,
                s.p50_us,
                s.p99_us,
                s.max_us,
            )?;
            for (metric, _) in &judged {
                let cell = s
                    .nearest
                    .iter()
                    .find(|n| n.metric == *metric && n.checked > 0)
                    .map_or("-".into(), |n| {
                        // the solver's own metric is marked: the rest are cross figures
                        let own = if s.metric == Some(*metric) { "*" } else { " " };
                        format!("{:.1}%{own}", 100.0 * n.rate)
                    });
                write!(f, " {cell:>22}")?;
            }
            writeln!(f)?;
            if !s.failures.is_empty() {
                let list: Vec<String> = s
                    .failures
                    .iter()
                    .map(|(k, v)| format!("{k}: {v}"))
                    .collect();
                writeln!(f, "{:<58} failures: {}", "", list.join(", "))?;
            }
        }
        if !judged.is_empty() {
            writeln!(
                f,
                "* the metric the solver ranks by; other nearest columns judge its answer by another metric"
            )?;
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
        let (rate, checked, worst) = nearest_score(
            &[1.0, 2.5, inf, 7.0],
            &[1.0, 2.0, 3.0, inf],
            NEAREST_TOLERANCE,
        );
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

        // every row is judged under both metrics; the max-displacement rows rank by theirs
        assert_eq!(rep.ours_other_metrics.len(), 2, "{rep}");
        for s in rep.solvers() {
            let metrics: Vec<NearestMetric> = s.nearest.iter().map(|n| n.metric).collect();
            assert_eq!(
                metrics,
                [NearestMetric::WeightedL2, NearestMetric::MaxDisplacement]
            );
            assert!(s.nearest.iter().all(|n| n.checked == 20), "{rep}");
            assert_eq!(s.nearest_rate, s.nearest[0].rate);
        }
        let md = &rep.ours_other_metrics[0];
        assert_eq!(md.metric, Some(NearestMetric::MaxDisplacement));
        assert!(md.successes >= 19, "{rep}");
        assert!(md.nearest[1].rate >= 0.8, "{rep}");
        assert!(text.contains("nearest max-displacement") && text.contains("nearest L2"));
        assert!(text.contains("regrasp analytic, default, max-displacement"));
        let j = &json["ours_other_metrics"][0];
        assert_eq!(j["metric"], "MaxDisplacement");
        assert_eq!(j["nearest"][1]["metric"], "MaxDisplacement");
        assert!(j["nearest"][1]["rate"].as_f64().unwrap() >= 0.8);
        // the cross figure: the L2 solver's answers judged by the largest displacement
        assert!(json["ours"]["nearest"][1]["rate"].as_f64().is_some());
        assert!(matches!(
            run(&m, &IkEvalOptions { poses: 0, ..opts }),
            Err(EvalError::NoPoses)
        ));
    }
}
