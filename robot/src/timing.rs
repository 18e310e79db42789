//! Trajectory timing: the time of a joint-space move under per-joint velocity and acceleration
//! limits, and sampled trajectories for the hardware adapter.
//!
//! A move from `q0` to `q1` follows the straight line `q(s) = q0 + s (q1 − q0)` in joint space
//! (the segment the planner checks for collisions), with `s(t)` a rest-to-rest trapezoidal
//! (or triangular) profile. The limits on `ṡ` and `s̈` are the tightest of the joints:
//! `ṡ ≤ min_i v_i / |Δ_i|`, `s̈ ≤ min_i a_i / |Δ_i|`, so every joint starts, cruises and stops
//! at the same instants (phase synchronisation) and the time is the minimum for that path.
//! This is the "true execution time" beside the paper's max-displacement proxy (eq. 5).

use serde::Serialize;

use crate::arm::{ArmModel, DOF, JointVector};
use crate::error::JointError;

/// Timing errors.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TimingError {
    /// A configuration is invalid.
    #[error(transparent)]
    Joint(#[from] JointError),
    /// The sampling period is not a positive finite number.
    #[error("sample period must be positive and finite, got {0} s")]
    BadPeriod(f64),
    /// A trajectory needs at least one waypoint.
    #[error("a trajectory needs at least one waypoint")]
    NoWaypoints,
}

/// Rest-to-rest trapezoidal profile of a scalar path parameter over distance 1.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ScalarProfile {
    /// Peak velocity of s (1/s).
    pub v_peak: f64,
    /// Acceleration of s (1/s²).
    pub accel: f64,
    /// Duration of the acceleration (and deceleration) phase (s).
    pub t_accel: f64,
    /// Duration of the cruise phase (s).
    pub t_cruise: f64,
}

impl ScalarProfile {
    /// Fastest profile covering s ∈ [0, 1] with |ṡ| ≤ v, |s̈| ≤ a.
    pub fn new(v: f64, a: f64) -> Self {
        if v * v / a >= 1.0 {
            // triangular: never reaches v
            let t_accel = (1.0 / a).sqrt();
            Self {
                v_peak: a * t_accel,
                accel: a,
                t_accel,
                t_cruise: 0.0,
            }
        } else {
            let t_accel = v / a;
            Self {
                v_peak: v,
                accel: a,
                t_accel,
                t_cruise: (1.0 - v * t_accel) / v,
            }
        }
    }

    /// Total duration (s).
    pub fn duration(&self) -> f64 {
        2.0 * self.t_accel + self.t_cruise
    }

    /// `(s, ṡ, s̈)` at time `t` (clamped to the profile).
    pub fn eval(&self, t: f64) -> (f64, f64, f64) {
        let (ta, tc, a, v) = (self.t_accel, self.t_cruise, self.accel, self.v_peak);
        let total = self.duration();
        if t <= 0.0 {
            (0.0, 0.0, 0.0)
        } else if t < ta {
            (0.5 * a * t * t, a * t, a)
        } else if t < ta + tc {
            (0.5 * a * ta * ta + v * (t - ta), v, 0.0)
        } else if t < total {
            let r = total - t;
            (1.0 - 0.5 * a * r * r, a * r, -a)
        } else {
            (1.0, 0.0, 0.0)
        }
    }
}

/// A timed straight-line joint move.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct JointMove {
    /// Start configuration.
    pub start: JointVector,
    /// Goal configuration.
    pub goal: JointVector,
    /// Profile of the path parameter; `None` for a zero-length move.
    pub profile: Option<ScalarProfile>,
}

/// One sample of a trajectory.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TrajectoryPoint {
    /// Time since the start (s).
    pub t: f64,
    /// Positions (rad).
    pub q: JointVector,
    /// Velocities (rad/s).
    pub qd: JointVector,
    /// Accelerations (rad/s²).
    pub qdd: JointVector,
}

impl JointMove {
    /// Time the move of `arm` from `start` to `goal` (both checked against the limits).
    pub fn plan(
        arm: &ArmModel,
        start: &JointVector,
        goal: &JointVector,
    ) -> Result<Self, TimingError> {
        arm.check_configuration(start)?;
        arm.check_configuration(goal)?;
        let mut v = f64::INFINITY;
        let mut a = f64::INFINITY;
        for i in 0..DOF {
            let d = (goal[i] - start[i]).abs();
            if d > 0.0 {
                v = v.min(arm.max_velocity[i] / d);
                a = a.min(arm.max_acceleration[i] / d);
            }
        }
        let profile = v.is_finite().then(|| ScalarProfile::new(v, a));
        Ok(Self {
            start: *start,
            goal: *goal,
            profile,
        })
    }

    /// Duration (s).
    pub fn duration(&self) -> f64 {
        self.profile.map_or(0.0, |p| p.duration())
    }

    /// State at time `t`.
    pub fn sample(&self, t: f64) -> TrajectoryPoint {
        let (s, sd, sdd) = self.profile.map_or((1.0, 0.0, 0.0), |p| p.eval(t));
        let mut out = TrajectoryPoint {
            t,
            q: self.goal,
            qd: [0.0; DOF],
            qdd: [0.0; DOF],
        };
        for i in 0..DOF {
            let d = self.goal[i] - self.start[i];
            out.q[i] = self.start[i] + s * d;
            out.qd[i] = sd * d;
            out.qdd[i] = sdd * d;
        }
        out
    }
}

/// Execution time (s) of a straight-line joint move (see the module docs).
pub fn move_time(
    arm: &ArmModel,
    start: &JointVector,
    goal: &JointVector,
) -> Result<f64, TimingError> {
    Ok(JointMove::plan(arm, start, goal)?.duration())
}

/// Lower bound (s): the slowest joint moving alone on its own trapezoid (no synchronisation).
pub fn per_joint_lower_bound(
    arm: &ArmModel,
    start: &JointVector,
    goal: &JointVector,
) -> Result<f64, TimingError> {
    arm.check_configuration(start)?;
    arm.check_configuration(goal)?;
    let mut t = 0.0f64;
    for i in 0..DOF {
        let d = (goal[i] - start[i]).abs();
        let (v, a) = (arm.max_velocity[i], arm.max_acceleration[i]);
        let ti = if d >= v * v / a {
            d / v + v / a
        } else {
            2.0 * (d / a).sqrt()
        };
        t = t.max(ti);
    }
    Ok(t)
}

/// The paper's proxy (eq. 5, one arm): the largest joint displacement (rad).
pub fn max_displacement(start: &JointVector, goal: &JointVector) -> f64 {
    (0..DOF)
        .map(|i| (goal[i] - start[i]).abs())
        .fold(0.0, f64::max)
}

/// A rest-to-rest trajectory through waypoints (the arm stops at each).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Trajectory {
    /// The segments in order.
    pub segments: Vec<JointMove>,
}

impl Trajectory {
    /// Time the segments between consecutive waypoints.
    pub fn through(arm: &ArmModel, waypoints: &[JointVector]) -> Result<Self, TimingError> {
        let first = waypoints.first().ok_or(TimingError::NoWaypoints)?;
        arm.check_configuration(first)?;
        let segments = waypoints
            .windows(2)
            .map(|w| JointMove::plan(arm, &w[0], &w[1]))
            .collect::<Result<Vec<_>, _>>()?;
        let segments = if segments.is_empty() {
            vec![JointMove {
                start: *first,
                goal: *first,
                profile: None,
            }]
        } else {
            segments
        };
        Ok(Self { segments })
    }

    /// Total duration (s).
    pub fn duration(&self) -> f64 {
        self.segments.iter().map(|s| s.duration()).sum()
    }

    /// State at time `t`.
    pub fn sample_at(&self, t: f64) -> TrajectoryPoint {
        let mut t0 = 0.0;
        for (k, s) in self.segments.iter().enumerate() {
            let d = s.duration();
            if t < t0 + d || k + 1 == self.segments.len() {
                let mut p = s.sample(t - t0);
                p.t = t;
                return p;
            }
            t0 += d;
        }
        unreachable!("a trajectory has at least one segment")
    }

    /// Samples every `period` seconds from 0, the last one exactly at the end: at rest on the
    /// last goal, bit for bit (`start + 1·(goal − start)` may round off it).
    pub fn sample(&self, period: f64) -> Result<Vec<TrajectoryPoint>, TimingError> {
        if !(period.is_finite() && period > 0.0) {
            return Err(TimingError::BadPeriod(period));
        }
        let total = self.duration();
        let n = (total / period).floor() as usize;
        let mut out: Vec<TrajectoryPoint> =
            (0..=n).map(|k| self.sample_at(k as f64 * period)).collect();
        if out.last().is_none_or(|p| p.t < total - 1e-12) {
            out.push(self.sample_at(total));
        }
        if let (Some(last), Some(seg)) = (out.last_mut(), self.segments.last()) {
            *last = TrajectoryPoint {
                t: last.t,
                q: seg.goal,
                qd: [0.0; DOF],
                qdd: [0.0; DOF],
            };
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::arm::Side;
    use crate::model::RobotModel;

    #[test]
    fn single_joint_trapezoid_matches_closed_form() {
        let m = RobotModel::default_herb();
        let arm = m.arm(Side::Right);
        let a = arm.home;
        let mut b = a;
        b[0] += 1.0; // J1: v = 0.75, a = 0.5 → v²/a = 1.125 > 1: triangular, T = 2 sqrt(1/0.5)
        let t = move_time(arm, &a, &b).unwrap();
        assert!((t - 2.0 * 2f64.sqrt()).abs() < 1e-12, "{t}");
        let mut c = a;
        c[0] = -2.5;
        c[1] = 1.4; // unchanged
        let d = (c[0] - a[0]).abs(); // 2.5 ≥ 1.125: trapezoid
        let t = move_time(arm, &a, &c).unwrap();
        assert!((t - (d / 0.75 + 0.75 / 0.5)).abs() < 1e-12, "{t}");
        assert!((per_joint_lower_bound(arm, &a, &c).unwrap() - t).abs() < 1e-12);
    }

    #[test]
    fn synchronised_move_respects_every_limit_and_ends_at_goal() {
        let m = RobotModel::default_herb();
        let arm = m.arm(Side::Left);
        let a = [0.5, -1.0, 2.0, 0.0, -3.0, 1.0, -2.0];
        let b = [-1.0, 1.5, -2.0, 2.5, 1.0, -1.2, 2.5];
        let mv = JointMove::plan(arm, &a, &b).unwrap();
        let traj = Trajectory {
            segments: vec![mv.clone()],
        };
        let pts = traj.sample(0.002).unwrap();
        let last = pts.last().unwrap();
        assert!((last.t - mv.duration()).abs() < 1e-12);
        for i in 0..DOF {
            assert!((last.q[i] - b[i]).abs() < 1e-12);
            assert!(last.qd[i].abs() < 1e-12);
        }
        let mut vmax = [0.0f64; DOF];
        for p in &pts {
            for i in 0..DOF {
                assert!(p.qd[i].abs() <= arm.max_velocity[i] * (1.0 + 1e-9));
                assert!(p.qdd[i].abs() <= arm.max_acceleration[i] * (1.0 + 1e-9));
                vmax[i] = vmax[i].max(p.qd[i].abs() / arm.max_velocity[i]);
                // on the straight line
                let s = (p.q[0] - a[0]) / (b[0] - a[0]);
                assert!((p.q[i] - (a[i] + s * (b[i] - a[i]))).abs() < 1e-9);
            }
        }
        // the synchronised time is at least the unsynchronised lower bound
        assert!(mv.duration() >= per_joint_lower_bound(arm, &a, &b).unwrap() - 1e-12);
        // positions integrate the velocities (finite differences)
        for w in pts.windows(2).take(500) {
            let dt = w[1].t - w[0].t;
            for i in 0..DOF {
                let fd = (w[1].q[i] - w[0].q[i]) / dt;
                let mid = 0.5 * (w[1].qd[i] + w[0].qd[i]);
                assert!((fd - mid).abs() < 1e-6, "{fd} {mid}");
            }
        }
    }

    #[test]
    fn zero_move_and_bad_inputs() {
        let m = RobotModel::default_herb();
        let arm = m.arm(Side::Right);
        assert_eq!(move_time(arm, &arm.home, &arm.home).unwrap(), 0.0);
        let mut bad = arm.home;
        bad[6] = 3.5;
        let e = move_time(arm, &arm.home, &bad).unwrap_err();
        assert!(e.to_string().contains("joint 7"), "{e}");
        let tr = Trajectory::through(arm, &[arm.home]).unwrap();
        assert_eq!(tr.duration(), 0.0);
        assert_eq!(tr.sample(0.01).unwrap().len(), 1);
        assert!(matches!(tr.sample(0.0), Err(TimingError::BadPeriod(_))));
        assert!(matches!(
            Trajectory::through(arm, &[]),
            Err(TimingError::NoWaypoints)
        ));
        assert!(
            (max_displacement(&[0.0; 7], &[0.1, -0.5, 0.2, 0.0, 0.0, 0.0, 0.0]) - 0.5).abs()
                < 1e-15
        );
    }

    #[test]
    fn multi_segment_trajectory_is_continuous_and_stops_at_waypoints() {
        let m = RobotModel::default_herb();
        let arm = m.arm(Side::Right);
        let w0 = arm.home;
        let mut w1 = w0;
        w1[2] = 1.0;
        let mut w2 = w1;
        w2[5] = -1.0;
        let tr = Trajectory::through(arm, &[w0, w1, w2]).unwrap();
        let t1 = tr.segments[0].duration();
        let p = tr.sample_at(t1);
        for i in 0..DOF {
            assert!((p.q[i] - w1[i]).abs() < 1e-12 && p.qd[i].abs() < 1e-12);
        }
        assert!((tr.duration() - t1 - tr.segments[1].duration()).abs() < 1e-12);
    }
}
