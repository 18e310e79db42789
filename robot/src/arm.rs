//! One Barrett WAM arm: DH table, joint limits, mount on the torso, tool (hand) transform and
//! forward kinematics.
//!
//! DH convention: standard (distal) Denavit–Hartenberg as in Barrett's WAM manual,
//! `T_i = Rz(q_i + θ_i) · Tz(d_i) · Tx(a_i) · Rx(α_i)`. Frame 0 (`arm_base_<side>`) is at the
//! shoulder (intersection of J1 and J2), frame 7 is the wrist flange (tool plate). The hand frame
//! is `flange · tool`.

use std::fmt;

use nalgebra::{Isometry3, Matrix3, Matrix6x1, SMatrix, Vector3};
use serde::{Deserialize, Serialize};

use crate::error::JointError;
use crate::math::Frame;

/// Number of arm joints (the wire types' [`shared_types::ARM_DOF`]).
pub const DOF: usize = shared_types::ARM_DOF;

/// A joint configuration (rad), joint 1 first: the wire type's, one definition everywhere.
pub use shared_types::JointVector;

/// Which arm.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Side {
    /// The right arm (torso −y side).
    Right,
    /// The left arm (torso +y side).
    Left,
}

impl From<shared_types::ArmId> for Side {
    fn from(a: shared_types::ArmId) -> Side {
        match a {
            shared_types::ArmId::Right => Side::Right,
            shared_types::ArmId::Left => Side::Left,
        }
    }
}

impl From<Side> for shared_types::ArmId {
    fn from(s: Side) -> shared_types::ArmId {
        match s {
            Side::Right => shared_types::ArmId::Right,
            Side::Left => shared_types::ArmId::Left,
        }
    }
}

impl Side {
    /// Both sides, right first.
    pub const BOTH: [Side; 2] = [Side::Right, Side::Left];

    /// The other arm.
    pub fn other(self) -> Side {
        match self {
            Side::Right => Side::Left,
            Side::Left => Side::Right,
        }
    }

    /// `right` or `left`.
    pub fn as_str(self) -> &'static str {
        match self {
            Side::Right => "right",
            Side::Left => "left",
        }
    }

    /// Index 0 (right) or 1 (left).
    pub fn index(self) -> usize {
        match self {
            Side::Right => 0,
            Side::Left => 1,
        }
    }
}

impl fmt::Display for Side {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// One row of the standard DH table.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DhParams {
    /// Link length a (m).
    pub a: f64,
    /// Link twist α (rad).
    pub alpha: f64,
    /// Link offset d (m).
    pub d: f64,
    /// Constant added to the joint value: θ = q + theta_offset (rad).
    pub theta_offset: f64,
    pub(crate) ca: f64,
    pub(crate) sa: f64,
}

impl DhParams {
    /// A DH row.
    pub fn new(a: f64, alpha: f64, d: f64, theta_offset: f64) -> Self {
        Self {
            a,
            alpha,
            d,
            theta_offset,
            ca: alpha.cos(),
            sa: alpha.sin(),
        }
    }

    /// `Rz(θ) Tz(d) Tx(a) Rx(α)` for the joint value `q`.
    #[inline(always)]
    pub fn transform(&self, q: f64) -> Frame {
        let (st, ct) = (q + self.theta_offset).sin_cos();
        self.transform_cs(ct, st)
    }

    /// The DH transform from cos and sin of θ.
    #[inline(always)]
    pub fn transform_cs(&self, ct: f64, st: f64) -> Frame {
        let (ca, sa) = (self.ca, self.sa);
        Frame {
            r: Matrix3::new(ct, -st * ca, st * sa, st, ct * ca, -ct * sa, 0.0, sa, ca),
            p: Vector3::new(self.a * ct, self.a * st, self.d),
        }
    }

    /// `parent · T_i(q)` without forming `T_i`: with `u = c x + s y`, `v = −s x + c y` (x, y, z
    /// the parent's axes), the child's axes are `u`, `cα v + sα z`, `−sα v + cα z` and its
    /// origin is `p + a u + d z`.
    #[inline(always)]
    pub fn chain(&self, parent: &Frame, q: f64) -> Frame {
        let (st, ct) = (q + self.theta_offset).sin_cos();
        let x = parent.r.column(0);
        let y = parent.r.column(1);
        let z = parent.r.column(2);
        let u = x * ct + y * st;
        let v = y * ct - x * st;
        let ny = v * self.ca + z * self.sa;
        let nz = z * self.ca - v * self.sa;
        let p = parent.p + u * self.a + z * self.d;
        Frame {
            r: Matrix3::from_columns(&[u, ny, nz]),
            p,
        }
    }

    /// The constant part `Tz(d) Tx(a) Rx(α)` (the transform at θ = 0).
    pub fn static_part(&self) -> Frame {
        self.transform_cs(1.0, 0.0)
    }
}

/// One arm of the robot, validated (see [`crate::config`]). Build it through
/// [`crate::RobotModel`]; the fields are for reading (the cached frames are not updated if a
/// copy is modified).
#[derive(Debug, Clone)]
pub struct ArmModel {
    /// Which arm.
    pub side: Side,
    /// DH table, joint 1 first.
    pub dh: [DhParams; DOF],
    /// Lower joint limits (rad).
    pub lower: JointVector,
    /// Upper joint limits (rad).
    pub upper: JointVector,
    /// Joint velocity limits (rad/s).
    pub max_velocity: JointVector,
    /// Joint acceleration limits (rad/s²).
    pub max_acceleration: JointVector,
    /// Home configuration (rad).
    pub home: JointVector,
    /// Pose of `arm_base_<side>` (DH frame 0) in `torso`.
    pub mount: Isometry3<f64>,
    /// Pose of `hand_<side>` (grasp centre, palm frame) in the flange frame (DH frame 7).
    pub tool: Isometry3<f64>,
    pub(crate) mount_f: Frame,
    pub(crate) mount_inv_f: Frame,
    pub(crate) tool_f: Frame,
    pub(crate) tool_inv_f: Frame,
}

/// Frames of one arm in the torso frame: DH frames 0..=7 and the hand frame (index 8).
pub type LinkFrames = [Frame; DOF + 2];

impl ArmModel {
    /// Build an arm from already validated parts (see [`crate::config::ArmConfig`]).
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn from_parts(
        side: Side,
        dh: [DhParams; DOF],
        lower: JointVector,
        upper: JointVector,
        max_velocity: JointVector,
        max_acceleration: JointVector,
        home: JointVector,
        mount: Isometry3<f64>,
        tool: Isometry3<f64>,
    ) -> Self {
        let mount_f = Frame::from_isometry(&mount);
        let tool_f = Frame::from_isometry(&tool);
        Self {
            side,
            dh,
            lower,
            upper,
            max_velocity,
            max_acceleration,
            home,
            mount,
            tool,
            mount_f,
            mount_inv_f: mount_f.inverse(),
            tool_f,
            tool_inv_f: tool_f.inverse(),
        }
    }

    /// The configuration in the middle of the joint limits.
    pub fn mid_limits(&self) -> JointVector {
        std::array::from_fn(|i| 0.5 * (self.lower[i] + self.upper[i]))
    }

    /// Check that every joint value is finite and within the limits.
    pub fn check_configuration(&self, q: &JointVector) -> Result<(), JointError> {
        for i in 0..DOF {
            let v = q[i];
            if !v.is_finite() {
                return Err(JointError::NotFinite {
                    side: self.side,
                    joint: i + 1,
                    value: v,
                });
            }
            if v < self.lower[i] || v > self.upper[i] {
                return Err(JointError::OutOfLimits {
                    side: self.side,
                    joint: i + 1,
                    value: v,
                    lower: self.lower[i],
                    upper: self.upper[i],
                });
            }
        }
        Ok(())
    }

    /// Whether `q` is within limits (no allocation, no error value).
    #[inline]
    pub fn within_limits(&self, q: &JointVector) -> bool {
        (0..DOF).all(|i| q[i] >= self.lower[i] && q[i] <= self.upper[i])
    }

    /// Flange (DH frame 7) in the arm base frame, without checks.
    #[inline]
    pub fn flange_in_base_unchecked(&self, q: &JointVector) -> Frame {
        let mut t = self.dh[0].transform(q[0]);
        for i in 1..DOF {
            t = self.dh[i].chain(&t, q[i]);
        }
        t
    }

    /// Hand frame in the torso frame, without checks (hot loops, benches).
    #[inline]
    pub fn hand_frame_unchecked(&self, q: &JointVector) -> Frame {
        let mut t = self.mount_f;
        for i in 0..DOF {
            t = self.dh[i].chain(&t, q[i]);
        }
        t.mul(&self.tool_f)
    }

    /// Forward kinematics: the hand pose (`hand_<side>`) in the torso frame. Errors name the
    /// joint that is not finite or outside its limits.
    pub fn fk(&self, q: &JointVector) -> Result<Isometry3<f64>, JointError> {
        self.check_configuration(q)?;
        Ok(self.hand_frame_unchecked(q).to_isometry())
    }

    /// Forward kinematics of the flange (DH frame 7) in the torso frame.
    pub fn fk_flange(&self, q: &JointVector) -> Result<Isometry3<f64>, JointError> {
        self.check_configuration(q)?;
        Ok(self
            .mount_f
            .mul(&self.flange_in_base_unchecked(q))
            .to_isometry())
    }

    /// All frames in the torso frame: DH frames 0..=7 then the hand frame, without checks.
    pub fn link_frames_unchecked(&self, q: &JointVector) -> LinkFrames {
        let mut out = [self.mount_f; DOF + 2];
        for i in 0..DOF {
            out[i + 1] = self.dh[i].chain(&out[i], q[i]);
        }
        out[DOF + 1] = out[DOF].mul(&self.tool_f);
        out
    }

    /// All frames in the torso frame (checked).
    pub fn link_frames(&self, q: &JointVector) -> Result<LinkFrames, JointError> {
        self.check_configuration(q)?;
        Ok(self.link_frames_unchecked(q))
    }

    /// Geometric Jacobian (6×7, rows: linear then angular velocity) of the hand frame origin,
    /// expressed in the torso frame.
    pub fn jacobian_unchecked(&self, q: &JointVector) -> SMatrix<f64, 6, DOF> {
        let frames = self.link_frames_unchecked(q);
        let p_end = frames[DOF + 1].p;
        let mut j = SMatrix::<f64, 6, DOF>::zeros();
        for i in 0..DOF {
            // joint i+1 rotates about z of frame i
            let z = frames[i].r.column(2).into_owned();
            let lin = z.cross(&(p_end - frames[i].p));
            let col = Matrix6x1::new(lin.x, lin.y, lin.z, z.x, z.y, z.z);
            j.set_column(i, &col);
        }
        j
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::rotation_angle_between;
    use crate::model::RobotModel;
    use rand::{RngExt, SeedableRng, rngs::StdRng};

    fn random_q(arm: &ArmModel, rng: &mut StdRng) -> JointVector {
        std::array::from_fn(|i| rng.random_range(arm.lower[i]..=arm.upper[i]))
    }

    #[test]
    fn zero_configuration_is_straight_along_j1_axis() {
        // WAM manual: at q = 0 the arm is straight, the flange lies on the J1 axis at
        // 0.55 + 0.3 + 0.06 m from the shoulder (the ±0.045 elbow offsets cancel).
        let m = RobotModel::default_herb();
        let f = m.arm(Side::Right).flange_in_base_unchecked(&[0.0; DOF]);
        assert!(
            (f.p - Vector3::new(0.0, 0.0, 0.91)).norm() < 1e-12,
            "{}",
            f.p
        );
        assert!((f.r - Matrix3::identity()).norm() < 1e-12);
    }

    #[test]
    fn elbow_at_right_angle_matches_hand_computation() {
        // q4 = π/2: forearm perpendicular to the upper arm. Hand-computed from the DH table:
        // elbow frame origin (0.045, 0, 0.55); W = origin + Rz(π/2)·(−0.045, −0.3, 0) in the
        // elbow plane; flange 0.06 further along the forearm.
        let m = RobotModel::default_herb();
        let mut q = [0.0; DOF];
        q[3] = std::f64::consts::FRAC_PI_2;
        let f = m.arm(Side::Right).flange_in_base_unchecked(&q);
        // in frame 0: frame 3 has x3 = x0, y3 = -z0 ... evaluate numerically from the chain of
        // single transforms to cross-check the fused product
        let mut t = Frame::identity();
        for i in 0..DOF {
            t = t.mul(&m.arm(Side::Right).dh[i].transform(q[i]));
        }
        assert!((t.p - f.p).norm() < 1e-15);
        // wrist + flange along +x0 by 0.36, height 0.55 + 0.045
        assert!(
            (f.p - Vector3::new(0.36 + 0.045, 0.0, 0.55 + 0.045)).norm() < 1e-12,
            "{}",
            f.p
        );
    }

    #[test]
    fn fused_chain_step_equals_matrix_product() {
        let m = RobotModel::default_herb();
        let arm = m.arm(Side::Right);
        let parent = crate::math::Frame::from_isometry(&arm.mount);
        for (i, q) in [0.3, -1.2, 2.0, 0.7, -3.0, 1.1, -0.4].iter().enumerate() {
            let a = arm.dh[i].chain(&parent, *q);
            let b = parent.mul(&arm.dh[i].transform(*q));
            assert!((a.r - b.r).norm() < 1e-15 && (a.p - b.p).norm() < 1e-15);
        }
    }

    #[test]
    fn fk_rejects_nan_and_out_of_limit_configurations() {
        let m = RobotModel::default_herb();
        let arm = m.arm(Side::Left);
        let mut q = arm.home;
        q[4] = f64::NAN;
        match arm.fk(&q) {
            Err(JointError::NotFinite {
                joint: 5,
                side: Side::Left,
                ..
            }) => {}
            other => panic!("expected NotFinite on joint 5, got {other:?}"),
        }
        let mut q = arm.home;
        q[3] = 3.2;
        let err = arm.fk(&q).unwrap_err();
        assert!(
            matches!(err, JointError::OutOfLimits { joint: 4, .. }),
            "{err}"
        );
        assert!(err.to_string().contains("joint 4"), "{err}");
    }

    #[test]
    fn jacobian_matches_finite_differences() {
        let m = RobotModel::default_herb();
        let arm = m.arm(Side::Right);
        let mut rng = StdRng::seed_from_u64(7);
        for _ in 0..20 {
            let q = random_q(arm, &mut rng);
            let j = arm.jacobian_unchecked(&q);
            let f0 = arm.hand_frame_unchecked(&q);
            let h = 1e-7;
            for k in 0..DOF {
                let mut q1 = q;
                q1[k] += h;
                let f1 = arm.hand_frame_unchecked(&q1);
                let dp = (f1.p - f0.p) / h;
                for r in 0..3 {
                    assert!((dp[r] - j[(r, k)]).abs() < 1e-5);
                }
                let dang = rotation_angle_between(&f0.r, &f1.r) / h;
                let wnorm = Vector3::new(j[(3, k)], j[(4, k)], j[(5, k)]).norm();
                assert!((dang - wnorm).abs() < 1e-5);
            }
        }
    }

    #[test]
    fn link_frames_end_in_hand_frame() {
        let m = RobotModel::default_herb();
        let arm = m.arm(Side::Right);
        let mut rng = StdRng::seed_from_u64(3);
        let q = random_q(arm, &mut rng);
        let frames = arm.link_frames(&q).unwrap();
        let hand = arm.hand_frame_unchecked(&q);
        assert!((frames[8].p - hand.p).norm() < 1e-14);
        assert!((frames[8].r - hand.r).norm() < 1e-14);
        assert!((frames[0].p - arm.mount.translation.vector).norm() < 1e-15);
    }
}
