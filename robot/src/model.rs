//! [`RobotModel`]: the validated robot (two arms, torso, table, collision envelopes).

use std::path::Path;

use crate::arm::{ArmModel, DOF, DhParams, JointVector, Side};
use crate::collision::CollisionModel;
use crate::config::{ArmConfig, RobotConfig};
use crate::error::{ConfigError, JointError, ModelError};
use crate::math::{pose_from_xyz_rpy, wrap_pi};

/// The robot: two WAM arms with hands on a static torso, a table, collision envelopes.
#[derive(Debug, Clone)]
pub struct RobotModel {
    config: RobotConfig,
    arms: [ArmModel; 2],
    collision: CollisionModel,
}

fn arm_from_config(side: Side, c: &ArmConfig) -> ArmModel {
    let dh: [DhParams; DOF] = std::array::from_fn(|i| {
        DhParams::new(c.dh_a[i], c.dh_alpha[i], c.dh_d[i], c.dh_theta_offset[i])
    });
    ArmModel::from_parts(
        side,
        dh,
        c.lower,
        c.upper,
        c.max_velocity,
        c.max_acceleration,
        c.home,
        pose_from_xyz_rpy(c.mount.xyz, c.mount.rpy),
        pose_from_xyz_rpy(c.tool.xyz, c.tool.rpy),
    )
}

impl RobotModel {
    /// Build from a configuration (validated here).
    pub fn from_config(config: RobotConfig) -> Result<Self, ModelError> {
        config.validate()?;
        let arms = [
            arm_from_config(Side::Right, &config.right),
            arm_from_config(Side::Left, &config.left),
        ];
        let mut collision = CollisionModel::from_config(&config)?;
        collision.attach_wrist_shapes(&arms);
        Ok(Self {
            config,
            arms,
            collision,
        })
    }

    /// Load `config/robot.toml` (or another file).
    pub fn from_toml_file(path: impl AsRef<Path>) -> Result<Self, ConfigError> {
        let path = path.as_ref();
        let cfg = RobotConfig::from_toml_file(path)?;
        Self::from_config(cfg).map_err(|source| ConfigError::Invalid {
            path: path.to_path_buf(),
            source,
        })
    }

    /// The HERB-like default robot (equal to the shipped `config/robot.toml`).
    pub fn default_herb() -> Self {
        match Self::from_config(RobotConfig::default_herb()) {
            Ok(m) => m,
            // the defaults are validated by the crate's tests
            Err(e) => unreachable!("default robot config is invalid: {e}"),
        }
    }

    /// The configuration the model was built from.
    pub fn config(&self) -> &RobotConfig {
        &self.config
    }

    /// One arm.
    pub fn arm(&self, side: impl Into<Side>) -> &ArmModel {
        let side = side.into();
        &self.arms[side.index()]
    }

    /// Both arms, right first.
    pub fn arms(&self) -> &[ArmModel; 2] {
        &self.arms
    }

    /// Collision envelopes.
    pub fn collision(&self) -> &CollisionModel {
        &self.collision
    }

    /// Inverse kinematics of one arm for a hand pose in the torso frame: the solution within
    /// the limits nearest `reference` (see [`crate::ik`]).
    pub fn solve_ik(
        &self,
        side: Side,
        target: &nalgebra::Isometry3<f64>,
        reference: &JointVector,
        opts: &crate::ik::IkOptions,
    ) -> Result<crate::ik::IkSolution, crate::ik::IkError> {
        crate::ik::solve(self.arm(side), target, reference, opts)
    }

    /// Execution time (s) of both arms moving at once, each on its own straight joint-space
    /// line (the slower arm decides).
    pub fn dual_move_time(
        &self,
        right: (&JointVector, &JointVector),
        left: (&JointVector, &JointVector),
    ) -> Result<f64, crate::timing::TimingError> {
        let tr = crate::timing::move_time(self.arm(Side::Right), right.0, right.1)?;
        let tl = crate::timing::move_time(self.arm(Side::Left), left.0, left.1)?;
        Ok(tr.max(tl))
    }

    /// The configuration of the other arm that mirrors `q` of arm `from` across the torso's
    /// sagittal (x–z) plane.
    ///
    /// Both arms are mounted with the same rotation and their base y axes along the torso y
    /// axis, so mirroring `y → −y` in the base frame maps the DH joint values as
    /// `(q1, …, q7) → (−q1, q2, −q3, q4, −q5, q6, −q7)` (joints whose axis lies in the mirror
    /// plane change sign). The flange pose of the result is the mirror image of the original
    /// about the plane half-way between the two shoulders. Each joint is then moved by ±2π if
    /// that brings it into the other arm's limits (J5's range −4.76…1.24 rad is not symmetric:
    /// it mirrors to −1.24…4.76). The error names the joint that has no mirrored value within
    /// the limits.
    pub fn mirror_configuration(
        &self,
        from: Side,
        q: &JointVector,
    ) -> Result<JointVector, JointError> {
        self.arm(from).check_configuration(q)?;
        let to = self.arm(from.other());
        const SIGN: [f64; DOF] = [-1.0, 1.0, -1.0, 1.0, -1.0, 1.0, -1.0];
        let mut out = [0.0; DOF];
        for i in 0..DOF {
            let m = SIGN[i] * q[i];
            let candidates = [m, m - std::f64::consts::TAU, m + std::f64::consts::TAU];
            let pick = candidates
                .iter()
                .copied()
                .filter(|v| *v >= to.lower[i] && *v <= to.upper[i])
                .min_by(|a, b| (a - m).abs().total_cmp(&(b - m).abs()));
            match pick {
                Some(v) => out[i] = v,
                None => {
                    return Err(JointError::OutOfLimits {
                        side: to.side,
                        joint: i + 1,
                        value: wrap_pi(m),
                        lower: to.lower[i],
                        upper: to.upper[i],
                    });
                }
            }
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix3, Vector3};
    use rand::{RngExt, SeedableRng, rngs::StdRng};

    #[test]
    fn ik_and_dual_timing_through_the_model() {
        let m = RobotModel::default_herb();
        let (hr, hl) = (m.arm(Side::Right).home, m.arm(Side::Left).home);
        let pose = m.arm(Side::Left).fk(&hl).unwrap();
        let sol = m
            .solve_ik(Side::Left, &pose, &hl, &crate::ik::IkOptions::default())
            .unwrap();
        assert!((0..DOF).all(|i| (sol.q[i] - hl[i]).abs() < 1e-9));
        let mut r1 = hr;
        r1[0] += 0.3;
        let mut l1 = hl;
        l1[0] -= 1.0;
        let t = m.dual_move_time((&hr, &r1), (&hl, &l1)).unwrap();
        let tl = crate::timing::move_time(m.arm(Side::Left), &hl, &l1).unwrap();
        assert_eq!(t, tl);
        assert!(t > crate::timing::move_time(m.arm(Side::Right), &hr, &r1).unwrap());
    }

    #[test]
    fn shoulders_are_where_herb_has_them() {
        let m = RobotModel::default_herb();
        let r = m.arm(Side::Right).fk_flange(&[0.0; DOF]).unwrap();
        // at q = 0 the arm points along J1 = torso +x (forward) from the shoulder
        let expect = Vector3::new(0.351376 + 0.91, -0.190805, 0.912579);
        assert!((r.translation.vector - expect).norm() < 1e-12);
        let l = m.arm(Side::Left).mount.translation.vector;
        assert!((l - Vector3::new(0.351376, 0.215924, 0.912579)).norm() < 1e-15);
    }

    #[test]
    fn mirrored_configuration_mirrors_the_flange_and_respects_limits() {
        let m = RobotModel::default_herb();
        let right = m.arm(Side::Right);
        let left = m.arm(Side::Left);
        let y_mid = 0.5 * (right.mount.translation.y + left.mount.translation.y);
        let d = Matrix3::from_diagonal(&Vector3::new(1.0, -1.0, 1.0));
        let mut rng = StdRng::seed_from_u64(11);
        let mut mirrored = 0;
        let mut j5_rejected = 0;
        for _ in 0..500 {
            let q: JointVector =
                std::array::from_fn(|i| rng.random_range(right.lower[i]..=right.upper[i]));
            match m.mirror_configuration(Side::Right, &q) {
                Ok(ql) => {
                    left.check_configuration(&ql).unwrap();
                    let fr = right.mount_f.mul(&right.flange_in_base_unchecked(&q));
                    let fl = left.mount_f.mul(&left.flange_in_base_unchecked(&ql));
                    let mut p = fr.p;
                    p.y = 2.0 * y_mid - p.y;
                    assert!((fl.p - p).norm() < 1e-12);
                    // mirrored frame: conjugation by the reflection
                    assert!((fl.r - d * fr.r * d).norm() < 1e-12);
                    mirrored += 1;
                }
                Err(JointError::OutOfLimits { joint, .. }) => {
                    assert_eq!(joint, 5, "only J5 has an asymmetric range");
                    j5_rejected += 1;
                }
                Err(e) => panic!("{e}"),
            }
        }
        assert!(mirrored > 450, "{mirrored}");
        // the 0.28 rad of J5 that has no mirrored value: about 0.28/6 of the samples
        assert!(j5_rejected > 0 && j5_rejected < 60, "{j5_rejected}");
    }
}
