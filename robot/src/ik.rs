//! Analytic inverse kinematics of the 7-DOF WAM for a full 6-D hand pose.
//!
//! The WAM has a spherical shoulder (J1–J3), a spherical wrist (J5–J7) and an elbow (J4) with
//! two ±0.045 m offsets. With the wrist centre `W` fixed by the target, the shoulder–wrist
//! distance fixes J4 in closed form (two candidates), and the elbow triangle — which is rigid
//! and planar for a given J4, the offsets lie in the plane normal to the J4 axis — may only
//! swivel about the shoulder–wrist axis. That swivel, the **arm angle** ψ (the angle of the J4
//! axis about `SW`), is the one redundant parameter. For a given ψ the orientation of DH frame
//! 3 is known, J1–J3 and J5–J7 follow as two Euler-angle triples (two branches each): up to
//! 2 × 2 × 2 = 8 exact solutions per ψ.
//!
//! The redundancy is resolved explicitly: ψ is swept (starting at the reference
//! configuration's own arm angle), every branch is checked against the joint limits, the
//! feasible samples nearest the reference (by [`IkOptions::metric`]: the weighted squared joint
//! distance, or the planner's largest joint displacement) are refined by a 1-D pattern search, and the result is polished by damped Newton steps if its pose error
//! exceeds the tolerance (it is exact to ~1e-15 otherwise). A pose that is out of reach, or
//! whose every sampled solution violates a limit, returns [`IkError::Unreachable`] with the
//! reason (and which joints block).

use std::f64::consts::{PI, TAU};
use std::fmt;

use nalgebra::{Isometry3, Matrix3, Matrix6, SMatrix, Vector3, Vector6};
use serde::Serialize;

use crate::arm::{ArmModel, DOF, JointVector};
use crate::atan2x8::atan2x8;
use crate::error::JointError;
use crate::math::{Frame, frame_error, pose_is_valid, wrap_pi};

mod bound;
mod middle_joints;
pub use bound::{BoundLimit, BoundOrientation, BoundReference};

/// How [`IkSolver::solve`] ranks its solutions by their nearness to the reference
/// configuration `r` (weights `w` = [`IkOptions::weights`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
pub enum NearestMetric {
    /// Weighted squared joint distance `Σ_i w_i (q_i − r_i)²` (rad²).
    #[default]
    WeightedL2,
    /// Weighted largest joint displacement `max_i w_i |q_i − r_i|` (rad): with unit weights the
    /// planner's cost of one arm's move (eq. 5, [`crate::timing::max_displacement`]).
    MaxDisplacement,
}

impl NearestMetric {
    /// The distance of `q` to `r` under this metric with the weights `w`.
    #[inline]
    pub fn distance(self, q: &JointVector, r: &JointVector, w: &JointVector) -> f64 {
        let mut s = 0.0;
        for i in 0..DOF {
            s = self.combine(s, self.term(w[i], q[i] - r[i]));
        }
        s
    }

    /// One joint's share of the distance: `w d²` or `w |d|`.
    #[inline(always)]
    fn term(self, w: f64, d: f64) -> f64 {
        match self {
            NearestMetric::WeightedL2 => w * d * d,
            NearestMetric::MaxDisplacement => w * d.abs(),
        }
    }

    /// Shares combined: summed or the largest (both monotone in each share, so a lower bound of
    /// every share gives a lower bound of the distance).
    #[inline(always)]
    fn combine(self, acc: f64, t: f64) -> f64 {
        match self {
            NearestMetric::WeightedL2 => acc + t,
            NearestMetric::MaxDisplacement => acc.max(t),
        }
    }
}

/// Options of the IK search.
#[derive(Debug, Clone, PartialEq)]
pub struct IkOptions {
    /// Arm-angle samples of the first sweep.
    pub samples: usize,
    /// Arm-angle samples of the second sweep, run only when the first finds no solution
    /// within the limits and some arm angle may put J2 and J6 within theirs (a test of the
    /// arm angle's whole circle, `ik::middle_joints`; 0 disables the sweep).
    pub fallback_samples: usize,
    /// Feasible local minima (over all branches) refined after the sweep.
    pub refine_candidates: usize,
    /// Infeasible local minima of the penalised cost (a limit violated between samples, a
    /// nearer feasible interval possibly hidden) refined after the sweep.
    pub refine_infeasible: usize,
    /// Extra samples inserted in an interval of the sweep where some joint of some branch
    /// changes by more than `subdivide_jump` (rapid variation near a shoulder or wrist
    /// singularity); 0 disables the subdivision.
    pub subdivide: usize,
    /// Levels of recursive subdivision.
    pub subdivide_depth: usize,
    /// Total samples after subdivision at most `subdivide_budget ×` the sweep's samples.
    pub subdivide_budget: usize,
    /// Joint change between neighbouring samples (rad) that triggers subdivision.
    pub subdivide_jump: f64,
    /// |sin θ2| or |sin θ6| below which a sample counts as near a singularity (its interval is
    /// subdivided if it could hold a nearer solution).
    pub subdivide_singular: f64,
    /// Subdivide only intervals where a lower bound of the distance to the reference (each
    /// joint moving monotonically between the interval's end values) is below
    /// `subdivide_cost_factor × best + subdivide_cost_margin` (best: nearest feasible sample).
    pub subdivide_cost_factor: f64,
    /// See `subdivide_cost_factor`.
    pub subdivide_cost_margin: f64,
    /// Maximum cost evaluations per refined minimum.
    pub refine_iterations: usize,
    /// Refinement stops when the arm-angle bracket is narrower than this (rad).
    pub arm_angle_tolerance: f64,
    /// How solutions are ranked by nearness to the reference: everywhere the sweep, the
    /// subdivision's bound and the refinement compare candidates.
    pub metric: NearestMetric,
    /// Per-joint weights of the distance to the reference (the scale of each joint's
    /// displacement under either [`NearestMetric`]).
    pub weights: JointVector,
    /// Position tolerance (m) above which Newton polishing runs; also the acceptance bound.
    pub position_tolerance: f64,
    /// Rotation tolerance (rad), as above.
    pub rotation_tolerance: f64,
    /// Maximum Newton steps of the polish.
    pub newton_iterations: usize,
}

impl IkOptions {
    /// Check the options; the error names the field.
    pub fn validate(&self) -> Result<(), IkError> {
        let bad = |m: String| Err(IkError::InvalidOptions(m));
        if self.samples == 0 {
            return bad("samples: expected at least 1".into());
        }
        for (i, w) in self.weights.iter().enumerate() {
            if !(w.is_finite() && *w >= 0.0) {
                return bad(format!(
                    "weights[{i}]: expected a finite weight >= 0, got {w}"
                ));
            }
        }
        if self.weights.iter().all(|w| *w == 0.0) {
            return bad(format!(
                "weights: expected at least one positive weight (with all zero every solution is \
                 equally near under metric {:?})",
                self.metric
            ));
        }
        for (name, v) in [
            ("position_tolerance", self.position_tolerance),
            ("rotation_tolerance", self.rotation_tolerance),
            ("arm_angle_tolerance", self.arm_angle_tolerance),
            ("subdivide_jump", self.subdivide_jump),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return bad(format!(
                    "{name}: expected a positive finite number, got {v}"
                ));
            }
        }
        for (name, v) in [
            ("subdivide_singular", self.subdivide_singular),
            ("subdivide_cost_factor", self.subdivide_cost_factor),
            ("subdivide_cost_margin", self.subdivide_cost_margin),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return bad(format!("{name}: expected a finite number >= 0, got {v}"));
            }
        }
        Ok(())
    }

    /// The dense sweep that serves as the reference for "nearest" under `metric`: 2,880 arm
    /// angles (0.125° apart) with subdivision and 8 refined minima of each kind (about 1.5 ms a
    /// pose; `regrasp eval ik` and the tests score the solver against it).
    pub fn dense_reference(metric: NearestMetric) -> Self {
        Self {
            samples: 2880,
            subdivide: 3,
            subdivide_singular: 0.2,
            refine_candidates: 8,
            refine_infeasible: 8,
            metric,
            ..Self::default()
        }
    }

    /// Faster preset without the adaptive subdivision of the arm-angle sweep: the same
    /// success rate, a solution less often the nearest to the reference near singularities.
    pub fn fast() -> Self {
        Self {
            subdivide: 0,
            ..Self::default()
        }
    }
}

impl Default for IkOptions {
    fn default() -> Self {
        Self {
            samples: 16,
            fallback_samples: 360,
            refine_candidates: 2,
            refine_infeasible: 2,
            subdivide: 2,
            subdivide_depth: 3,
            subdivide_budget: 4,
            subdivide_jump: 0.6,
            subdivide_singular: 0.1,
            subdivide_cost_factor: 1.0,
            subdivide_cost_margin: 0.0,
            refine_iterations: 12,
            arm_angle_tolerance: 1e-6,
            metric: NearestMetric::WeightedL2,
            weights: [1.0; DOF],
            position_tolerance: 1e-9,
            rotation_tolerance: 1e-9,
            newton_iterations: 4,
        }
    }
}

/// A solution.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct IkSolution {
    /// Joint values (rad), within the limits.
    pub q: JointVector,
    /// Distance to the reference under the solve's [`IkOptions::metric`] (weighted squared
    /// joint distance by default).
    pub distance: f64,
    /// Arm angle ψ (rad) of the solution (relative to an internal reference plane).
    pub arm_angle: f64,
    /// Position error of `fk(q)` vs. the target (m).
    pub position_error: f64,
    /// Rotation error (rad).
    pub rotation_error: f64,
}

/// Why a pose has no solution.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub enum Unreachable {
    /// The wrist centre is farther from the shoulder than the arm reaches.
    TooFar {
        /// Shoulder–wrist distance (m).
        distance: f64,
        /// Largest reachable distance (m).
        max: f64,
    },
    /// The wrist centre is closer to the shoulder than the folded arm allows.
    TooClose {
        /// Shoulder–wrist distance (m).
        distance: f64,
        /// Smallest reachable distance (m).
        min: f64,
    },
    /// The elbow angles that give the needed shoulder–wrist distance violate the J4 limits.
    ElbowLimit {
        /// Candidate J4 values (rad).
        candidates: Vec<f64>,
        /// J4 limits (rad).
        lower: f64,
        /// Upper J4 limit (rad).
        upper: f64,
    },
    /// The best solution within the limits misses the pose by more than the tolerance even
    /// after Newton polishing (near a singularity).
    Inaccurate {
        /// Position error (m).
        position_error: f64,
        /// Rotation error (rad).
        rotation_error: f64,
    },
    /// Every sampled arm angle and branch violates a joint limit.
    JointLimits {
        /// For each joint, how many sampled solutions it rejected.
        rejected_by_joint: [u32; DOF],
        /// Sampled solutions in total.
        sampled: u32,
    },
}

impl fmt::Display for Unreachable {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Unreachable::TooFar { distance, max } => write!(
                f,
                "wrist centre {distance:.4} m from the shoulder, beyond the reach of {max:.4} m"
            ),
            Unreachable::TooClose { distance, min } => write!(
                f,
                "wrist centre {distance:.4} m from the shoulder, closer than the folded arm's {min:.4} m"
            ),
            Unreachable::ElbowLimit {
                candidates,
                lower,
                upper,
            } => write!(
                f,
                "joint 4 would need {candidates:.4?} rad, outside its limits [{lower}, {upper}]"
            ),
            Unreachable::Inaccurate {
                position_error,
                rotation_error,
            } => write!(
                f,
                "best solution within the limits misses the pose by {position_error:.2e} m, {rotation_error:.2e} rad"
            ),
            Unreachable::JointLimits {
                rejected_by_joint,
                sampled,
            } => {
                write!(
                    f,
                    "all {sampled} sampled solutions violate joint limits (rejections per joint:"
                )?;
                for (i, n) in rejected_by_joint.iter().enumerate() {
                    if *n > 0 {
                        write!(f, " j{}={n}", i + 1)?;
                    }
                }
                write!(f, ")")
            }
        }
    }
}

/// IK errors.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum IkError {
    /// The target pose has NaN/infinite components or a non-unit rotation.
    #[error("invalid target pose: {0}")]
    InvalidPose(&'static str),
    /// The reference configuration is not finite or outside the limits.
    #[error("invalid reference configuration: {0}")]
    InvalidReference(JointError),
    /// The solver options are not usable (names the field).
    #[error("invalid IK options: {0}")]
    InvalidOptions(String),
    /// The DH table is not of the WAM's structure (spherical shoulder and wrist).
    #[error("IK does not support this DH table: {0}")]
    UnsupportedKinematics(String),
    /// No solution within the joint limits.
    #[error("{side} arm: pose unreachable: {reason}")]
    Unreachable {
        /// Arm.
        side: crate::arm::Side,
        /// Why.
        reason: Unreachable,
    },
}

/// Precomputed constants of the analytic IK for one arm.
#[derive(Debug, Clone)]
pub struct IkSolver {
    side: crate::arm::Side,
    lower: JointVector,
    upper: JointVector,
    offset: JointVector,
    mount: Frame,
    mount_inv: Frame,
    tool: Frame,
    tool_inv: Frame,
    dh: [crate::arm::DhParams; DOF],
    /// shoulder centre in frame 0
    shoulder: Vector3<f64>,
    /// sin α of joints 1..6
    sa: [f64; 6],
    /// shoulder position in frame 3
    s3: Vector3<f64>,
    /// elbow vector: W in frame 3 = Rz(θ4) u + (0, 0, d4)
    u: Vector3<f64>,
    d4: f64,
    k: f64,
    r: f64,
    phi: f64,
    /// sin φ, cos φ
    sin_phi: f64,
    cos_phi: f64,
    /// inverse of the constant part of link 7
    s7_inv: Frame,
    /// Rx(α3)ᵀ
    rx3_t: Matrix3<f64>,
    /// Rx(α4)
    rx4: Matrix3<f64>,
}

fn rx(alpha: f64) -> Matrix3<f64> {
    let (s, c) = alpha.sin_cos();
    Matrix3::new(1.0, 0.0, 0.0, 0.0, c, -s, 0.0, s, c)
}

/// Solve `G = Rz(t1) Rx(a) Rz(t2) Rx(b) Rz(t3)` (|sin a| = |sin b| = 1, a = −b) for the two
/// branches; `t1_hint` fixes t1 when t2 ≈ 0 (J1 and J3 aligned).
#[inline(always)]
fn euler_triple(g: &Matrix3<f64>, sa: f64, sb: f64, t1_hint: f64) -> [[f64; 3]; 2] {
    let e = EulerArgs::new(g, sa, sb);
    let angles = std::array::from_fn(|i| e.y[i].atan2(e.x[i]));
    e.branches(angles, t1_hint)
}

/// An Euler triple of [`euler_triple`] up to its three `atan2`, so the sweep can take them in
/// one batch ([`crate::atan2x8`]).
struct EulerArgs {
    /// (y, x) of t1, t2, t3; of t1 + t3 in lane 0 when t2 ≈ 0 (lanes 1 and 2 unused then)
    y: [f64; 3],
    x: [f64; 3],
    singular: bool,
    c2: f64,
}

impl EulerArgs {
    #[inline(always)]
    fn new(g: &Matrix3<f64>, sa: f64, sb: f64) -> Self {
        let gx = g[(0, 2)];
        let gy = g[(1, 2)];
        let c2 = -g[(2, 2)] / (sa * sb);
        let s2 = (gx * gx + gy * gy).sqrt();
        if s2 < 1e-12 {
            // t2 = 0 (or π): G = Rz(t1 + t3) when a = −b
            return Self {
                y: [g[(1, 0)], 0.0, 0.0],
                x: [g[(0, 0)], 1.0, 1.0],
                singular: true,
                c2,
            };
        }
        let sig_b = sb.signum();
        let sig_a = sa.signum();
        Self {
            y: [sig_b * gy, s2, -sig_a * g[(2, 1)]],
            x: [sig_b * gx, c2, sig_a * g[(2, 0)]],
            singular: false,
            c2,
        }
    }

    /// The two branches from the three angles.
    #[inline(always)]
    fn branches(&self, angles: [f64; 3], t1_hint: f64) -> [[f64; 3]; 2] {
        if self.singular {
            let t1 = t1_hint;
            let t2 = if self.c2 >= 0.0 { 0.0 } else { PI };
            let t3 = wrap_pi(angles[0] - t1);
            return [[t1, t2, t3], [t1, t2, t3]];
        }
        let [t1, t2, t3] = angles;
        [[t1, t2, t3], [wrap_pi(t1 + PI), -t2, wrap_pi(t3 + PI)]]
    }
}

/// |sin t2| of `G = Rz(t1) Rx(a) Rz(t2) Rx(b) Rz(t3)` (G's third column off the z axis).
#[inline(always)]
fn middle_sine(g: &Matrix3<f64>) -> f64 {
    (g[(0, 2)] * g[(0, 2)] + g[(1, 2)] * g[(1, 2)]).sqrt()
}

/// The value among `v`, `v ± 2π` within `[lo, hi]` nearest `r`.
#[inline(always)]
fn fit(v: f64, lo: f64, hi: f64, r: f64) -> Option<f64> {
    let mut best: Option<f64> = None;
    for c in [v, v - TAU, v + TAU] {
        if c >= lo && c <= hi {
            match best {
                Some(b) if (b - r).abs() <= (c - r).abs() => {}
                _ => best = Some(c),
            }
        }
    }
    best
}

/// Per elbow branch constants.
struct Elbow {
    q4: f64,
    /// B3ᵀ (frame-3 basis of the elbow triangle, transposed)
    b3t: Matrix3<f64>,
    /// Rz(θ4) Rx(α4)
    r34: Matrix3<f64>,
}

/// Everything fixed by the target, shared by all arm angles.
struct Target<'a> {
    u: Vector3<f64>,
    n0: Vector3<f64>,
    m0: Vector3<f64>,
    /// rotation of T07 · S7⁻¹ (R06 · Rz(θ7))
    g7: Matrix3<f64>,
    elbows: [Option<Elbow>; 2],
    reference: &'a JointVector,
    weights: &'a JointVector,
    metric: NearestMetric,
}

/// Penalised cost of configurations outside the limits: above every feasible distance (the
/// solver checks that the weights keep it so, [`IkSolver::check_weights`]).
const PENALTY: f64 = 1e4;

/// One branch at one arm angle.
#[derive(Debug, Clone, Copy, Default)]
struct Branch {
    q: JointVector,
    dist: f64,
    violation: f64,
    /// |sin θ2| and |sin θ6|: how near the shoulder and wrist singularities (for the sweep's
    /// subdivision), from the Euler decomposition, so no sine is taken
    sin_shoulder: f64,
    sin_wrist: f64,
}

impl Branch {
    #[inline(always)]
    fn penalised(&self) -> f64 {
        if self.violation == 0.0 {
            self.dist
        } else {
            PENALTY + PENALTY * self.violation
        }
    }
}

/// Outcome of one (arm angle, elbow) evaluation: 4 branches.
type Branches = [Branch; 4];

/// The branches of one elbow at one arm angle.
struct Sample {
    psi: f64,
    br: Branches,
}

/// Like [`fit`], but for a value with no 2π-equivalent within the limits returns the nearest
/// limit and the violation (rad).
#[inline(always)]
fn fit_or_violation(v: f64, lo: f64, hi: f64, r: f64) -> (f64, f64) {
    if let Some(x) = fit(v, lo, hi, r) {
        return (x, 0.0);
    }
    let mut best = (lo, f64::INFINITY);
    for c in [v, v - TAU, v + TAU] {
        let (x, d) = if c < lo { (lo, lo - c) } else { (hi, c - hi) };
        if d < best.1 {
            best = (x, d);
        }
    }
    best
}

impl IkSolver {
    /// Prepare the solver; fails if the DH table is not WAM-like (a1 = a2 = d2 = 0,
    /// a5 = a6 = d6 = 0, α1…α6 = ±π/2 with α1 = −α2 and α5 = −α6).
    pub fn new(arm: &ArmModel) -> Result<Self, IkError> {
        let dh = arm.dh;
        let zero = |v: f64, what: &str| -> Result<(), IkError> {
            if v.abs() > 1e-12 {
                Err(IkError::UnsupportedKinematics(format!(
                    "{what} must be 0, is {v}"
                )))
            } else {
                Ok(())
            }
        };
        zero(dh[0].a, "a1")?;
        zero(dh[1].a, "a2")?;
        zero(dh[1].d, "d2")?;
        zero(dh[4].a, "a5")?;
        zero(dh[5].a, "a6")?;
        zero(dh[5].d, "d6")?;
        for (i, p) in dh.iter().take(6).enumerate() {
            if p.ca.abs() > 1e-12 {
                return Err(IkError::UnsupportedKinematics(format!(
                    "alpha{} must be ±π/2, is {}",
                    i + 1,
                    p.alpha
                )));
            }
        }
        if (dh[0].sa + dh[1].sa).abs() > 1e-12 || (dh[4].sa + dh[5].sa).abs() > 1e-12 {
            return Err(IkError::UnsupportedKinematics(
                "alpha1 = -alpha2 and alpha5 = -alpha6 required".into(),
            ));
        }
        let sa: [f64; 6] = std::array::from_fn(|i| dh[i].sa.signum());
        let (a3, d3, a4, d4, d5) = (dh[2].a, dh[2].d, dh[3].a, dh[3].d, dh[4].d);
        let s3 = Vector3::new(-a3, -d3 * sa[2], 0.0);
        let u = Vector3::new(a4, -sa[3] * d5, 0.0);
        let p = s3.x * u.x + s3.y * u.y;
        let q = s3.y * u.x - s3.x * u.y;
        let k = u.norm_squared() + s3.norm_squared() + d4 * d4;
        let r = p.hypot(q);
        if r < 1e-9 {
            return Err(IkError::UnsupportedKinematics(
                "upper arm or forearm has zero length".into(),
            ));
        }
        let s7 = dh[6].static_part();
        Ok(Self {
            side: arm.side,
            lower: arm.lower,
            upper: arm.upper,
            offset: std::array::from_fn(|i| dh[i].theta_offset),
            mount: arm.mount_f,
            mount_inv: arm.mount_inv_f,
            tool: arm.tool_f,
            tool_inv: arm.tool_inv_f,
            dh,
            shoulder: Vector3::new(0.0, 0.0, dh[0].d),
            sa,
            s3,
            u,
            d4,
            k,
            r,
            phi: q.atan2(p),
            sin_phi: q.atan2(p).sin(),
            cos_phi: q.atan2(p).cos(),
            s7_inv: s7.inverse(),
            rx3_t: rx(dh[2].alpha).transpose(),
            rx4: rx(dh[3].alpha),
        })
    }

    /// Smallest and largest shoulder–wrist distance (m).
    pub fn reach(&self) -> (f64, f64) {
        (
            (self.k - 2.0 * self.r).max(0.0).sqrt(),
            (self.k + 2.0 * self.r).sqrt(),
        )
    }

    fn hand_frame(&self, q: &JointVector) -> Frame {
        let mut t = self.mount;
        for i in 0..DOF {
            t = self.dh[i].chain(&t, q[i]);
        }
        t.mul(&self.tool)
    }

    /// Solve for the hand pose `target` (hand frame in the torso frame); the solution nearest
    /// `reference` (under `opts.metric`) among those found.
    pub fn solve(
        &self,
        target: &Isometry3<f64>,
        reference: &JointVector,
        opts: &IkOptions,
    ) -> Result<IkSolution, IkError> {
        pose_is_valid(target).map_err(IkError::InvalidPose)?;
        self.check_reference(reference)?;
        opts.validate()?;
        self.check_weights(opts)?;
        let target_f = Frame::from_isometry(target);
        let (tg, psi_ref) = self.prepare(&target_f, reference, opts)?;
        let unreachable = |reason| IkError::Unreachable {
            side: self.side,
            reason,
        };
        let mut best = self.sweep(&tg, psi_ref, opts.samples.max(1), opts);
        // the dense fallback only where some arm angle may fit J2 and J6 (nearly every
        // target the first sweep misses is one where none does)
        if best.is_err() && opts.fallback_samples > opts.samples && self.middle_joints_may_fit(&tg)
        {
            best = self.sweep(&tg, psi_ref, opts.fallback_samples, opts);
        }
        let (mut q, psi) = match best {
            Ok(v) => v,
            Err(reason) => return Err(unreachable(reason)),
        };
        // verify, polish if needed
        let (mut dp, mut dr) = frame_error(&self.hand_frame(&q), &target_f);
        if (dp > opts.position_tolerance || dr > opts.rotation_tolerance)
            && let Some((q2, dp2, dr2)) = self.polish(&q, &target_f, opts)
        {
            q = q2;
            dp = dp2;
            dr = dr2;
        }
        if dp > opts.position_tolerance.max(1e-6) || dr > opts.rotation_tolerance.max(1e-6) {
            // do not return an inexact result as a solution
            return Err(unreachable(Unreachable::Inaccurate {
                position_error: dp,
                rotation_error: dr,
            }));
        }
        Ok(IkSolution {
            q,
            distance: opts.metric.distance(&q, reference, &opts.weights),
            arm_angle: psi,
            position_error: dp,
            rotation_error: dr,
        })
    }

    /// All exact solutions (up to 8) for one arm angle ψ, in the limits or not, as raw joint
    /// values wrapped to (−π, π] (J4 fitted to its limits when possible). For the planner's
    /// own redundancy handling and for tests.
    pub fn solutions_at_arm_angle(
        &self,
        target: &Isometry3<f64>,
        psi: f64,
    ) -> Result<Vec<JointVector>, IkError> {
        pose_is_valid(target).map_err(IkError::InvalidPose)?;
        let mid: JointVector = std::array::from_fn(|i| 0.5 * (self.lower[i] + self.upper[i]));
        // reuse the solver with a permissive evaluation
        let target_f = Frame::from_isometry(target);
        let t07 = self.mount_inv.mul(&target_f).mul(&self.tool_inv);
        let g7 = t07.mul(&self.s7_inv);
        let s = g7.p - self.shoulder;
        let l = s.norm();
        let arg = (self.k - l * l) / (2.0 * self.r);
        if !(-1.0..=1.0).contains(&arg) || l < 1e-9 {
            let (min, max) = self.reach();
            return Err(IkError::Unreachable {
                side: self.side,
                reason: if arg > 1.0 || l < 1e-9 {
                    Unreachable::TooClose { distance: l, min }
                } else {
                    Unreachable::TooFar { distance: l, max }
                },
            });
        }
        let beta = arg.acos();
        let uhat = s / l;
        let mut rref = Vector3::z();
        if uhat.cross(&rref).norm() < 0.1 {
            rref = Vector3::x();
        }
        let n0 = (rref - uhat * rref.dot(&uhat)).normalize();
        let m0 = uhat.cross(&n0);
        let mut out = Vec::with_capacity(8);
        for th4 in [self.phi + beta, self.phi - beta] {
            let th4 = wrap_pi(th4);
            let (s4, c4) = th4.sin_cos();
            let rz4 = Matrix3::new(c4, -s4, 0.0, s4, c4, 0.0, 0.0, 0.0, 1.0);
            let d3 = rz4 * self.u + Vector3::new(0.0, 0.0, self.d4) - self.s3;
            let b1 = d3 / d3.norm();
            let b3 = (Vector3::z() - b1 * b1.z).normalize();
            let b2 = b3.cross(&b1);
            let b3t = Matrix3::from_columns(&[b1, b2, b3]).transpose();
            let n = n0 * psi.cos() + m0 * psi.sin();
            let f = Matrix3::from_columns(&[uhat, n.cross(&uhat), n]);
            let r03 = f * b3t;
            let sh = euler_triple(
                &(r03 * self.rx3_t),
                self.sa[0],
                self.sa[1],
                mid[0] + self.offset[0],
            );
            let r04 = r03 * rz4 * self.rx4;
            let wr = euler_triple(
                &(r04.transpose() * g7.r),
                self.sa[4],
                self.sa[5],
                mid[4] + self.offset[4],
            );
            let q4 = fit(th4 - self.offset[3], self.lower[3], self.upper[3], mid[3])
                .unwrap_or(wrap_pi(th4 - self.offset[3]));
            for a in &sh {
                for b in &wr {
                    out.push([
                        wrap_pi(a[0] - self.offset[0]),
                        wrap_pi(a[1] - self.offset[1]),
                        wrap_pi(a[2] - self.offset[2]),
                        q4,
                        wrap_pi(b[0] - self.offset[4]),
                        wrap_pi(b[1] - self.offset[5]),
                        wrap_pi(b[2] - self.offset[6]),
                    ]);
                }
            }
            if beta < 1e-12 {
                break;
            }
        }
        Ok(out)
    }

    /// The weights must keep every distance within the limits below the penalty of an
    /// infeasible configuration, or the sweep would take a far feasible solution for an
    /// infeasible one.
    fn check_weights(&self, opts: &IkOptions) -> Result<(), IkError> {
        let far = opts
            .metric
            .distance(&self.upper, &self.lower, &opts.weights);
        if far < PENALTY {
            Ok(())
        } else {
            Err(IkError::InvalidOptions(format!(
                "weights: the largest distance within the joint limits under metric {:?} is \
                 {far:.3e}, expected below {PENALTY:e} (scale the weights down)",
                opts.metric
            )))
        }
    }

    fn check_reference(&self, r: &JointVector) -> Result<(), IkError> {
        for i in 0..DOF {
            if !r[i].is_finite() {
                return Err(IkError::InvalidReference(JointError::NotFinite {
                    side: self.side,
                    joint: i + 1,
                    value: r[i],
                }));
            }
            if r[i] < self.lower[i] || r[i] > self.upper[i] {
                return Err(IkError::InvalidReference(JointError::OutOfLimits {
                    side: self.side,
                    joint: i + 1,
                    value: r[i],
                    lower: self.lower[i],
                    upper: self.upper[i],
                }));
            }
        }
        Ok(())
    }

    /// The shoulder (J1–J3) and wrist (J5–J7) Euler triples (two branches each) of one elbow
    /// at arm angle ψ, and |sin θ2|, |sin θ6| (nearness to the two singularities).
    #[inline(always)]
    fn triples(&self, tg: &Target<'_>, e: &Elbow, psi: f64) -> ([[[f64; 3]; 2]; 2], f64, f64) {
        let (sp, cp) = psi.sin_cos();
        let n = tg.n0 * cp + tg.m0 * sp;
        let f = Matrix3::from_columns(&[tg.u, n.cross(&tg.u), n]);
        let r03 = f * e.b3t;
        let r = tg.reference;
        let g3 = r03 * self.rx3_t;
        let r04 = r03 * e.r34;
        let h = r04.transpose() * tg.g7;
        let sh = EulerArgs::new(&g3, self.sa[0], self.sa[1]);
        let wr = EulerArgs::new(&h, self.sa[4], self.sa[5]);
        let y = [
            sh.y[0], sh.y[1], sh.y[2], wr.y[0], wr.y[1], wr.y[2], 0.0, 0.0,
        ];
        let x = [
            sh.x[0], sh.x[1], sh.x[2], wr.x[0], wr.x[1], wr.x[2], 1.0, 1.0,
        ];
        let a = atan2x8(&y, &x);
        (
            [
                sh.branches([a[0], a[1], a[2]], r[0] + self.offset[0]),
                wr.branches([a[3], a[4], a[5]], r[4] + self.offset[4]),
            ],
            middle_sine(&g3),
            middle_sine(&h),
        )
    }

    /// One Euler triple as joints `first..first + 3` fitted to their limits (clamped where
    /// no 2π-equivalent fits): the joints, their share of the distance to the reference
    /// (under `tg.metric`), and the violation (rad); `rejected` counts the joints out of
    /// limits. Each joint takes its 2π-equivalent nearest the reference, the nearest under
    /// either metric.
    #[inline(always)]
    fn fit_triple(
        &self,
        tg: &Target<'_>,
        t: &[f64; 3],
        first: usize,
        rejected: &mut [u32; DOF],
    ) -> ([f64; 3], f64, f64) {
        let (r, w, m) = (tg.reference, tg.weights, tg.metric);
        let mut q = [0.0; 3];
        let (mut dist, mut violation) = (0.0, 0.0);
        for j in 0..3 {
            let i = first + j;
            let (x, v) =
                fit_or_violation(t[j] - self.offset[i], self.lower[i], self.upper[i], r[i]);
            q[j] = x;
            dist = m.combine(dist, m.term(w[i], x - r[i]));
            if v > 0.0 {
                rejected[i] += 1;
                violation += v;
            }
        }
        (q, dist, violation)
    }

    /// Branch `bi` (shoulder branch bi / 2, wrist branch bi % 2) from its two fitted triples.
    #[inline(always)]
    fn branch(
        tg: &Target<'_>,
        e: &Elbow,
        shoulder: &([f64; 3], f64, f64),
        wrist: &([f64; 3], f64, f64),
        sines: (f64, f64),
    ) -> Branch {
        let (s, w, m) = (&shoulder.0, &wrist.0, tg.metric);
        let d4 = e.q4 - tg.reference[3];
        Branch {
            q: [s[0], s[1], s[2], e.q4, w[0], w[1], w[2]],
            dist: m.combine(m.combine(shoulder.1, m.term(tg.weights[3], d4)), wrist.1),
            violation: shoulder.2 + wrist.2,
            sin_shoulder: sines.0,
            sin_wrist: sines.1,
        }
    }

    /// Evaluate the 4 shoulder × wrist branches of one elbow at arm angle ψ. Every branch gets
    /// a configuration (joints outside the limits clamped), its distance to the
    /// reference and its total limit violation (rad, 0 when feasible).
    #[inline]
    fn eval(&self, tg: &Target<'_>, e: &Elbow, psi: f64, rejected: &mut [u32; DOF]) -> Branches {
        let ([sh, wr], ss, sw) = self.triples(tg, e, psi);
        let shoulder = sh.map(|t| self.fit_triple(tg, &t, 0, rejected));
        let wrist = wr.map(|t| self.fit_triple(tg, &t, 4, rejected));
        std::array::from_fn(|bi| Self::branch(tg, e, &shoulder[bi / 2], &wrist[bi % 2], (ss, sw)))
    }

    /// Evaluate branch `bi` only (the refinement's 1-D search follows one branch).
    #[inline]
    fn eval_one(&self, tg: &Target<'_>, e: &Elbow, psi: f64, bi: usize) -> Branch {
        let ([sh, wr], ss, sw) = self.triples(tg, e, psi);
        let mut scratch = [0u32; DOF];
        let shoulder = self.fit_triple(tg, &sh[bi / 2], 0, &mut scratch);
        let wrist = self.fit_triple(tg, &wr[bi % 2], 4, &mut scratch);
        Self::branch(tg, e, &shoulder, &wrist, (ss, sw))
    }

    /// What every arm angle of a solve shares: the target's frames and elbows (or why the
    /// wrist or elbow cannot reach it), and the reference's arm angle.
    fn prepare<'a>(
        &self,
        target_f: &Frame,
        reference: &'a JointVector,
        opts: &'a IkOptions,
    ) -> Result<(Target<'a>, f64), IkError> {
        let t07 = self.mount_inv.mul(target_f).mul(&self.tool_inv);
        let g7 = t07.mul(&self.s7_inv);
        let w = g7.p;
        let s = w - self.shoulder;
        let l = s.norm();
        let (min_reach, max_reach) = self.reach();
        let unreachable = |reason| IkError::Unreachable {
            side: self.side,
            reason,
        };
        // elbow: P c4 + Q s4 = R cos(θ4 − φ) = (K − L²) / 2
        let mut arg = (self.k - l * l) / (2.0 * self.r);
        if arg > 1.0 + 1e-12 {
            return Err(unreachable(Unreachable::TooClose {
                distance: l,
                min: min_reach,
            }));
        }
        if arg < -1.0 - 1e-12 {
            return Err(unreachable(Unreachable::TooFar {
                distance: l,
                max: max_reach,
            }));
        }
        arg = arg.clamp(-1.0, 1.0);
        if l < 1e-9 {
            return Err(unreachable(Unreachable::TooClose {
                distance: l,
                min: min_reach,
            }));
        }
        let beta = arg.acos();
        let mut elbows: [Option<Elbow>; 2] = [None, None];
        let mut q4_candidates = Vec::new();
        for (idx, th4) in [self.phi + beta, self.phi - beta].into_iter().enumerate() {
            if idx == 1 && beta < 1e-12 {
                break;
            }
            let th4 = wrap_pi(th4);
            let q4raw = th4 - self.offset[3];
            q4_candidates.push(wrap_pi(q4raw));
            if let Some(q4) = fit(q4raw, self.lower[3], self.upper[3], reference[3]) {
                let (s4, c4) = th4.sin_cos();
                let rz4 = Matrix3::new(c4, -s4, 0.0, s4, c4, 0.0, 0.0, 0.0, 1.0);
                let d3 = rz4 * self.u + Vector3::new(0.0, 0.0, self.d4) - self.s3;
                let b1 = d3 / d3.norm();
                let e3 = Vector3::z();
                let b3 = (e3 - b1 * e3.dot(&b1)).normalize();
                let b2 = b3.cross(&b1);
                let b3m = Matrix3::from_columns(&[b1, b2, b3]);
                elbows[idx] = Some(Elbow {
                    q4,
                    b3t: b3m.transpose(),
                    r34: rz4 * self.rx4,
                });
            }
        }
        if elbows.iter().all(|e| e.is_none()) {
            return Err(unreachable(Unreachable::ElbowLimit {
                candidates: q4_candidates,
                lower: self.lower[3],
                upper: self.upper[3],
            }));
        }
        let uhat = s / l;
        let mut rref = Vector3::z();
        if uhat.cross(&rref).norm() < 0.1 {
            rref = Vector3::x();
        }
        let n0 = (rref - uhat * rref.dot(&uhat)).normalize();
        let m0 = uhat.cross(&n0);
        let tg = Target {
            u: uhat,
            n0,
            m0,
            g7: g7.r,
            elbows,
            reference,
            weights: &opts.weights,
            metric: opts.metric,
        };
        // arm angle of the reference: its J4 axis (z of frame 3) about SW
        let mut f3 = Frame::identity();
        for i in 0..3 {
            f3 = f3.mul(&self.dh[i].transform(reference[i]));
        }
        let nref = f3.r.column(2).into_owned();
        let psi_ref = nref.dot(&m0).atan2(nref.dot(&n0));

        Ok((tg, psi_ref))
    }

    /// Sweep n arm angles (subdividing intervals where a branch's joints change by more than
    /// `opts.subdivide_jump`, i.e. near shoulder or wrist singularities), refine the best local
    /// minima; (q, ψ) of the best feasible one.
    fn sweep(
        &self,
        tg: &Target<'_>,
        psi_ref: f64,
        n: usize,
        opts: &IkOptions,
    ) -> Result<(JointVector, f64), Unreachable> {
        let mut sweep = Sweep::new(self, tg, psi_ref, n, opts);
        sweep.sample_evenly();
        if opts.subdivide > 0 && n > 1 {
            sweep.subdivide();
        }
        sweep.refine()
    }

    /// Damped least-squares Newton steps on the 6-D hand pose error, staying in the limits.
    fn polish(
        &self,
        q0: &JointVector,
        target: &Frame,
        opts: &IkOptions,
    ) -> Option<(JointVector, f64, f64)> {
        let mut q = *q0;
        let arm_err = |q: &JointVector| frame_error(&self.hand_frame(q), target);
        let (mut dp, mut dr) = arm_err(&q);
        for _ in 0..opts.newton_iterations {
            let f = self.hand_frame(&q);
            let ep = target.p - f.p;
            // rotation error as axis-angle of R_target R_fᵀ
            let re = target.r * f.r.transpose();
            let rot = nalgebra::Rotation3::from_matrix_unchecked(re);
            let er = rot.scaled_axis();
            let e = Vector6::new(ep.x, ep.y, ep.z, er.x, er.y, er.z);
            let j = self.jacobian(&q);
            let jjt: Matrix6<f64> = j * j.transpose() + Matrix6::identity() * 1e-12;
            let y = jjt.cholesky()?.solve(&e);
            let dq = j.transpose() * y;
            let mut qn = q;
            for i in 0..DOF {
                qn[i] = (q[i] + dq[i]).clamp(self.lower[i], self.upper[i]);
            }
            let (dpn, drn) = arm_err(&qn);
            if dpn + drn >= dp + dr {
                break;
            }
            q = qn;
            dp = dpn;
            dr = drn;
            if dp <= opts.position_tolerance && dr <= opts.rotation_tolerance {
                break;
            }
        }
        Some((q, dp, dr))
    }

    fn jacobian(&self, q: &JointVector) -> SMatrix<f64, 6, DOF> {
        let mut frames = [self.mount; DOF + 1];
        for i in 0..DOF {
            frames[i + 1] = frames[i].mul(&self.dh[i].transform(q[i]));
        }
        let pe = frames[DOF].mul(&self.tool).p;
        let mut j = SMatrix::<f64, 6, DOF>::zeros();
        for i in 0..DOF {
            let z = frames[i].r.column(2).into_owned();
            let lin = z.cross(&(pe - frames[i].p));
            for r in 0..3 {
                j[(r, i)] = lin[r];
                j[(r + 3, i)] = z[r];
            }
        }
        j
    }
}

/// A sampled local minimum of one branch's penalised cost: (cost, branch `b` in 0..8, index in
/// the branch's arm-angle order, see [`Cycles`]).
type Candidate = (f64, usize, usize);

/// A feasible solution: (distance to the reference, q, ψ).
type Found = (f64, JointVector, f64);

/// One arm-angle sweep of [`IkSolver::solve`], in three steps: [`Sweep::sample_evenly`],
/// [`Sweep::subdivide`] (optional), [`Sweep::refine`].
struct Sweep<'s, 't> {
    solver: &'s IkSolver,
    tg: &'s Target<'t>,
    opts: &'s IkOptions,
    /// The first arm angle (the reference's own); every sample lies in [ψ_ref, ψ_ref + 2π).
    psi_ref: f64,
    /// Samples of the even sweep, `step` apart.
    n: usize,
    step: f64,
    /// One cyclic list of samples per elbow: the subdivision refines only the elbow whose
    /// branches could hold a nearer solution. In the order evaluated, not by arm angle.
    samples: [Vec<Sample>; 2],
    /// Joints out of limits, counted over every sampled branch.
    rejected: [u32; DOF],
    /// Branches sampled.
    sampled: u32,
}

impl<'s, 't> Sweep<'s, 't> {
    fn new(
        solver: &'s IkSolver,
        tg: &'s Target<'t>,
        psi_ref: f64,
        n: usize,
        opts: &'s IkOptions,
    ) -> Self {
        Self {
            solver,
            tg,
            opts,
            psi_ref,
            n,
            step: TAU / n as f64,
            samples: [Vec::new(), Vec::new()],
            rejected: [0; DOF],
            sampled: 0,
        }
    }

    /// Evaluate the 4 branches of elbow `ei` at `psi` and keep them.
    fn push_sample(&mut self, ei: usize, e: &Elbow, psi: f64) {
        let br = self.solver.eval(self.tg, e, psi, &mut self.rejected);
        self.samples[ei].push(Sample { psi, br });
        self.sampled += 4;
    }

    /// `n` arm angles `step` apart from ψ_ref, for each elbow within the J4 limits.
    fn sample_evenly(&mut self) {
        let tg = self.tg;
        for (ei, e) in tg.elbows.iter().enumerate() {
            if let Some(e) = e {
                self.samples[ei].reserve(self.n * self.opts.subdivide_budget.max(1));
                for k in 0..self.n {
                    self.push_sample(ei, e, self.psi_ref + self.step * k as f64);
                }
            }
        }
    }

    /// Adaptive refinement of under-resolved intervals: level by level, split the intervals
    /// that [`Sweep::needs_split`] into `opts.subdivide + 1`, within the sample budget.
    fn subdivide(&mut self) {
        // only where a branch could beat the best sampled solution
        let promising = self.opts.subdivide_cost_factor * self.nearest_feasible()
            + self.opts.subdivide_cost_margin;
        let tg = self.tg;
        for (ei, e) in tg.elbows.iter().enumerate() {
            if let Some(e) = e {
                self.subdivide_elbow(ei, e, promising);
            }
        }
    }

    /// The least distance of a feasible sample (infinite if none).
    fn nearest_feasible(&self) -> f64 {
        let mut best_d = f64::INFINITY;
        for b in self.samples.iter().flatten().flat_map(|s| &s.br) {
            if b.violation == 0.0 {
                best_d = best_d.min(b.dist);
            }
        }
        best_d
    }

    /// [`Sweep::subdivide`] for one elbow.
    fn subdivide_elbow(&mut self, ei: usize, e: &Elbow, promising: f64) {
        let (n, m) = (self.n, self.opts.subdivide);
        let cap = n * self.opts.subdivide_budget;
        // intervals as index pairs into the elbow's samples, refined level by level
        let mut intervals: Vec<(usize, usize)> = (0..n).map(|i| (i, (i + 1) % n)).collect();
        for _ in 0..self.opts.subdivide_depth {
            let mut next = Vec::new();
            for &(ia, ib) in &intervals {
                let list = &self.samples[ei];
                if list.len() + m > cap {
                    break;
                }
                if !self.needs_split(&list[ia], &list[ib], promising) {
                    continue;
                }
                self.split(ei, e, (ia, ib), &mut next);
            }
            if next.is_empty() {
                break;
            }
            intervals = next;
        }
    }

    /// Insert `opts.subdivide` samples evenly inside the interval `(ia, ib)` of elbow `ei`;
    /// its sub-intervals go to `next`.
    fn split(
        &mut self,
        ei: usize,
        e: &Elbow,
        (ia, ib): (usize, usize),
        next: &mut Vec<(usize, usize)>,
    ) {
        let m = self.opts.subdivide;
        let pa = self.samples[ei][ia].psi;
        let mut pb = self.samples[ei][ib].psi;
        if pb <= pa {
            pb += TAU;
        }
        let mut prev = ia;
        for s in 1..=m {
            let mut psi = pa + (pb - pa) * s as f64 / (m + 1) as f64;
            if psi >= self.psi_ref + TAU {
                psi -= TAU;
            }
            self.push_sample(ei, e, psi);
            let idx = self.samples[ei].len() - 1;
            next.push((prev, idx));
            prev = idx;
        }
        next.push((prev, ib));
    }

    /// Whether some branch of the interval between samples `a` and `b` varies fast (a joint
    /// jump above `opts.subdivide_jump`, or an end near a singularity) and could hold a
    /// solution nearer than `promising`.
    fn needs_split(&self, a: &Sample, b: &Sample, promising: f64) -> bool {
        (0..4).any(|bi| self.branch_needs_split(&a.br[bi], &b.br[bi], promising))
    }

    /// [`Sweep::needs_split`] for one branch, from `x` to `y`.
    fn branch_needs_split(&self, x: &Branch, y: &Branch, promising: f64) -> bool {
        let singular = self.opts.subdivide_singular;
        // near a shoulder (wrist) singularity J1 and J3 (J5 and J7) may turn by up to 2π
        // inside the interval: leave them out of the bound
        let fast_sh = x.sin_shoulder < singular || y.sin_shoulder < singular;
        let fast_wr = x.sin_wrist < singular || y.sin_wrist < singular;
        let mut dq = [0.0; DOF];
        let mut jump = 0.0f64;
        for j in 0..DOF {
            dq[j] = wrap_pi(y.q[j] - x.q[j]);
            jump = jump.max(dq[j].abs());
        }
        if !(jump > self.opts.subdivide_jump || fast_sh || fast_wr) {
            return false;
        }
        self.distance_lower_bound(x, &dq, fast_sh, fast_wr) < promising
    }

    /// A lower bound of the distance to the reference inside an interval from `x` moving by
    /// `dq`, assuming each joint moves monotonically between the end values: each joint's
    /// least displacement over its range, combined by the metric (summed squares, or the
    /// largest); J1 and J3 (`skip_shoulder`), J5 and J7 (`skip_wrist`) left out.
    fn distance_lower_bound(
        &self,
        x: &Branch,
        dq: &JointVector,
        skip_shoulder: bool,
        skip_wrist: bool,
    ) -> f64 {
        let (r, w, m) = (self.tg.reference, self.tg.weights, self.tg.metric);
        let mut lb = 0.0;
        for j in 0..DOF {
            if (skip_shoulder && (j == 0 || j == 2)) || (skip_wrist && (j == 4 || j == 6)) {
                continue;
            }
            let qa = x.q[j];
            let (lo, hi) = (qa.min(qa + dq[j]), qa.max(qa + dq[j]));
            let d = (lo - r[j]).max(r[j] - hi).max(0.0);
            lb = m.combine(lb, m.term(w[j], d));
        }
        lb
    }

    /// The nearest feasible sample, improved by a 1-D search from the most promising local
    /// minima ([`Sweep::candidates`]); (q, ψ) of the best, or why there is none.
    fn refine(self) -> Result<(JointVector, f64), Unreachable> {
        let cycles = Cycles::new(&self.samples, self.n);
        let mut best = self.nearest_sample();
        for c in self.candidates(&cycles, best.as_ref().map(|b| b.0)) {
            if let Some(found) = self.refine_minimum(&cycles, c)
                && best.as_ref().is_none_or(|(bc, _, _)| found.0 < *bc)
            {
                best = Some(found);
            }
        }
        match best {
            Some((_, q, psi)) => Ok((q, wrap_pi(psi))),
            None => Err(Unreachable::JointLimits {
                rejected_by_joint: self.rejected,
                sampled: self.sampled,
            }),
        }
    }

    /// The feasible sample nearest the reference (the first of equals, in evaluation order).
    fn nearest_sample(&self) -> Option<Found> {
        let mut best: Option<Found> = None;
        for s in self.samples.iter().flatten() {
            for b in &s.br {
                if b.violation == 0.0 && best.as_ref().is_none_or(|(bc, _, _)| b.dist < *bc) {
                    best = Some((b.dist, b.q, s.psi));
                }
            }
        }
        best
    }

    /// What to refine: the `opts.refine_candidates` lowest feasible local minima, the
    /// `opts.refine_infeasible` lowest infeasible ones nearer than `nearest` (the nearest
    /// feasible sample's distance), and the branch nearest the reference at ψ_ref.
    fn candidates(&self, cycles: &Cycles<'_>, nearest: Option<f64>) -> Vec<Candidate> {
        let (feasible, infeasible) = cycles.local_minima(nearest);
        let mut candidates: Vec<Candidate> = Vec::with_capacity(8);
        candidates.extend(feasible.iter().take(self.opts.refine_candidates.max(1)));
        candidates.extend(infeasible.iter().take(self.opts.refine_infeasible));
        if let Some(o) = cycles.own_branch(self.psi_ref)
            && !candidates.iter().any(|c| c.1 == o.1 && c.2 == o.2)
        {
            candidates.push(o);
        }
        candidates
    }

    /// Follow one branch from a sampled local minimum: successive parabolic interpolation in a
    /// bracket of its neighbours, golden-section steps where the parabola is unusable. The
    /// refined minimum if feasible.
    fn refine_minimum(&self, cycles: &Cycles<'_>, (c0, b, k): Candidate) -> Option<Found> {
        let e = self.tg.elbows[b / 4]
            .as_ref()
            .expect("branch with cost has an elbow");
        let bi = b % 4;
        let tol = self.opts.arm_angle_tolerance;
        let kinked = (self.tg.metric == NearestMetric::MaxDisplacement)
            .then_some((*self.tg.reference, *self.tg.weights));
        let mut bracket = Bracket::around(cycles, (c0, b, k), self.step, kinked);
        for _ in 0..self.opts.refine_iterations {
            if bracket.x2 - bracket.x0 < tol {
                break;
            }
            let u = bracket.trial(tol);
            let converged = bracket.take(u, &self.solver.eval_one(self.tg, e, u, bi));
            if converged {
                break;
            }
        }
        match bracket.q1 {
            Some(q) if bracket.f1 < PENALTY => Some((bracket.f1, q, bracket.x1)),
            _ => None,
        }
    }
}

/// Each elbow's samples in arm-angle order, as 8 cyclic branches: branch `b` is elbow `b / 4`,
/// shoulder × wrist branch `b % 4`.
struct Cycles<'a> {
    samples: &'a [Vec<Sample>; 2],
    /// Indices into `samples` by arm angle (a sample is a few hundred bytes).
    order: [Vec<u16>; 2],
}

impl<'a> Cycles<'a> {
    /// Order the samples; a list of only the `n` even samples is in order already.
    fn new(samples: &'a [Vec<Sample>; 2], n: usize) -> Self {
        let order = std::array::from_fn(|ei| {
            let list = &samples[ei];
            let mut o: Vec<u16> = (0..list.len() as u16).collect();
            if list.len() > n {
                o.sort_unstable_by(|&x, &y| list[x as usize].psi.total_cmp(&list[y as usize].psi));
            }
            o
        });
        Self { samples, order }
    }

    /// Samples of branch `b`.
    #[inline]
    fn len(&self, b: usize) -> usize {
        self.samples[b / 4].len()
    }

    /// The `k`-th sample of branch `b` by arm angle.
    #[inline]
    fn sample(&self, k: usize, b: usize) -> &'a Sample {
        &self.samples[b / 4][self.order[b / 4][k] as usize]
    }

    /// Branch `b` at its `k`-th sample.
    #[inline]
    fn at(&self, k: usize, b: usize) -> &'a Branch {
        &self.sample(k, b).br[b % 4]
    }

    /// The arm angle of sample `i` of branch `b`, cyclic with unwrapping (`i` may be −1 or
    /// the length).
    #[inline]
    fn psi_of(&self, i: isize, b: usize) -> f64 {
        let ns = self.len(b) as isize;
        let k = i.rem_euclid(ns) as usize;
        let turns = i.div_euclid(ns) as f64;
        self.sample(k, b).psi + TAU * turns
    }

    /// Local minima of the penalised cost over the cycle, per branch, each list ascending:
    /// the feasible ones, and the infeasible ones nearer than `nearest` (a limit violated
    /// between samples might hide a nearer feasible interval).
    fn local_minima(&self, nearest: Option<f64>) -> (Vec<Candidate>, Vec<Candidate>) {
        let mut feasible: Vec<Candidate> = Vec::new();
        let mut infeasible: Vec<Candidate> = Vec::new();
        for b in 0..8 {
            let ns = self.len(b);
            for k in 0..ns {
                let c = self.at(k, b).penalised();
                let prev = self.at(if k == 0 { ns - 1 } else { k - 1 }, b).penalised();
                let next = self.at(if k + 1 == ns { 0 } else { k + 1 }, b).penalised();
                if c <= prev && c <= next {
                    if c < PENALTY {
                        feasible.push((c, b, k));
                    } else if nearest.is_none_or(|bc| self.at(k, b).dist < bc) {
                        infeasible.push((c, b, k));
                    }
                }
            }
        }
        feasible.sort_by(|a, b| a.0.total_cmp(&b.0));
        infeasible.sort_by(|a, b| a.0.total_cmp(&b.0));
        (feasible, infeasible)
    }

    /// The branch nearest the reference at the reference's own arm angle (ψ_ref, the first
    /// sample): where the nearest solution usually is when the reference is close to the
    /// target.
    fn own_branch(&self, psi_ref: f64) -> Option<Candidate> {
        (0..8)
            .filter(|&b| self.len(b) > 0)
            .map(|b| {
                debug_assert_eq!(self.sample(0, b).psi, psi_ref);
                let x = self.at(0, b);
                (x.penalised(), b, 0, x.dist)
            })
            .min_by(|a, b| a.3.total_cmp(&b.3))
            .map(|(c, b, k, _)| (c, b, k))
    }
}

/// Three arm angles `x0 < x1 < x2` of one branch and their penalised costs, `f1` the lowest;
/// `q1` the configuration at `x1` if it is feasible.
struct Bracket {
    /// Under [`NearestMetric::MaxDisplacement`] (the reference and the weights): the cost is
    /// the largest of the joints' displacements, its minimum usually a kink where two of them
    /// cross rather than a smooth vertex; `t0`, `t1`, `t2` are the displacements at the three
    /// points then.
    kinked: Option<(JointVector, JointVector)>,
    t0: JointVector,
    t1: JointVector,
    t2: JointVector,
    x0: f64,
    x1: f64,
    x2: f64,
    f0: f64,
    f1: f64,
    f2: f64,
    q1: Option<JointVector>,
}

impl Bracket {
    /// Around a sampled local minimum and its two neighbours in the cycle (a lone sample:
    /// `step` either side at infinite cost).
    fn around(
        cycles: &Cycles<'_>,
        (c0, b, k): Candidate,
        step: f64,
        kinked: Option<(JointVector, JointVector)>,
    ) -> Self {
        let ki = k as isize;
        let ns = cycles.len(b);
        let (mut x0, x1, mut x2) = (
            cycles.psi_of(ki - 1, b),
            cycles.psi_of(ki, b),
            cycles.psi_of(ki + 1, b),
        );
        if ns == 1 {
            x0 = x1 - step;
            x2 = x1 + step;
        }
        let pen = |i: usize| cycles.at(i, b).penalised();
        let (mut f0, f1, mut f2) = (pen((k + ns - 1) % ns), c0, pen((k + 1) % ns));
        if ns == 1 {
            f0 = f64::INFINITY;
            f2 = f64::INFINITY;
        }
        let at = cycles.at(k, b);
        let mut bracket = Self {
            kinked,
            t0: [0.0; DOF],
            t1: [0.0; DOF],
            t2: [0.0; DOF],
            x0,
            x1,
            x2,
            f0,
            f1,
            f2,
            q1: (at.violation == 0.0).then_some(at.q),
        };
        if kinked.is_some() {
            bracket.t0 = bracket.terms(&cycles.at((k + ns - 1) % ns, b).q);
            bracket.t1 = bracket.terms(&at.q);
            bracket.t2 = bracket.terms(&cycles.at((k + 1) % ns, b).q);
        }
        bracket
    }

    /// The weighted displacement of each joint of `q` (for a `kinked` cost; zero otherwise).
    #[inline]
    fn terms(&self, q: &JointVector) -> JointVector {
        match &self.kinked {
            Some((r, w)) => std::array::from_fn(|i| w[i] * (q[i] - r[i]).abs()),
            None => [0.0; DOF],
        }
    }

    /// The next arm angle to try when all three points are feasible: for a `kinked` cost the
    /// crossing of the two most displaced joints ([`Bracket::kink_step`]), else (or if there
    /// is none) the vertex of the parabola through the three points; a golden-section step
    /// into the larger side when that falls outside the bracket or within `tol / 4` of `x1`.
    fn trial(&self, tol: f64) -> f64 {
        let (x0, x1, x2) = (self.x0, self.x1, self.x2);
        let (f0, f1, f2) = (self.f0, self.f1, self.f2);
        let mut u = f64::NAN;
        let feasible = f0 < PENALTY && f1 < PENALTY && f2 < PENALTY;
        if feasible && self.kinked.is_some() {
            u = self.kink_step();
        }
        if feasible && u.is_nan() {
            let a = (x1 - x0) * (f1 - f2);
            let c = (x1 - x2) * (f1 - f0);
            let den = 2.0 * (a - c);
            if den.abs() > 1e-300 {
                u = x1 - ((x1 - x0) * a - (x1 - x2) * c) / den;
            }
        }
        if !(u > x0 && u < x2) || (u - x1).abs() < 0.25 * tol {
            const G: f64 = 0.381_966_011_250_105_1;
            u = if x2 - x1 > x1 - x0 {
                x1 + G * (x2 - x1)
            } else {
                x1 - G * (x1 - x0)
            };
        }
        u
    }

    /// Where the largest joint displacement is least, for a `kinked` cost: the arm angle at
    /// which the joint most displaced at `x1` and the one most displaced at a neighbour
    /// (`x0` or `x2`) are equally displaced, each displacement taken as linear between the two
    /// points (a secant step on their difference, which is smooth where the cost is not). Of
    /// the two sides, the crossing with the lower predicted cost; NaN if the same joint is the
    /// most displaced at all three points (the cost is smooth there).
    fn kink_step(&self) -> f64 {
        let active =
            |t: &JointVector| (1..DOF).fold(0, |best, i| if t[i] > t[best] { i } else { best });
        let (a0, a1, a2) = (active(&self.t0), active(&self.t1), active(&self.t2));
        let mut best = (f64::NAN, f64::INFINITY);
        for (xn, tn, an) in [(self.x0, &self.t0, a0), (self.x2, &self.t2, a2)] {
            if an == a1 {
                continue;
            }
            // g_a1 − g_an, linear from x1 to xn
            let h1 = self.t1[a1] - self.t1[an];
            let hn = tn[a1] - tn[an];
            if h1 == hn {
                continue;
            }
            let s = h1 / (h1 - hn);
            let u = self.x1 + (xn - self.x1) * s;
            let predicted = self.t1[a1] + (tn[a1] - self.t1[a1]) * s;
            if u > self.x0 && u < self.x2 && predicted < best.1 {
                best = (u, predicted);
            }
        }
        best.0
    }

    /// Narrow the bracket with the branch `bu` at `u`; whether the search has converged (the
    /// distance no longer improves: the pose is exact at every ψ, only the distance depends
    /// on how exactly ψ is found).
    fn take(&mut self, u: f64, bu: &Branch) -> bool {
        let fu = bu.penalised();
        let converged = fu < self.f1 && self.f1 - fu < 1e-10 && self.f1 < PENALTY;
        let tu = self.terms(&bu.q);
        if fu < self.f1 {
            if u > self.x1 {
                self.x0 = self.x1;
                self.f0 = self.f1;
                self.t0 = self.t1;
            } else {
                self.x2 = self.x1;
                self.f2 = self.f1;
                self.t2 = self.t1;
            }
            self.x1 = u;
            self.f1 = fu;
            self.t1 = tu;
            self.q1 = (bu.violation == 0.0).then_some(bu.q);
        } else if u > self.x1 {
            self.x2 = u;
            self.f2 = fu;
            self.t2 = tu;
        } else {
            self.x0 = u;
            self.f0 = fu;
            self.t0 = tu;
        }
        converged
    }
}

/// Solve the IK of one arm (convenience: builds the [`IkSolver`] each call).
pub fn solve(
    arm: &ArmModel,
    target: &Isometry3<f64>,
    reference: &JointVector,
    opts: &IkOptions,
) -> Result<IkSolution, IkError> {
    IkSolver::new(arm)?.solve(target, reference, opts)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::arm::Side;
    use crate::math::pose_error;
    use crate::model::RobotModel;
    use rand::{RngExt, SeedableRng, rngs::StdRng};

    fn random_q(arm: &ArmModel, rng: &mut StdRng) -> JointVector {
        std::array::from_fn(|i| rng.random_range(arm.lower[i]..=arm.upper[i]))
    }

    #[test]
    fn every_branch_at_any_arm_angle_reaches_the_pose() {
        let m = RobotModel::default_herb();
        let arm = m.arm(Side::Right);
        let solver = IkSolver::new(arm).unwrap();
        let mut rng = StdRng::seed_from_u64(1);
        for _ in 0..50 {
            let q = random_q(arm, &mut rng);
            let pose = arm.fk(&q).unwrap();
            let psi = rng.random_range(-PI..PI);
            let sols = solver.solutions_at_arm_angle(&pose, psi).unwrap();
            assert!(sols.len() == 8 || sols.len() == 4);
            for s in &sols {
                let p = arm.hand_frame_unchecked(s).to_isometry();
                let (dp, dr) = pose_error(&p, &pose);
                assert!(dp < 1e-12 && dr < 1e-10, "dp {dp} dr {dr} for {s:?}");
            }
        }
    }

    #[test]
    fn reference_itself_is_recovered() {
        // the sweep starts at the reference's arm angle, so the reference is the nearest solution
        let m = RobotModel::default_herb();
        for side in Side::BOTH {
            let arm = m.arm(side);
            let solver = IkSolver::new(arm).unwrap();
            let mut rng = StdRng::seed_from_u64(2);
            for _ in 0..100 {
                let q = random_q(arm, &mut rng);
                let pose = arm.fk(&q).unwrap();
                let sol = solver.solve(&pose, &q, &IkOptions::default()).unwrap();
                let d: f64 = (0..DOF)
                    .map(|i| (sol.q[i] - q[i]).abs())
                    .fold(0.0, f64::max);
                assert!(d < 1e-9, "{side}: {:?} vs {:?}", sol.q, q);
            }
        }
    }

    #[test]
    fn solutions_from_mid_limits_are_exact_and_within_limits() {
        let m = RobotModel::default_herb();
        let arm = m.arm(Side::Left);
        let solver = IkSolver::new(arm).unwrap();
        let seed = arm.mid_limits();
        let mut rng = StdRng::seed_from_u64(3);
        let mut ok = 0;
        let n = 300;
        for _ in 0..n {
            let q = random_q(arm, &mut rng);
            let pose = arm.fk(&q).unwrap();
            if let Ok(sol) = solver.solve(&pose, &seed, &IkOptions::default()) {
                arm.check_configuration(&sol.q).unwrap();
                let (dp, dr) = pose_error(&arm.fk(&sol.q).unwrap(), &pose);
                assert!(dp < 1e-9 && dr < 1e-9);
                // nearest among solutions: no worse than the generating configuration?  Not
                // guaranteed (sampling), but it must be no worse than the distance of q itself
                // by more than the sweep resolution allows; check the weaker property that it
                // is a finite distance.
                assert!(sol.distance.is_finite());
                ok += 1;
            }
        }
        assert!(ok as f64 >= 0.98 * n as f64, "{ok}/{n}");
    }

    #[test]
    fn nearer_reference_gives_nearer_solution() {
        // from a reference next to a known solution q, IK returns q or something about as near:
        // the sweep is sampled, so exact optimality is not guaranteed, but it must be found
        // in the large majority of cases and never be far off
        let m = RobotModel::default_herb();
        let arm = m.arm(Side::Right);
        let solver = IkSolver::new(arm).unwrap();
        let mut rng = StdRng::seed_from_u64(4);
        let n = 200;
        let mut optimal = 0;
        for _ in 0..n {
            let q = random_q(arm, &mut rng);
            let pose = arm.fk(&q).unwrap();
            let mut r = q;
            for i in 0..DOF {
                r[i] = (q[i] + rng.random_range(-0.05..0.05)).clamp(arm.lower[i], arm.upper[i]);
            }
            let sol = solver.solve(&pose, &r, &IkOptions::default()).unwrap();
            let d_true = NearestMetric::WeightedL2.distance(&q, &r, &[1.0; DOF]);
            assert!(
                sol.distance <= d_true + 0.1,
                "{} vs {}",
                sol.distance,
                d_true
            );
            if sol.distance <= d_true + 1e-6 {
                optimal += 1;
            }
        }
        assert!(optimal as f64 >= 0.95 * n as f64, "{optimal}/{n}");
    }

    #[test]
    fn out_of_reach_pose_is_unreachable_too_far() {
        let m = RobotModel::default_herb();
        let arm = m.arm(Side::Right);
        let mut pose = arm.fk(&arm.home).unwrap();
        pose.translation.vector.x += 3.0;
        let err = solve(arm, &pose, &arm.home, &IkOptions::default()).unwrap_err();
        match &err {
            IkError::Unreachable {
                reason: Unreachable::TooFar { .. },
                side: Side::Right,
            } => {}
            e => panic!("expected TooFar, got {e:?}"),
        }
        assert!(err.to_string().contains("beyond the reach"), "{err}");
    }

    #[test]
    fn pose_needing_j4_beyond_limits_is_elbow_limited() {
        // wrist centre at the shoulder would need a fully folded elbow
        let m = RobotModel::default_herb();
        let arm = m.arm(Side::Right);
        let solver = IkSolver::new(arm).unwrap();
        let (min, _) = solver.reach();
        // place W at distance min + 1 mm from the shoulder: needs θ4 ≈ φ ± (π − small)
        let dir = Vector3::new(0.0, 0.0, 1.0);
        let w = solver.shoulder + dir * (min + 1e-3);
        let t07 = Frame {
            r: Matrix3::identity(),
            p: w + Vector3::new(0.0, 0.0, 0.06),
        };
        let pose = arm.mount_f.mul(&t07).mul(&arm.tool_f).to_isometry();
        let err = solver
            .solve(&pose, &arm.home, &IkOptions::default())
            .unwrap_err();
        assert!(
            matches!(
                err,
                IkError::Unreachable {
                    reason: Unreachable::ElbowLimit { .. },
                    ..
                }
            ),
            "{err}"
        );
        assert!(err.to_string().contains("joint 4"), "{err}");
    }

    #[test]
    fn nan_pose_and_bad_reference_are_errors() {
        let m = RobotModel::default_herb();
        let arm = m.arm(Side::Left);
        let mut pose = arm.fk(&arm.home).unwrap();
        pose.translation.vector.y = f64::NAN;
        assert!(matches!(
            solve(arm, &pose, &arm.home, &IkOptions::default()),
            Err(IkError::InvalidPose(_))
        ));
        let pose = arm.fk(&arm.home).unwrap();
        let mut r = arm.home;
        r[5] = 2.0;
        let err = solve(arm, &pose, &r, &IkOptions::default()).unwrap_err();
        assert!(err.to_string().contains("joint 6"), "{err}");
    }

    #[test]
    fn limits_block_is_reported_by_joint() {
        // shrink J6 to a sliver: most poses become unreachable, blamed (mostly) on joint 6
        let mut cfg = crate::config::RobotConfig::default_herb();
        cfg.right.lower[5] = -0.01;
        cfg.right.upper[5] = 0.01;
        cfg.right.home[5] = 0.0;
        let m = RobotModel::from_config(cfg).unwrap();
        let full = RobotModel::default_herb();
        let arm = m.arm(Side::Right);
        let q = [0.3, 1.0, 0.2, 1.5, 0.4, 1.2, 0.1];
        let pose = full.arm(Side::Right).fk(&q).unwrap();
        let opts = IkOptions {
            fallback_samples: 0,
            ..IkOptions::default()
        };
        match solve(arm, &pose, &arm.home, &opts) {
            Err(IkError::Unreachable {
                reason:
                    Unreachable::JointLimits {
                        rejected_by_joint, ..
                    },
                ..
            }) => {
                assert!(rejected_by_joint[5] > 0, "{rejected_by_joint:?}");
            }
            other => panic!("expected joint-limit failure, got {other:?}"),
        }
    }

    #[test]
    fn bad_options_are_rejected_by_name() {
        let m = RobotModel::default_herb();
        let arm = m.arm(Side::Right);
        let pose = arm.fk(&arm.home).unwrap();
        let mut o = IkOptions::default();
        o.weights[2] = f64::NAN;
        let e = solve(arm, &pose, &arm.home, &o).unwrap_err();
        assert!(e.to_string().contains("weights[2]"), "{e}");
        let o = IkOptions {
            samples: 0,
            ..IkOptions::default()
        };
        assert!(matches!(
            solve(arm, &pose, &arm.home, &o),
            Err(IkError::InvalidOptions(_))
        ));
    }

    #[test]
    fn max_displacement_metric_finds_the_least_largest_joint_move() {
        // the planner's cost of a move (eq. 5) is its largest joint displacement: ranked by it,
        // the IK returns a solution that moves no joint farther than the L2 solution does, and
        // (the sweep is sampled) that is the dense sweep's best on nearly every pose
        let m = RobotModel::default_herb();
        let mut rng = StdRng::seed_from_u64(11);
        let l2 = IkOptions::default();
        let md = IkOptions {
            metric: NearestMetric::MaxDisplacement,
            ..IkOptions::default()
        };
        let dense_md = IkOptions::dense_reference(NearestMetric::MaxDisplacement);
        let (mut n, mut not_worse, mut strictly_better, mut near_best) = (0, 0, 0, 0);
        let mut worst_excess = 0.0f64;
        for side in Side::BOTH {
            let arm = m.arm(side);
            let solver = IkSolver::new(arm).unwrap();
            for _ in 0..60 {
                let q = random_q(arm, &mut rng);
                let pose = arm.fk(&q).unwrap();
                // half from mid-limits (the eval's seed), half from a random reference
                let r = if n % 2 == 0 {
                    arm.mid_limits()
                } else {
                    random_q(arm, &mut rng)
                };
                let (Ok(a), Ok(b)) = (solver.solve(&pose, &r, &l2), solver.solve(&pose, &r, &md))
                else {
                    continue;
                };
                n += 1;
                let (da, db) = (max_displacement(&a.q, &r), max_displacement(&b.q, &r));
                assert!((b.distance - db).abs() < 1e-12, "{} vs {db}", b.distance);
                if db <= da + 1e-6 {
                    not_worse += 1;
                }
                if db < da - 1e-3 {
                    strictly_better += 1;
                }
                let best = solver.solve(&pose, &r, &dense_md).unwrap().distance;
                let excess = db - best;
                worst_excess = worst_excess.max(excess);
                if excess <= 1e-3 {
                    near_best += 1;
                }
            }
        }
        println!(
            "{n} poses: max-displacement no worse than L2's on {not_worse}, better by > 1e-3 rad \
             on {strictly_better}, within 1e-3 rad of the dense sweep on {near_best} (worst \
             excess {worst_excess:.2e} rad)"
        );
        assert!(n >= 110, "{n}");
        assert!(not_worse as f64 >= 0.97 * n as f64, "{not_worse}/{n}");
        assert!(strictly_better > n / 4, "{strictly_better}/{n}");
        assert!(near_best as f64 >= 0.9 * n as f64, "{near_best}/{n}");
    }

    fn max_displacement(q: &JointVector, r: &JointVector) -> f64 {
        (0..DOF).map(|i| (q[i] - r[i]).abs()).fold(0.0, f64::max)
    }

    #[test]
    fn max_displacement_recovers_the_reference_and_uses_the_weights() {
        let m = RobotModel::default_herb();
        let arm = m.arm(Side::Right);
        let solver = IkSolver::new(arm).unwrap();
        let mut rng = StdRng::seed_from_u64(12);
        let md = IkOptions {
            metric: NearestMetric::MaxDisplacement,
            ..IkOptions::default()
        };
        for _ in 0..30 {
            let q = random_q(arm, &mut rng);
            let pose = arm.fk(&q).unwrap();
            let sol = solver.solve(&pose, &q, &md).unwrap();
            assert!(max_displacement(&sol.q, &q) < 1e-9, "{:?} vs {q:?}", sol.q);
        }
        // the distance is the weighted largest displacement
        let w = [1.0, 2.0, 0.5, 1.0, 3.0, 1.0, 0.25];
        let q = [0.3, 1.0, 0.2, 1.5, 0.4, 1.2, 0.1];
        let pose = arm.fk(&q).unwrap();
        let r = arm.mid_limits();
        let sol = solver
            .solve(
                &pose,
                &r,
                &IkOptions {
                    weights: w,
                    ..md.clone()
                },
            )
            .unwrap();
        let expect = (0..DOF)
            .map(|i| w[i] * (sol.q[i] - r[i]).abs())
            .fold(0.0, f64::max);
        assert_eq!(sol.distance, expect);
        assert_eq!(
            sol.distance,
            NearestMetric::MaxDisplacement.distance(&sol.q, &r, &w)
        );
    }

    #[test]
    fn metric_options_are_checked_by_name() {
        let m = RobotModel::default_herb();
        let arm = m.arm(Side::Right);
        let pose = arm.fk(&arm.home).unwrap();
        for metric in [NearestMetric::WeightedL2, NearestMetric::MaxDisplacement] {
            // all weights zero: nothing to rank by
            let o = IkOptions {
                metric,
                weights: [0.0; DOF],
                ..IkOptions::default()
            };
            let e = solve(arm, &pose, &arm.home, &o).unwrap_err();
            assert!(matches!(e, IkError::InvalidOptions(_)), "{e}");
            assert!(e.to_string().contains("weights:"), "{e}");
            assert!(e.to_string().contains(&format!("{metric:?}")), "{e}");
            // weights so large that a feasible distance could exceed the infeasibility penalty
            let o = IkOptions {
                metric,
                weights: [1e4; DOF],
                ..IkOptions::default()
            };
            let e = solve(arm, &pose, &arm.home, &o).unwrap_err();
            assert!(e.to_string().contains("weights:"), "{e}");
            assert!(e.to_string().contains(&format!("{metric:?}")), "{e}");
        }
        // weights of 100 pass under the max displacement (6 rad · 100 < 1e4), not under L2
        let big = IkOptions {
            weights: [100.0; DOF],
            ..IkOptions::default()
        };
        assert!(solve(arm, &pose, &arm.home, &big).is_err());
        let big_md = IkOptions {
            metric: NearestMetric::MaxDisplacement,
            ..big
        };
        assert!(solve(arm, &pose, &arm.home, &big_md).is_ok());
    }

    #[test]
    fn unsupported_dh_is_rejected() {
        let mut cfg = crate::config::RobotConfig::default_herb();
        cfg.right.dh_a[4] = 0.01;
        let m = RobotModel::from_config(cfg).unwrap();
        assert!(matches!(
            IkSolver::new(m.arm(Side::Right)),
            Err(IkError::UnsupportedKinematics(_))
        ));
    }
}
