//! A cheap lower bound on how far any IK solution lies from a reference configuration, in the
//! planner's eq. 5 metric (the largest joint displacement), without sweeping the arm angle.
//!
//! Every solution of a target has one of its two elbow angles `q4` (closed form from the
//! shoulder–wrist distance), so `|Δq4|` is a bound. The other joints are bounded through
//! rotations: the DH rotation of a chain is `Π Rz(θi) Rx(αi)`, the rotation angle is a
//! bi-invariant metric, so changing `θ1..θ3` by at most `m` each turns `R03` by at most `3m`.
//! * The shoulder: `W − S = R03 · v(q4)` with `v` fixed in frame 3, so the angle between
//!   `R03_ref · v(q4)` and the target's `W − S` is at most `3m`.
//! * The wrist: with `Y(q4) = (R03_ref Rz(θ4) Rx(α4))ᵀ R07` against the reference's own
//!   `Y_ref = R47_ref`, `d(Y(q4), Y_ref) ≤ d(R03, R03_ref) + d(R47, R47_ref) ≤ 6m`.
//!
//! * The upper arm: `z2` (the J3 axis) has azimuth `θ1` and polar angle `θ2`, so it moves by at
//!   most `2m`; and it makes a fixed angle `γ(q4)` with `W − S`, so it lies on a cone about
//!   `W − S` whose distance from `z2_ref` is at most `2m`.
//! * The same cone, joint by joint: `z2` is the direction of azimuth `θ1` and signed polar
//!   angle `±θ2` (the sign of `sin α2`); the cone's polar angles span an interval and, unless
//!   it surrounds the axis `z0`, its azimuths an arc, so `|Δθ1|` and `|Δθ2|` are at least the
//!   distances of the reference's angles from them (in the better of the two covers
//!   `(θ1, θ2)`, `(θ1 + π, −θ2)` of each direction).
//! * The approach axis: `z6` (the J7 axis) seen from frame 4 moves by at most `2m` under
//!   `θ5, θ6`, and frame 4 turns by at most `3m`, so the angle between `R04_ref(q4)ᵀ z6` and
//!   the reference's is at most `5m`.
//!
//! The bound is `min` over the elbows within the limits of the largest of these.
//! It returns `None` only when [`IkSolver::solve`] fails before its sweep (wrist out of reach or
//! both elbows outside the J4 limits). The hand's orientation is shared by many poses of a grid:
//! [`IkSolver::bound_orientation`] computes its part once.

use nalgebra::{Isometry3, Matrix3, Vector3};

use super::{IkSolver, fit};
use crate::arm::JointVector;
use crate::math::{Frame, wrap_pi};

/// What the bound needs of the reference configuration, computed once per reference.
#[derive(Debug, Clone)]
pub struct BoundReference {
    q: JointVector,
    /// `R03_refᵀ`.
    r03_t: Matrix3<f64>,
    /// `R03_ref`.
    r03: Matrix3<f64>,
    /// `R47_ref` (`R04_refᵀ R07_ref`).
    y_ref: Matrix3<f64>,
    /// The J3 axis `z2` of the reference, in frame 0.
    z2_ref: Vector3<f64>,
    /// The reference's `θ1` and signed polar angle of `z2` (`sin α2 · θ2`).
    th1: f64,
    polar2: f64,
}

/// Distance (rad) from `x` to the closed interval `[lo, hi]`.
fn to_interval(x: f64, lo: f64, hi: f64) -> f64 {
    (lo - x).max(x - hi).max(0.0)
}

/// Distance (rad, mod 2π) from `x` to the arc `c ± half`.
fn to_arc(x: f64, c: f64, half: f64) -> f64 {
    (wrap_pi(x - c).abs() - half).max(0.0)
}

/// A lower bound on `max(|Δθ1|, |Δθ2|)` when `z2` must lie on the cone of half-angle `gamma`
/// about the unit vector `axis` (polar angle `beta` from `z0`, azimuth `az`).
fn shoulder_joint_bound(r: &BoundReference, beta: f64, az: f64, gamma: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    let p_lo = (beta - gamma).abs();
    let p_hi = (beta + gamma).min(TAU - beta - gamma);
    // azimuths: every one when the cone surrounds or touches z0 or −z0
    let half = if gamma >= beta - 1e-12 || gamma >= PI - beta - 1e-12 || beta.sin() < 1e-12 {
        PI
    } else {
        (gamma.sin() / beta.sin()).clamp(-1.0, 1.0).asin()
    };
    let plus = to_arc(r.th1, az, half).max(to_interval(r.polar2, p_lo, p_hi));
    let minus = to_arc(r.th1, az + PI, half).max(to_interval(r.polar2, -p_hi, -p_lo));
    plus.min(minus)
}

/// Rotation angle between two rotations from `tr(AᵀB)` given as the sum of the elementwise
/// products (rad, in [0, π]).
fn angle_from_trace(trace: f64) -> f64 {
    (0.5 * (trace - 1.0)).clamp(-1.0, 1.0).acos()
}

fn angle_between(a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    a.cross(b).norm().atan2(a.dot(b))
}

impl IkSolver {
    /// Prepare [`IkSolver::displacement_bound`] for `reference` (not checked against the limits:
    /// the bound holds for any reference).
    pub fn bound_reference(&self, reference: &JointVector) -> BoundReference {
        let mut f = Frame::identity();
        let mut z2_ref = Vector3::z();
        for i in 0..3 {
            if i == 2 {
                z2_ref = f.r.column(2).into_owned();
            }
            f = f.mul(&self.dh[i].transform(reference[i]));
        }
        let r03 = f.r;
        let r04 = f.mul(&self.dh[3].transform(reference[3])).r;
        let mut f7 = f.mul(&self.dh[3].transform(reference[3]));
        for i in 4..7 {
            f7 = f7.mul(&self.dh[i].transform(reference[i]));
        }
        // R07 of the solver is the rotation of T07 · S7⁻¹ (θ7's rotation kept, α7 removed)
        let g7 = f7.mul(&self.s7_inv).r;
        BoundReference {
            q: *reference,
            r03_t: r03.transpose(),
            r03,
            y_ref: r04.transpose() * g7,
            z2_ref,
            th1: reference[0] + self.offset[0],
            polar2: self.sa[1] * (reference[1] + self.offset[1]),
        }
    }

    /// A lower bound (rad) on `max_i |q_i − reference_i|` over every solution of `target`, or
    /// `None` when `target` has none because the wrist is out of reach or no elbow angle fits
    /// the J4 limits (the cases where [`IkSolver::solve`] fails before sweeping; tested with a
    /// little slack, so `None` is never returned for a pose `solve` can reach). `target` is the
    /// hand pose as given to `solve`; nothing is validated (a NaN pose gives `None` or NaN).
    pub fn displacement_bound(
        &self,
        target: &Isometry3<f64>,
        reference: &BoundReference,
    ) -> Option<f64> {
        let f = Frame::from_isometry(target);
        let o = self.bound_orientation(&f.r, reference);
        self.displacement_bound_at(&o, &f.p, reference)
    }

    /// What [`IkSolver::displacement_bound_at`] shares between hand poses of one orientation
    /// (`rotation`: the hand's, in the torso frame).
    pub fn bound_orientation(
        &self,
        rotation: &Matrix3<f64>,
        reference: &BoundReference,
    ) -> BoundOrientation {
        // T07 · S7⁻¹ = M⁻¹ · H · K with K = Tool⁻¹ · S7⁻¹: its rotation, and its position less
        // M⁻¹.r · (hand position)
        let k = self.tool_inv.mul(&self.s7_inv);
        let g7r = self.mount_inv.r * rotation * k.r;
        let a = reference.r03_t * g7r;
        // the wrist term tr(Y_refᵀ (Rz(θ4) Rx(α4))ᵀ a) = tr(Rz(θ4)ᵀ B), B = a Y_refᵀ Rx(α4)ᵀ
        let b = a * reference.y_ref.transpose() * self.rx4.transpose();
        BoundOrientation {
            wrist_offset: self.mount_inv.r * (rotation * k.p) + self.mount_inv.p,
            trace_cos: b[(0, 0)] + b[(1, 1)],
            trace_sin: b[(1, 0)] - b[(0, 1)],
            trace_const: b[(2, 2)],
            approach: a.column(2).into_owned(),
            approach_ref: self.rx4 * reference.y_ref.column(2),
        }
    }

    /// [`IkSolver::displacement_bound`] for the hand at `position` (torso frame) with the
    /// orientation of `o`.
    pub fn displacement_bound_at(
        &self,
        o: &BoundOrientation,
        position: &Vector3<f64>,
        reference: &BoundReference,
    ) -> Option<f64> {
        const SLACK: f64 = 1e-9;
        let s = self.mount_inv.r * position + o.wrist_offset - self.shoulder;
        let l = s.norm();
        let arg = (self.k - l * l) / (2.0 * self.r);
        if !(-1.0 - SLACK..=1.0 + SLACK).contains(&arg) || l < 1e-9 - SLACK {
            return None;
        }
        let beta = arg.clamp(-1.0, 1.0).acos();
        // z2 in frame 3 (θ3 turns about it): Rx(α3)ᵀ ẑ
        let z2_in_3 = self.rx3_t.column(2).into_owned();
        let z2_to_sw = angle_between(&reference.z2_ref, &s);
        let sw = s / l;
        let (sw_polar, sw_az) = (sw.z.clamp(-1.0, 1.0).acos(), sw.y.atan2(sw.x));
        let mut best: Option<f64> = None;
        for th4 in [self.phi + beta, self.phi - beta] {
            let th4 = wrap_pi(th4);
            let Some(q4) = fit(
                th4 - self.offset[3],
                self.lower[3] - SLACK,
                self.upper[3] + SLACK,
                reference.q[3],
            ) else {
                continue;
            };
            let (s4, c4) = th4.sin_cos();
            let rz4 = Matrix3::new(c4, -s4, 0.0, s4, c4, 0.0, 0.0, 0.0, 1.0);
            let v3 = rz4 * self.u + Vector3::new(0.0, 0.0, self.d4) - self.s3;
            let shoulder = angle_between(&(reference.r03 * v3), &s);
            let wrist = angle_from_trace(c4 * o.trace_cos + s4 * o.trace_sin + o.trace_const);
            let gamma = angle_between(&z2_in_3, &v3);
            let upper_arm = (z2_to_sw - gamma).abs();
            let joints12 = shoulder_joint_bound(reference, sw_polar, sw_az, gamma);
            // y.col2 · y_ref.col2 = aᵀ.col2 · Rz(θ4) Rx(α4) y_ref.col2
            let approach = angle_between(&o.approach, &(rz4 * o.approach_ref));
            let b = (q4 - reference.q[3])
                .abs()
                .max(shoulder / 3.0)
                .max(wrist / 6.0)
                .max(upper_arm / 2.0)
                .max(approach / 5.0)
                .max(joints12);
            best = Some(best.map_or(b, |x: f64| x.min(b)));
        }
        best
    }
}

/// The part of [`IkSolver::displacement_bound`] fixed by the hand's orientation.
#[derive(Debug, Clone)]
pub struct BoundOrientation {
    /// The wrist centre in frame 0 less `M⁻¹.r ·` the hand position.
    wrist_offset: Vector3<f64>,
    /// `tr(Rz(θ4)ᵀ B) = cos θ4 · trace_cos + sin θ4 · trace_sin + trace_const`.
    trace_cos: f64,
    trace_sin: f64,
    trace_const: f64,
    /// The J7 axis in the reference's frame 3 (`R03_refᵀ z6`).
    approach: Vector3<f64>,
    /// `Rx(α4) · ` the reference's J7 axis in its frame 4.
    approach_ref: Vector3<f64>,
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::arm::DOF;
    use crate::ik::IkOptions;
    use crate::timing::max_displacement;
    use crate::{RobotModel, Side};
    use rand::{RngExt, SeedableRng, rngs::StdRng};

    fn random_q(rng: &mut StdRng, arm: &crate::ArmModel) -> JointVector {
        std::array::from_fn(|i| rng.random_range(arm.lower[i]..=arm.upper[i]))
    }

    #[test]
    fn bounds_every_solution_and_is_none_only_when_solve_fails_early() {
        let m = RobotModel::default_herb();
        let mut rng = StdRng::seed_from_u64(7);
        let mut tight = 0;
        for side in Side::BOTH {
            let arm = m.arm(side);
            let ik = IkSolver::new(arm).unwrap();
            for _ in 0..300 {
                let reference = random_q(&mut rng, arm);
                let r = ik.bound_reference(&reference);
                // a reachable target near or far from the reference
                let q = random_q(&mut rng, arm);
                let target = arm.hand_frame_unchecked(&q).to_isometry();
                let b = ik.displacement_bound(&target, &r).expect("reachable");
                assert!(b <= max_displacement(&reference, &q) + 1e-9);
                // every solution the solver finds respects it, and at its own pose it is 0
                if let Ok(sol) = ik.solve(&target, &reference, &IkOptions::default()) {
                    assert!(b <= max_displacement(&reference, &sol.q) + 1e-9);
                    if b > 0.3 * max_displacement(&reference, &sol.q) {
                        tight += 1;
                    }
                }
                for k in 0..8 {
                    let psi = k as f64 * std::f64::consts::TAU / 8.0;
                    for s in ik.solutions_at_arm_angle(&target, psi).unwrap() {
                        let inside = (0..DOF).all(|i| s[i] >= arm.lower[i] && s[i] <= arm.upper[i]);
                        if inside {
                            assert!(b <= max_displacement(&reference, &s) + 1e-9);
                        }
                    }
                }
                let own = arm.hand_frame_unchecked(&reference).to_isometry();
                assert!(ik.displacement_bound(&own, &r).unwrap() < 1e-6);
                // out of reach: both fail
                let mut far = target;
                far.translation.vector += Vector3::new(3.0, 0.0, 0.0);
                assert!(ik.displacement_bound(&far, &r).is_none());
                assert!(ik.solve(&far, &reference, &IkOptions::default()).is_err());
            }
        }
        // not vacuous: the bound is a sizeable part of the true displacement often
        assert!(tight > 100, "{tight}");
    }
}
