//! The simulated robot: both WAMs, both BarrettHands and one object, stepped on the time the
//! control loop gives (a simulated clock in tests), so a run is deterministic.
//!
//! * Joints track the set-points (velocity feed-forward, a 50 1/s position gain that never
//!   asks more than braking allows) under the velocity limits of the robot model
//!   (`config/robot.toml`) and its acceleration limits times `acceleration_headroom` (1.5: the
//!   motors can do more than the limits trajectories are timed with, enough to follow every
//!   set-point the control loop sends, which it clamps to 1.25 times the limits).
//! * A hand's closure moves towards its command at `1 / hand_close_time_s` per second; with the
//!   object between its fingers (its box within `grasp_reach_m` of the grasp centre) the
//!   fingers stop where they meet it: at closure `1 - w / hand_aperture_m`, `w` the object's
//!   width across the closing axis (the hand's y axis).
//! * A hand closing (commanded past half-way) whose fingers are on the object holds it: the object is attached to the hand
//!   (rigidly, where it was) and moves with it; handed over, it stays with the first holder
//!   until that one lets go, then goes with the other; when no hand holds it, it falls straight
//!   down onto the table (or the floor, off the table) and lies there. Let go within
//!   `PLACE_HEIGHT` of the surface below, it is *placed* there; from higher up it is *dropped*.

use super::Backend;
use crate::control::{ArmFeedback, Feedback, Setpoints};
use crate::settings::{SimObject, SimSettings};
use crate::track::DOF;
use nalgebra::{Matrix3, Vector3};
use robot::math::Frame;
use robot::{JointVector, RobotModel, Side};

/// Position gain of the simulated joint controllers (1/s).
const GAIN: f64 = 50.0;
/// Longest integration step (s).
const MAX_SUBSTEP: f64 = 1e-3;
/// An object let go at most this high (m) above the surface below is placed, not dropped.
pub const PLACE_HEIGHT: f64 = 0.02;

/// The simulated object.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObjectState {
    /// Half extents of the box (m).
    pub half_extents: Vector3<f64>,
    /// `torso <- object box`.
    pub pose: Frame,
    /// The hand it is attached to, with the object's pose in that hand's frame.
    pub attached: Option<(Side, Frame)>,
    /// Times it fell (was let go by every hand more than [`PLACE_HEIGHT`] above the surface).
    pub drops: u32,
    /// Times it was set down (let go by every hand at most [`PLACE_HEIGHT`] above it).
    pub placements: u32,
}

impl ObjectState {
    /// An object from the settings.
    pub fn new(o: &SimObject) -> Self {
        let (s, c) = o.yaw.sin_cos();
        ObjectState {
            half_extents: Vector3::from(o.half_extents),
            pose: Frame {
                r: Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0),
                p: Vector3::from(o.center),
            },
            attached: None,
            drops: 0,
            placements: 0,
        }
    }

    /// Half the object's extent along the torso direction `dir` (unit).
    fn half_width_along(&self, dir: &Vector3<f64>) -> f64 {
        (0..3)
            .map(|k| self.half_extents[k] * self.pose.r.column(k).dot(dir).abs())
            .sum()
    }

    /// Distance from the point `p` to the box (0 inside).
    fn distance_to(&self, p: &Vector3<f64>) -> f64 {
        let local = self.pose.r.transpose() * (p - self.pose.p);
        let mut outside = Vector3::zeros();
        for k in 0..3 {
            outside[k] = (local[k].abs() - self.half_extents[k]).max(0.0);
        }
        outside.norm()
    }
}

/// One simulated arm and hand.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimArm {
    /// Positions (rad).
    pub q: JointVector,
    /// Velocities (rad/s).
    pub qd: JointVector,
    /// Hand closure, 0 open .. 1 closed.
    pub hand: f64,
    /// Whether the fingers are on the object.
    pub holding: bool,
}

/// The simulated robot (see the module docs).
pub struct SimBackend {
    model: RobotModel,
    settings: SimSettings,
    arms: [SimArm; 2],
    setpoints: Setpoints,
    object: Option<ObjectState>,
    /// Table top height (m) and the table's box, if any.
    table: Option<robot::collision::OrientedBox>,
    last_ns: Option<u64>,
    /// While true the feedback is not refreshed (a stalled controller, for tests).
    pub feedback_paused: bool,
    stamp_ns: u64,
    steps: u64,
}

impl SimBackend {
    /// Both arms at home with open hands, the object (if any) where the settings put it.
    pub fn new(model: RobotModel, settings: SimSettings) -> Self {
        let arm = |s: Side| SimArm {
            q: model.arm(s).home,
            qd: [0.0; DOF],
            hand: 0.0,
            holding: false,
        };
        let arms = [arm(Side::Right), arm(Side::Left)];
        let table = model.collision().table().copied();
        SimBackend {
            object: settings.object.as_ref().map(ObjectState::new),
            model,
            settings,
            arms,
            setpoints: Setpoints::default(),
            table,
            last_ns: None,
            feedback_paused: false,
            stamp_ns: 0,
            steps: 0,
        }
    }

    /// The arms (right, left).
    pub fn arms(&self) -> &[SimArm; 2] {
        &self.arms
    }

    /// Puts arm `side` at `q`, at rest.
    pub fn set_arm(&mut self, side: Side, q: JointVector) {
        let a = &mut self.arms[side.index()];
        a.q = q;
        a.qd = [0.0; DOF];
    }

    /// Puts an object (a box of `half_extents`, posed `torso <- box`) in the scene, held by
    /// nothing.
    pub fn place_object(&mut self, half_extents: Vector3<f64>, pose: Frame) {
        self.object = Some(ObjectState {
            half_extents,
            pose,
            attached: None,
            drops: 0,
            placements: 0,
        });
    }

    /// The object.
    pub fn object(&self) -> Option<&ObjectState> {
        self.object.as_ref()
    }

    /// The hand frame of `side` now.
    pub fn hand_frame(&self, side: Side) -> Frame {
        self.model
            .arm(side)
            .hand_frame_unchecked(&self.arms[side.index()].q)
    }

    fn step_joints(&mut self, dt: f64) {
        for (i, side) in Side::BOTH.into_iter().enumerate() {
            let lim = self.model.arm(side);
            let sp = &self.setpoints.arms[i];
            let a = &mut self.arms[i];
            for j in 0..DOF {
                let vmax = lim.max_velocity[j];
                let amax = lim.max_acceleration[j] * self.settings.acceleration_headroom;
                // towards the set-point no faster than one can brake to it
                let e = sp.q[j] - a.q[j];
                let correction = (GAIN * e.abs()).min((2.0 * amax * e.abs()).sqrt());
                let want = (sp.qd[j] + correction * e.signum()).clamp(-vmax, vmax);
                let acc = ((want - a.qd[j]) / dt).clamp(-amax, amax);
                let v = a.qd[j] + acc * dt;
                a.q[j] = (a.q[j] + 0.5 * (a.qd[j] + v) * dt).clamp(lim.lower[j], lim.upper[j]);
                a.qd[j] = v;
            }
        }
    }

    /// The closure at which the fingers of `side` meet the object, if it is between them.
    fn contact_closure(&self, side: Side, hand: &Frame) -> Option<f64> {
        let o = self.object.as_ref()?;
        if let Some((holder, _)) = o.attached
            && holder == side
        {
            // the object moves with this hand: it stays between the fingers
        } else if o.distance_to(&hand.p) > self.settings.grasp_reach_m {
            return None;
        }
        let y = hand.r.column(1).into_owned();
        let w = 2.0 * o.half_width_along(&y);
        Some((1.0 - w / self.settings.hand_aperture_m).clamp(0.0, 1.0))
    }

    fn step_hands(&mut self, dt: f64) {
        let rate = dt / self.settings.hand_close_time_s;
        for (i, side) in Side::BOTH.into_iter().enumerate() {
            let hand = self.hand_frame(side);
            let contact = self.contact_closure(side, &hand);
            let target = self.setpoints.arms[i].hand.clamp(0.0, 1.0);
            let a = &mut self.arms[i];
            let d = (target - a.hand).clamp(-rate, rate);
            a.hand += d;
            a.holding = false;
            // closing (the command is past half-way) with the fingers at the object
            if let Some(c) = contact
                && a.hand >= c
                && target >= c.max(0.5)
            {
                // the fingers stop on the object
                a.hand = c;
                a.holding = true;
            }
        }
    }

    fn step_object(&mut self) {
        let frames = [self.hand_frame(Side::Right), self.hand_frame(Side::Left)];
        let holding = [self.arms[0].holding, self.arms[1].holding];
        let table = self.table;
        let Some(o) = self.object.as_mut() else {
            return;
        };
        let holder = o.attached.map(|(s, _)| s);
        let still = holder.filter(|s| holding[s.index()]);
        match (still, holding) {
            (Some(_), _) => {}
            (None, [r, l]) if r || l => {
                // a new holder: the first one that holds it (the right when both do)
                let s = if r { Side::Right } else { Side::Left };
                let rel = frames[s.index()].inverse().mul(&o.pose);
                o.attached = Some((s, rel));
            }
            (None, _) => {
                if o.attached.take().is_some() {
                    // falls straight down onto the table or the floor
                    let half_h = o.half_width_along(&Vector3::z());
                    let over_table = table.as_ref().is_some_and(|t| {
                        let local = t.rotation.transpose() * (o.pose.p - t.center);
                        local[0].abs() <= t.half_extents[0] && local[1].abs() <= t.half_extents[1]
                    });
                    let floor = match (&table, over_table) {
                        (Some(t), true) => t.center[2] + t.half_extents[2],
                        _ => 0.0,
                    };
                    let height = o.pose.p[2] - half_h - floor;
                    if height <= PLACE_HEIGHT {
                        o.placements += 1;
                    } else {
                        o.drops += 1;
                    }
                    o.pose.p[2] = floor + half_h;
                }
            }
        }
        if let Some((s, rel)) = o.attached {
            o.pose = frames[s.index()].mul(&rel);
        }
    }

    /// Advances the simulation to `now_ns` under the last set-points.
    pub fn advance(&mut self, now_ns: u64) {
        let Some(last) = self.last_ns else {
            self.last_ns = Some(now_ns);
            return;
        };
        if now_ns <= last {
            return;
        }
        let total = (now_ns - last) as f64 * 1e-9;
        let n = (total / MAX_SUBSTEP).ceil().max(1.0) as usize;
        let dt = total / n as f64;
        if self.setpoints.enabled {
            for _ in 0..n {
                self.step_joints(dt);
                self.step_hands(dt);
                self.step_object();
            }
        }
        self.last_ns = Some(now_ns);
    }
}

impl Backend for SimBackend {
    fn name(&self) -> &'static str {
        "sim"
    }

    fn read(&mut self, now_ns: u64) -> Feedback {
        self.advance(now_ns);
        if !self.feedback_paused {
            self.stamp_ns = now_ns.max(1);
        }
        let arm = |a: &SimArm| ArmFeedback {
            q: a.q,
            qd: a.qd,
            effort: [0.0; DOF],
            hand: a.hand,
        };
        Feedback {
            arms: [arm(&self.arms[0]), arm(&self.arms[1])],
            stamp_ns: self.stamp_ns,
        }
    }

    fn write(&mut self, now_ns: u64, setpoints: &Setpoints) {
        self.advance(now_ns);
        self.setpoints = *setpoints;
        self.steps += 1;
    }

    fn counters(&self) -> super::BackendCounters {
        super::BackendCounters {
            sent: self.steps,
            received: self.steps,
            ..Default::default()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::ArmSetpoint;

    fn sim(object: Option<SimObject>) -> SimBackend {
        SimBackend::new(
            RobotModel::default_herb(),
            SimSettings {
                object,
                ..Default::default()
            },
        )
    }

    fn hold(b: &SimBackend, hands: [f64; 2]) -> Setpoints {
        let a = b.arms();
        Setpoints {
            arms: [0, 1].map(|i| ArmSetpoint {
                q: a[i].q,
                qd: [0.0; DOF],
                hand: hands[i],
            }),
            enabled: true,
        }
    }

    fn run(b: &mut SimBackend, from_ns: u64, seconds: f64, sp: &Setpoints) -> u64 {
        let mut t = from_ns;
        let end = from_ns + (seconds * 1e9) as u64;
        while t < end {
            t += 2_000_000;
            b.read(t);
            b.write(t, sp);
        }
        t
    }

    #[test]
    fn joints_move_within_their_velocity_and_acceleration_limits() {
        let mut b = sim(None);
        let m = RobotModel::default_herb();
        let mut sp = hold(&b, [0.0; 2]);
        sp.arms[0].q[0] += 1.0; // a step: the arm must not jump
        b.read(0);
        b.write(0, &sp);
        let (mut t, mut v_prev) = (0u64, 0.0f64);
        let mut peak = (0.0f64, 0.0f64);
        for _ in 0..4000 {
            t += 2_000_000;
            let f = b.read(t);
            b.write(t, &sp);
            let v = f.arms[0].qd[0];
            peak.0 = peak.0.max(v.abs());
            peak.1 = peak.1.max(((v - v_prev) / 0.002).abs());
            v_prev = v;
        }
        let a = m.arm(Side::Right);
        assert!(peak.0 <= a.max_velocity[0] + 1e-9, "{peak:?}");
        let headroom = SimSettings::default().acceleration_headroom;
        assert!(
            peak.1 <= a.max_acceleration[0] * headroom + 1e-6,
            "{peak:?}"
        );
        assert!(peak.0 > 0.5 * a.max_velocity[0], "it moved: {peak:?}");
        assert!((b.arms()[0].q[0] - sp.arms[0].q[0]).abs() < 1e-3);
    }

    #[test]
    fn fingers_stop_on_the_object_and_it_falls_when_let_go() {
        let mut b0 = sim(None);
        let hand = b0.hand_frame(Side::Right);
        // a box 6 cm wide across the fingers, centred on the right hand's grasp centre
        let mut b = sim(Some(SimObject {
            half_extents: [0.03, 0.03, 0.03],
            center: hand.p.into(),
            yaw: 0.0,
        }));
        // without an object the hand closes fully
        let sp = hold(&b0, [1.0, 1.0]);
        run(&mut b0, 0, 1.0, &sp);
        assert!((b0.arms()[0].hand - 1.0).abs() < 1e-9);
        // with it, the right fingers stop on it and hold it; the left closes fully
        let sp = hold(&b, [1.0, 1.0]);
        let t = run(&mut b, 0, 1.0, &sp);
        let a = b.arms()[0];
        assert!(a.holding && a.hand > 0.2 && a.hand < 0.9, "{a:?}");
        assert!((b.arms()[1].hand - 1.0).abs() < 1e-9);
        assert_eq!(b.object().unwrap().attached.map(|x| x.0), Some(Side::Right));
        // the arm moves: the object goes with the hand
        let mut sp = hold(&b, [1.0, 1.0]);
        sp.arms[0].q[1] += 0.1;
        let t = run(&mut b, t, 2.0, &sp);
        let o = *b.object().unwrap();
        let h = b.hand_frame(Side::Right);
        assert!((h.p - hand.p).norm() > 0.02);
        assert!((o.pose.p - h.p).norm() < 1e-6, "it moved with the hand");
        // the hand opens: the object falls onto whatever is below
        let mut sp = hold(&b, [0.0, 1.0]);
        sp.arms[0].q = b.arms()[0].q;
        run(&mut b, t, 1.0, &sp);
        let o = b.object().unwrap();
        assert!(o.attached.is_none() && o.drops == 1);
        assert!(o.pose.p[2] < h.p[2] - 0.01, "it fell: {:?}", o.pose.p);
    }

    #[test]
    fn the_simulation_is_deterministic() {
        let go = || {
            let mut b = sim(None);
            let mut sp = hold(&b, [0.5, 0.0]);
            sp.arms[1].q[3] -= 0.3;
            run(&mut b, 0, 1.5, &sp);
            *b.arms()
        };
        assert_eq!(go(), go());
    }
}
