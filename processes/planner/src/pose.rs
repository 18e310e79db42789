//! The optimisation variable: a hand pose `x = (roll, pitch, yaw, X, Y, Z)` in the torso frame
//! (rad, m), with the URDF convention of the robot crate, `R = Rz(yaw) Ry(pitch) Rx(roll)`.

use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};

/// A candidate pose of the giving hand: roll, pitch, yaw (rad), X, Y, Z (m).
pub type PoseVector = [f64; 6];

/// Rotation matrix of the angles of `x`.
pub fn rotation_of(x: &PoseVector) -> Matrix3<f64> {
    *Rotation3::from_euler_angles(x[0], x[1], x[2]).matrix()
}

/// Position of `x`.
pub fn position_of(x: &PoseVector) -> Vector3<f64> {
    Vector3::new(x[3], x[4], x[5])
}

/// `x` as an isometry (what the IK takes).
pub fn isometry_of(x: &PoseVector) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(x[3], x[4], x[5]),
        UnitQuaternion::from_euler_angles(x[0], x[1], x[2]),
    )
}

/// The pose vector of a rotation and a position (pitch in [−π/2, π/2]).
pub fn pose_vector(rotation: &Matrix3<f64>, position: &Vector3<f64>) -> PoseVector {
    let (r, p, y) = Rotation3::from_matrix_unchecked(*rotation).euler_angles();
    [r, p, y, position.x, position.y, position.z]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pose_vector_roundtrips_and_matches_the_robot_convention() {
        let x = [0.3, -0.7, 2.1, 0.5, -0.2, 0.9];
        let back = pose_vector(&rotation_of(&x), &position_of(&x));
        for i in 0..6 {
            assert!((back[i] - x[i]).abs() < 1e-12, "{i}: {back:?}");
        }
        let robot = robot::math::pose_from_xyz_rpy([x[3], x[4], x[5]], [x[0], x[1], x[2]]);
        let (dp, dr) = robot::math::pose_error(&robot, &isometry_of(&x));
        assert!(dp < 1e-15 && dr < 1e-12);
        let m = isometry_of(&x).rotation.to_rotation_matrix();
        assert!((m.matrix() - rotation_of(&x)).norm() < 1e-12);
    }
}
