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
use crate::atan2x8::atan2x8;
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

/// Slack of the reach and J4 tests, so `None` is never returned for a pose the solver reaches.
const REACH_SLACK: f64 = 1e-9;

/// The shoulder–wrist vector `s`, its length and the elbow triangle's cos β and sin β.
struct WristReach {
    s: Vector3<f64>,
    l: f64,
    cb: f64,
    sb: f64,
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
/// `sin_beta` is `sin β` and `asin` the arcsine of `sin γ / sin β` (both computed by the
/// caller, with the other angles, in one batch).
fn shoulder_joint_bound(
    r: &BoundReference,
    beta: f64,
    az: f64,
    gamma: f64,
    sin_beta: f64,
    asin: f64,
) -> f64 {
    use std::f64::consts::{PI, TAU};
    let p_lo = (beta - gamma).abs();
    let p_hi = (beta + gamma).min(TAU - beta - gamma);
    // azimuths: every one when the cone surrounds or touches z0 or −z0
    let half = if gamma >= beta - 1e-12 || gamma >= PI - beta - 1e-12 || sin_beta < 1e-12 {
        PI
    } else {
        asin
    };
    let plus = to_arc(r.th1, az, half).max(to_interval(r.polar2, p_lo, p_hi));
    let minus = to_arc(r.th1, az + PI, half).max(to_interval(r.polar2, -p_hi, -p_lo));
    plus.min(minus)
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

    /// The wrist's reach for the hand at `position` with the orientation of `o`: `None` when
    /// the shoulder–wrist distance admits no elbow angle (tested with a little slack, so never
    /// for a pose [`IkSolver::solve`] reaches).
    fn wrist_reach(&self, o: &BoundOrientation, position: &Vector3<f64>) -> Option<WristReach> {
        let s = self.mount_inv.r * position + o.wrist_offset - self.shoulder;
        let l = s.norm();
        let arg = (self.k - l * l) / (2.0 * self.r);
        if !(-1.0 - REACH_SLACK..=1.0 + REACH_SLACK).contains(&arg) || l < 1e-9 - REACH_SLACK {
            return None;
        }
        let cb = arg.clamp(-1.0, 1.0);
        let sb = ((1.0 - cb) * (1.0 + cb)).max(0.0).sqrt();
        Some(WristReach { s, l, cb, sb })
    }

    /// J4 for the elbow angle `th4` within its limits (with the reach's slack), nearest the
    /// reference's.
    fn elbow_fit(&self, th4: f64, reference: &BoundReference) -> Option<f64> {
        fit(
            th4 - self.offset[3],
            self.lower[3] - REACH_SLACK,
            self.upper[3] + REACH_SLACK,
            reference.q[3],
        )
    }

    /// [`IkSolver::displacement_bound`] for the hand at `position` (torso frame) with the
    /// orientation of `o`.
    pub fn displacement_bound_at(
        &self,
        o: &BoundOrientation,
        position: &Vector3<f64>,
        reference: &BoundReference,
    ) -> Option<f64> {
        let WristReach { s, l, cb, sb } = self.wrist_reach(o, position)?;
        // every angle as an atan2 of (sine, cosine), eight at a time ([`atan2x8`]); acos and
        // asin too, their sines from the vectors' cross products rather than 1 − x²
        // z2 in frame 3 (θ3 turns about it): Rx(α3)ᵀ ẑ
        let z2_in_3 = self.rx3_t.column(2).into_owned();
        let sw = s / l;
        let sin_polar = (sw.x * sw.x + sw.y * sw.y).sqrt();
        let [beta, z2_to_sw, sw_polar, sw_az, ..] = atan2x8(
            &[
                sb,
                reference.z2_ref.cross(&s).norm(),
                sin_polar,
                sw.y,
                0.0,
                0.0,
                0.0,
                0.0,
            ],
            &[cb, reference.z2_ref.dot(&s), sw.z, sw.x, 1.0, 1.0, 1.0, 1.0],
        );
        // the two elbows: J4 within its limits, then the sines and cosines of their angles
        let (mut y, mut x) = ([0.0; 8], [1.0; 8]);
        let mut q4s = [None; 2];
        let mut sin_gamma = [0.0; 2];
        for (k, sign) in [1.0, -1.0].into_iter().enumerate() {
            let th4 = wrap_pi(self.phi + sign * beta);
            q4s[k] = self.elbow_fit(th4, reference);
            if q4s[k].is_none() {
                continue;
            }
            // cos, sin of φ ± β without trigonometry
            let (c4, s4) = (
                self.cos_phi * cb - sign * self.sin_phi * sb,
                self.sin_phi * cb + sign * self.cos_phi * sb,
            );
            let rz4 = Matrix3::new(c4, -s4, 0.0, s4, c4, 0.0, 0.0, 0.0, 1.0);
            let v3 = rz4 * self.u + Vector3::new(0.0, 0.0, self.d4) - self.s3;
            let a = reference.r03 * v3;
            let t = (0.5 * (c4 * o.trace_cos + s4 * o.trace_sin + o.trace_const - 1.0))
                .clamp(-1.0, 1.0);
            let g = z2_in_3.cross(&v3).norm();
            // y.col2 · y_ref.col2 = aᵀ.col2 · Rz(θ4) Rx(α4) y_ref.col2
            let b = rz4 * o.approach_ref;
            let lanes = [
                (a.cross(&s).norm(), a.dot(&s)),                   // shoulder
                (((1.0 - t) * (1.0 + t)).max(0.0).sqrt(), t),      // wrist
                (g, z2_in_3.dot(&v3)),                             // γ
                (o.approach.cross(&b).norm(), o.approach.dot(&b)), // approach
            ];
            for (i, (ly, lx)) in lanes.into_iter().enumerate() {
                (y[4 * k + i], x[4 * k + i]) = (ly, lx);
            }
            sin_gamma[k] = g / (z2_in_3.norm() * v3.norm());
        }
        let angles = atan2x8(&y, &x);
        // the half-width of the cone's azimuths, asin(sin γ / sin β) (see
        // `shoulder_joint_bound`)
        let (mut hy, mut hx) = ([0.0; 8], [1.0; 8]);
        for k in 0..2 {
            let h = (sin_gamma[k] / sin_polar).clamp(-1.0, 1.0);
            (hy[k], hx[k]) = (h, ((1.0 - h) * (1.0 + h)).max(0.0).sqrt());
        }
        let halves = atan2x8(&hy, &hx);
        let mut best: Option<f64> = None;
        for k in 0..2 {
            let Some(q4) = q4s[k] else { continue };
            let [shoulder, wrist, gamma, approach] = [0, 1, 2, 3].map(|i| angles[4 * k + i]);
            let upper_arm = (z2_to_sw - gamma).abs();
            let joints12 =
                shoulder_joint_bound(reference, sw_polar, sw_az, gamma, sin_polar, halves[k]);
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

/// Widening (rad) of the angles [`IkSolver::bound_exceeds`] compares in cosines, far above
/// the rounding of either computation (≲ 1e-7 where an angle near 0 or π comes from its
/// cosine).
const EXCEEDS_ANGLE_MARGIN: f64 = 1e-6;

/// The thresholds of [`IkSolver::bound_exceeds`] for one limit: each term's angle limit,
/// widened by a margin (1e-6 rad), as a cosine (`-2`, never exceeded, at π or beyond).
#[derive(Debug, Clone, Copy)]
pub struct BoundLimit {
    limit: f64,
    /// cos of 3, 5 and 6 times the limit (shoulder, approach, wrist).
    cos3: f64,
    cos5: f64,
    cos6: f64,
    /// cos and sin of twice the limit (upper arm).
    cos2: f64,
    sin2: f64,
    /// Twice the limit, widened.
    twice: f64,
}

impl BoundLimit {
    /// Thresholds for `limit` (rad; infinite: nothing exceeds it).
    pub fn new(limit: f64) -> Self {
        let c = |k: f64| {
            let t = k * limit + EXCEEDS_ANGLE_MARGIN;
            if t < std::f64::consts::PI {
                t.cos() - 1e-12
            } else {
                -2.0
            }
        };
        let twice = 2.0 * limit + EXCEEDS_ANGLE_MARGIN;
        let (sin2, cos2) = if twice.is_finite() {
            twice.sin_cos()
        } else {
            (0.0, -1.0)
        };
        Self {
            limit,
            cos3: c(3.0),
            cos5: c(5.0),
            cos6: c(6.0),
            cos2,
            sin2,
            twice,
        }
    }

    /// The limit.
    pub fn limit(&self) -> f64 {
        self.limit
    }
}

/// Whether the angle between `a` and `b` is surely above the angle whose (lowered) cosine is
/// `cos` (see [`BoundLimit`]).
#[inline(always)]
fn cosine_below(a: &Vector3<f64>, b: &Vector3<f64>, cos: f64) -> bool {
    a.dot(b) < cos * (a.norm() * b.norm())
}

/// Whether `|A − γ|` surely exceeds twice the limit, from `cos A` and `cos γ` (both angles in
/// [0, π]): `A` beyond `γ + 2L` or short of `γ − 2L`.
#[inline(always)]
fn outside_band(cos_a: f64, cos_g: f64, l: &BoundLimit) -> bool {
    use std::f64::consts::PI;
    if l.twice >= PI {
        return false;
    }
    let sin_g = (1.0 - cos_g * cos_g).max(0.0).sqrt();
    // cos(γ ± 2L), valid while γ + 2L < π (cos γ > −cos 2L) and γ − 2L > 0 (cos γ < cos 2L)
    let above = cos_g > 1e-12 - l.cos2 && cos_a < cos_g * l.cos2 - sin_g * l.sin2 - 1e-12;
    let below = cos_g < l.cos2 - 1e-12 && cos_a > cos_g * l.cos2 + sin_g * l.sin2 + 1e-12;
    above || below
}

impl IkSolver {
    /// [`IkSolver::displacement_bound_at`] compared with a limit, mostly without its inverse
    /// trigonometry: `None` exactly when that is `None` (unreachable), `Some(true)` only when
    /// it exceeds the limit, `Some(false)` when it may not. For a search that keeps only cells
    /// whose bound is within a limit: most of a grid's reachable cells exceed it, and the
    /// elbow, shoulder, wrist, approach and upper-arm terms tell so by dot products, each
    /// angle against the cosine of its threshold ([`BoundLimit`]). The shoulder-joint term
    /// is left to the bound itself.
    pub fn bound_exceeds(
        &self,
        o: &BoundOrientation,
        position: &Vector3<f64>,
        reference: &BoundReference,
        limit: &BoundLimit,
    ) -> Option<bool> {
        // the reach and elbow tests of `displacement_bound_at`
        let WristReach { s, l, cb, sb } = self.wrist_reach(o, position)?;
        let beta = cb.acos();
        let (sp, cp) = (self.sin_phi, self.cos_phi);
        let z2_in_3 = self.rx3_t.column(2).into_owned();
        let cos_z2_sw = reference.z2_ref.dot(&s) / (reference.z2_ref.norm() * l);
        let mut fits = false;
        let mut exceeds = true;
        for (th4, sign) in [(self.phi + beta, 1.0), (self.phi - beta, -1.0)] {
            let th4 = wrap_pi(th4);
            let Some(q4) = self.elbow_fit(th4, reference) else {
                continue;
            };
            fits = true;
            if !exceeds {
                continue; // only the reach of the other elbow is still needed
            }
            if (q4 - reference.q[3]).abs() > limit.limit + EXCEEDS_ANGLE_MARGIN {
                continue;
            }
            // cos, sin of φ ± β without trigonometry (the rounding is inside the margins)
            let (c4, s4) = (cp * cb - sign * sp * sb, sp * cb + sign * cp * sb);
            let rz4 = Matrix3::new(c4, -s4, 0.0, s4, c4, 0.0, 0.0, 0.0, 1.0);
            let v3 = rz4 * self.u + Vector3::new(0.0, 0.0, self.d4) - self.s3;
            if cosine_below(&(reference.r03 * v3), &s, limit.cos3) {
                continue;
            }
            let cos_wrist = 0.5 * (c4 * o.trace_cos + s4 * o.trace_sin + o.trace_const - 1.0);
            if cos_wrist < limit.cos6 {
                continue;
            }
            if cosine_below(&o.approach, &(rz4 * o.approach_ref), limit.cos5) {
                continue;
            }
            let cos_gamma = z2_in_3.dot(&v3) / (z2_in_3.norm() * v3.norm());
            if outside_band(cos_z2_sw, cos_gamma, limit) {
                continue;
            }
            exceeds = false;
        }
        fits.then_some(exceeds)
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

    /// `bound_exceeds` is `displacement_bound_at` compared with the limit, conservatively,
    /// and it decides most cells (not a test that always says "maybe").
    #[test]
    fn bound_exceeds_agrees_with_the_bound() {
        let m = RobotModel::default_herb();
        let mut rng = StdRng::seed_from_u64(11);
        let (mut decided, mut above) = (0, 0);
        for side in Side::BOTH {
            let arm = m.arm(side);
            let ik = IkSolver::new(arm).unwrap();
            for _ in 0..40 {
                let reference = random_q(&mut rng, arm);
                let r = ik.bound_reference(&reference);
                let hand = arm.hand_frame_unchecked(&random_q(&mut rng, arm));
                let o = ik.bound_orientation(&hand.r, &r);
                for _ in 0..200 {
                    let p = hand.p
                        + Vector3::new(
                            rng.random_range(-0.5..0.5),
                            rng.random_range(-0.5..0.5),
                            rng.random_range(-0.5..0.5),
                        );
                    let limit = rng.random_range(0.0..1.2);
                    let b = ik.displacement_bound_at(&o, &p, &r);
                    let e = ik.bound_exceeds(&o, &p, &r, &BoundLimit::new(limit));
                    assert_eq!(b.is_none(), e.is_none(), "reach differs at {p:?}");
                    if let (Some(b), Some(e)) = (b, e) {
                        if e {
                            assert!(b > limit, "said above {limit}, bound {b}");
                            decided += 1;
                        }
                        above += usize::from(b > limit);
                    }
                }
            }
        }
        assert!(
            above > 1000 && decided * 10 > above * 7,
            "{decided} of {above}"
        );
    }
}
