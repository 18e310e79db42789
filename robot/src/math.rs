//! Small rigid-transform helpers: a rotation-matrix frame for the hot loops, conversions to and
//! from `Isometry3`, pose errors and validation.

use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};

/// A rigid transform stored as rotation matrix and translation (cheaper to chain than
/// quaternions in forward kinematics).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Frame {
    /// Rotation (columns are the frame's axes in the parent frame).
    pub r: Matrix3<f64>,
    /// Origin in the parent frame.
    pub p: Vector3<f64>,
}

impl Frame {
    /// The identity transform.
    pub fn identity() -> Self {
        Self {
            r: Matrix3::identity(),
            p: Vector3::zeros(),
        }
    }

    /// `self * other`.
    #[inline(always)]
    pub fn mul(&self, other: &Frame) -> Frame {
        Frame {
            r: self.r * other.r,
            p: self.r * other.p + self.p,
        }
    }

    /// Inverse transform.
    #[inline]
    pub fn inverse(&self) -> Frame {
        let rt = self.r.transpose();
        Frame {
            r: rt,
            p: -(rt * self.p),
        }
    }

    /// Transform a point.
    #[inline(always)]
    pub fn transform_point(&self, v: &Vector3<f64>) -> Vector3<f64> {
        self.r * v + self.p
    }

    /// From an isometry.
    pub fn from_isometry(iso: &Isometry3<f64>) -> Self {
        Self {
            r: *iso.rotation.to_rotation_matrix().matrix(),
            p: iso.translation.vector,
        }
    }

    /// To an isometry (re-orthonormalised through the quaternion conversion).
    pub fn to_isometry(&self) -> Isometry3<f64> {
        let rot = Rotation3::from_matrix_unchecked(self.r);
        Isometry3::from_parts(
            Translation3::from(self.p),
            UnitQuaternion::from_rotation_matrix(&rot),
        )
    }
}

/// URDF-style pose from `xyz` and fixed-axis roll-pitch-yaw: `R = Rz(yaw) Ry(pitch) Rx(roll)`.
pub fn pose_from_xyz_rpy(xyz: [f64; 3], rpy: [f64; 3]) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(xyz[0], xyz[1], xyz[2]),
        UnitQuaternion::from_euler_angles(rpy[0], rpy[1], rpy[2]),
    )
}

/// Angle of the rotation `a⁻¹ b` (rad), robust near 0 and π.
pub fn rotation_angle_between(a: &Matrix3<f64>, b: &Matrix3<f64>) -> f64 {
    let d = a.transpose() * b;
    // axis * 2 sin(theta) from the skew part, cos(theta) from the trace
    let sx = d[(2, 1)] - d[(1, 2)];
    let sy = d[(0, 2)] - d[(2, 0)];
    let sz = d[(1, 0)] - d[(0, 1)];
    let s = 0.5 * (sx * sx + sy * sy + sz * sz).sqrt();
    let c = 0.5 * (d[(0, 0)] + d[(1, 1)] + d[(2, 2)] - 1.0);
    s.atan2(c)
}

/// Position error (m) and rotation error (rad) between two poses.
pub fn pose_error(a: &Isometry3<f64>, b: &Isometry3<f64>) -> (f64, f64) {
    let dp = (a.translation.vector - b.translation.vector).norm();
    let dr = a.rotation.angle_to(&b.rotation);
    (dp, dr)
}

/// Position error (m) and rotation error (rad) between two frames.
pub fn frame_error(a: &Frame, b: &Frame) -> (f64, f64) {
    ((a.p - b.p).norm(), rotation_angle_between(&a.r, &b.r))
}

/// Whether every component of the pose is finite and the quaternion has unit norm (1e-6).
pub fn pose_is_valid(pose: &Isometry3<f64>) -> Result<(), &'static str> {
    let t = &pose.translation.vector;
    if !t.iter().all(|v| v.is_finite()) {
        return Err("translation is not finite");
    }
    let q = pose.rotation.as_ref().coords;
    if !q.iter().all(|v| v.is_finite()) {
        return Err("rotation is not finite");
    }
    if (q.norm() - 1.0).abs() > 1e-6 {
        return Err("rotation quaternion is not unit");
    }
    Ok(())
}

/// Wrap an angle to (-π, π].
#[inline]
pub fn wrap_pi(a: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    // the IK's angles are sums of a few angles in (−π, π]: a step or two, no fmod
    let mut x = if a.abs() < 2.0 * TAU { a } else { a % TAU };
    for _ in 0..2 {
        if x <= -PI {
            x += TAU;
        } else if x > PI {
            x -= TAU;
        }
    }
    x
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    #[test]
    fn rpy_is_urdf_convention() {
        // URDF: R = Rz(y) Ry(p) Rx(r)
        let p = pose_from_xyz_rpy([1.0, 2.0, 3.0], [0.1, 0.2, 0.3]);
        let expect = Rotation3::from_axis_angle(&Vector3::z_axis(), 0.3)
            * Rotation3::from_axis_angle(&Vector3::y_axis(), 0.2)
            * Rotation3::from_axis_angle(&Vector3::x_axis(), 0.1);
        let got = p.rotation.to_rotation_matrix();
        assert!((got.matrix() - expect.matrix()).norm() < 1e-12);
        assert_eq!(p.translation.vector, Vector3::new(1.0, 2.0, 3.0));
    }

    #[test]
    fn rotation_angle_is_accurate_at_small_and_large_angles() {
        for &ang in &[1e-9, 1e-6, 0.5, PI - 1e-7, PI] {
            let r = Rotation3::from_axis_angle(&Vector3::y_axis(), ang);
            let got = rotation_angle_between(&Matrix3::identity(), r.matrix());
            assert!((got - ang).abs() < 1e-12, "{ang} -> {got}");
        }
    }

    #[test]
    fn frame_roundtrip_and_inverse() {
        let iso = pose_from_xyz_rpy([0.3, -0.2, 0.9], [0.4, -1.1, 2.5]);
        let f = Frame::from_isometry(&iso);
        let (dp, dr) = pose_error(&f.to_isometry(), &iso);
        assert!(dp < 1e-15 && dr < 1e-12);
        let id = f.mul(&f.inverse());
        assert!((id.r - Matrix3::identity()).norm() < 1e-14 && id.p.norm() < 1e-14);
    }

    #[test]
    fn wrap_pi_range() {
        assert!((wrap_pi(3.0 * PI) - PI).abs() < 1e-12);
        assert!((wrap_pi(-3.0 * PI) - PI).abs() < 1e-12);
        assert!((wrap_pi(0.5) - 0.5).abs() < 1e-15);
        assert!((wrap_pi(-0.5 - 2.0 * PI) + 0.5).abs() < 1e-12);
    }

    #[test]
    fn invalid_poses_are_reported() {
        let mut p = Isometry3::identity();
        p.translation.vector.x = f64::NAN;
        assert!(pose_is_valid(&p).is_err());
        assert!(pose_is_valid(&Isometry3::identity()).is_ok());
    }
}
