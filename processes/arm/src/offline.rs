//! The adapter's command side and control loop with the simulated robot, on a simulated clock
//! in one thread: a whole regrasp runs deterministically and as fast as the CPU allows, never
//! looking at this machine's time. The tests and `regrasp eval regrasp` run sequences here.
//!
//! [`execute`] sends a planned sequence and watches it to its end with the checks a real run
//! needs: every set-point within the joint limits, the arms clear of each other, the torso, the
//! table and themselves, no link but a hand in the object's envelope, the object never into the
//! table, never dropped, set down once; both hands empty and both arms home at the end.

use crate::backend::sim::{ObjectState, SimBackend};
use crate::control::Status;
use crate::process::{Adapter, Liveness};
use crate::rt::{RtLoop, queues};
use crate::safety::Checker;
use crate::settings::ArmSettings;
use nalgebra::{Matrix3, Vector3};
use robot::collision::{HeldObject, ObjectPlacement, SceneState};
use robot::math::Frame;
use robot::{JointVector, RobotModel, Side};
use shared_types::{ArmCommandMeta, ArmId, ArmJointState, ArmMode, JointWaypoint, Pose, Rejection};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// A commander whose liveness the caller switches.
pub struct Switch(pub Arc<AtomicBool>);

impl Liveness for Switch {
    fn arm(&mut self) {}
    fn alive(&mut self) -> bool {
        self.0.load(Ordering::SeqCst)
    }
}

/// One command as it comes off the wire.
#[derive(Debug, Clone)]
pub struct Cmd {
    /// Its meta block.
    pub meta: ArmCommandMeta,
    /// Its waypoints.
    pub waypoints: Vec<JointWaypoint>,
}

impl From<(ArmCommandMeta, Vec<JointWaypoint>)> for Cmd {
    fn from((meta, waypoints): (ArmCommandMeta, Vec<JointWaypoint>)) -> Self {
        Cmd { meta, waypoints }
    }
}

/// The adapter's settings for an offline run: a state message every period, no real-time
/// scheduling.
pub fn offline_settings() -> ArmSettings {
    let mut s = ArmSettings {
        publish_divisor: 1,
        ..Default::default()
    };
    s.realtime.enabled = false;
    s
}

/// The adapter, its control loop and the simulated robot on one simulated clock.
pub struct Rig {
    /// The command side.
    pub adapter: Adapter,
    /// The control loop over the simulated robot.
    pub lp: RtLoop<SimBackend>,
    /// Simulated time (ns).
    pub now: u64,
    /// Control period (ns).
    pub period: u64,
    /// The commander's liveness.
    pub alive: Arc<AtomicBool>,
    /// The robot model.
    pub model: RobotModel,
    /// The adapter's settings.
    pub settings: ArmSettings,
    /// Every state the adapter published.
    pub states: Vec<Status>,
}

impl Rig {
    /// A rig on the default robot; it runs until the adapter is ready.
    pub fn new(settings: ArmSettings) -> Rig {
        let model = RobotModel::default_herb();
        let (cmd, lp_side) = queues();
        let sim = SimBackend::new(model.clone(), settings.sim);
        let core = crate::process::core(&settings, &model);
        let lp = RtLoop::new(core, sim, lp_side, settings.publish_divisor);
        let alive = Arc::new(AtomicBool::new(true));
        let adapter = Adapter::new(
            Checker::new(model.clone(), settings.clone()),
            cmd,
            Box::new(Switch(alive.clone())),
        );
        let mut rig = Rig {
            adapter,
            lp,
            now: 1_000_000_000,
            period: settings.period_ns(),
            alive,
            model,
            settings,
            states: Vec::new(),
        };
        // the first feedback makes it ready
        rig.run_for(0.02);
        rig
    }

    /// One control period, then the command side's turn.
    pub fn tick(&mut self) {
        self.now += self.period;
        self.lp.tick(self.now);
        self.adapter.poll(self.now);
        let states = &mut self.states;
        self.adapter.drain(|s, _| states.push(*s));
    }

    /// Runs `seconds` of simulated time.
    pub fn run_for(&mut self, seconds: f64) {
        let n = (seconds * 1e9 / self.period as f64).round() as u64;
        for _ in 0..n {
            self.tick();
        }
    }

    /// Runs until `done` or `seconds` of simulated time; returns whether `done` held.
    pub fn run_until(&mut self, seconds: f64, mut done: impl FnMut(&Rig) -> bool) -> bool {
        let n = (seconds * 1e9 / self.period as f64).round() as u64;
        for _ in 0..n {
            self.tick();
            if done(self) {
                return true;
            }
        }
        false
    }

    /// Hands the commands to the adapter, as they would arrive.
    pub fn send(&mut self, cmds: &[Cmd]) {
        for c in cmds {
            self.adapter.on_command(self.now, &c.meta, &c.waypoints);
        }
    }

    /// The adapter's last state.
    pub fn status(&self) -> Status {
        *self
            .adapter
            .status()
            .expect("a status after the first tick")
    }

    /// The control core's mode.
    pub fn mode(&self) -> ArmMode {
        self.lp.core.mode()
    }

    /// The simulated arms' positions.
    pub fn q(&self) -> [JointVector; 2] {
        let a = self.lp.backend.arms();
        [a[0].q, a[1].q]
    }

    /// The home of `side`.
    pub fn home(&self, side: Side) -> JointVector {
        self.model.arm(side).home
    }

    /// Both arms' measured state as the adapter publishes it (what a planner plans from).
    pub fn joint_states(&self) -> Vec<ArmJointState> {
        let s = self.status();
        (0..2)
            .map(|i| ArmJointState {
                arm: ArmId::ALL[i].into(),
                q: s.measured[i].q,
                qd: s.measured[i].qd,
                hand: s.measured[i].hand,
                ..Default::default()
            })
            .collect()
    }

    /// Puts a box-shaped object at `pose` (torso frame), as it stands in the world.
    pub fn place_object(&mut self, half_extents: [f64; 3], pose: &Pose) {
        self.lp.backend.place_object(
            Vector3::from(half_extents),
            Frame {
                r: Matrix3::from_row_slice(&pose.rotation),
                p: Vector3::from(pose.translation),
            },
        );
    }
}

/// What became of a sequence run whole in the simulation.
#[derive(Debug, Clone, PartialEq)]
pub struct Execution {
    /// The adapter refused the sequence (nothing moved).
    pub refused: Option<Rejection>,
    /// The sequence ran to its end within the time allowed.
    pub finished: bool,
    /// Simulated seconds from the send to the end (or to giving up).
    pub seconds: f64,
    /// The first set-point out of the joint limits (simulated s from the send).
    pub limit_violation: Option<f64>,
    /// The first contact of an arm with an arm, the torso, the table or itself, or of a link
    /// but a hand with the object: (simulated s, which bodies).
    pub collision: Option<(f64, String)>,
    /// The object went into the table (simulated s).
    pub into_table: Option<f64>,
    /// The object at the end (absent when none was placed).
    pub object: Option<ObjectState>,
    /// Both hands open and empty at the end.
    pub hands_empty: bool,
    /// Both arms home at the end (within 1e-3 rad).
    pub arms_home: bool,
    /// The object's up axis turned by this much (degrees) from the start.
    pub tilt_deg: f64,
}

impl Execution {
    /// Why the run is not a regrasp: the first thing that went wrong, `None` when handed over,
    /// set down standing on the table, and both arms back home empty-handed. `in_goal` says
    /// whether the object's final (x, y) lies in the taker's goal region.
    pub fn failure(&self, in_goal: impl Fn(f64, f64) -> bool) -> Option<String> {
        if let Some(r) = self.refused {
            return Some(format!("refused by the adapter: {}", r.name()));
        }
        if let Some(t) = self.limit_violation {
            return Some(format!("set-point out of the joint limits at {t:.2} s"));
        }
        if let Some((t, what)) = &self.collision {
            return Some(format!("collision at {t:.2} s: {what}"));
        }
        if let Some(t) = self.into_table {
            return Some(format!("object into the table at {t:.2} s"));
        }
        if !self.finished {
            return Some(format!("sequence not finished after {:.0} s", self.seconds));
        }
        let Some(o) = &self.object else {
            return Some("no object in the simulation".into());
        };
        if o.drops > 0 {
            return Some(format!("object dropped ({}x)", o.drops));
        }
        if o.placements != 1 {
            return Some(format!(
                "object set down {} times, once expected (never grasped?)",
                o.placements
            ));
        }
        if o.attached.is_some() {
            return Some("object still held at the end".into());
        }
        if !in_goal(o.pose.p.x, o.pose.p.y) {
            return Some(format!(
                "object set down at ({:.3}, {:.3}), outside the taker's goal region",
                o.pose.p.x, o.pose.p.y
            ));
        }
        if self.tilt_deg > 1.0 {
            return Some(format!("object set down tilted by {:.1}°", self.tilt_deg));
        }
        if !self.hands_empty {
            return Some("a hand is not open and empty at the end".into());
        }
        if !self.arms_home {
            return Some("an arm is not home at the end".into());
        }
        None
    }
}

/// The lowest point of a box (m).
pub fn bottom(o: &ObjectState) -> f64 {
    let h: f64 = (0..3)
        .map(|k| o.half_extents[k] * o.pose.r[(2, k)].abs())
        .sum();
    o.pose.p.z - h
}

/// Sends `cmds` (one whole sequence) and runs it until it ends or `timeout_s` of simulated time
/// pass, checking the arms and the object every `check_every` periods (collision queries are
/// the expensive part) and the set-points every period.
pub fn execute(rig: &mut Rig, cmds: &[Cmd], timeout_s: f64, check_every: u64) -> Execution {
    let t0 = rig.now;
    let done_before = rig.status().sequences_done;
    let start_up = rig
        .lp
        .backend
        .object()
        .map(|o| o.pose.r.transpose() * Vector3::z());
    rig.send(cmds);
    let mut ex = Execution {
        refused: None,
        finished: false,
        seconds: 0.0,
        limit_violation: None,
        collision: None,
        into_table: None,
        object: None,
        hands_empty: false,
        arms_home: false,
        tilt_deg: 0.0,
    };
    if let Some(r) = rig.adapter.last_refusal() {
        ex.refused = Some(r.reason);
        ex.object = rig.lp.backend.object().copied();
        return ex;
    }
    let model = rig.model.clone();
    let table_top = model
        .collision()
        .table()
        .map(|t| t.center.z + t.half_extents.z);
    let mut ticks = 0u64;
    let since = |r: &Rig| (r.now - t0) as f64 * 1e-9;
    ex.finished = rig.run_until(timeout_s, |r| {
        ticks += 1;
        let sp = r.lp.core.setpoints();
        if ex.limit_violation.is_none()
            && Side::BOTH
                .into_iter()
                .enumerate()
                .any(|(i, side)| !model.arm(side).within_limits(&sp.arms[i].q))
        {
            ex.limit_violation = Some(since(r));
        }
        if ticks.is_multiple_of(check_every.max(1)) && ex.collision.is_none() {
            let q = r.q();
            let object = r.lp.backend.object().copied();
            if let (Some(o), Some(top)) = (&object, table_top)
                && bottom(o) < top - 1e-3
                && ex.into_table.is_none()
            {
                ex.into_table = Some(since(r));
            }
            // the hands are checked against the object's box by the planner; here every
            // other link must keep out of it
            let env = object.and_then(|o| {
                let mut env = HeldObject::from_bounding_box(
                    o.half_extents,
                    o.pose.to_isometry(),
                    ObjectPlacement::World,
                )
                .ok()?;
                env.grasped_by = vec![Side::Right, Side::Left];
                Some(env)
            });
            match model.collision().distances(
                &model,
                &SceneState {
                    right: Some(&q[0]),
                    left: Some(&q[1]),
                    object: env.as_ref(),
                },
            ) {
                Ok(rep) => {
                    let arms = [
                        &rep.arm_arm,
                        &rep.arm_torso,
                        &rep.arm_table,
                        &rep.self_collision,
                        &rep.arm_object,
                    ];
                    if let Some(p) = arms.into_iter().flatten().find(|p| p.distance < 0.0) {
                        ex.collision = Some((since(r), format!("{p:?}")));
                    }
                }
                Err(e) => ex.collision = Some((since(r), format!("collision check failed: {e}"))),
            }
        }
        r.status().sequences_done > done_before
    });
    ex.seconds = since(rig);
    if ex.finished {
        // let the object come to rest
        rig.run_for(1.0);
    }
    let arms = *rig.lp.backend.arms();
    ex.object = rig.lp.backend.object().copied();
    if let (Some(o), Some(up0)) = (&ex.object, start_up) {
        let up = (o.pose.r.transpose() * Vector3::z()).dot(&up0);
        ex.tilt_deg = up.clamp(-1.0, 1.0).acos().to_degrees();
    }
    ex.hands_empty = arms.iter().all(|a| !a.holding && a.hand < 1e-6);
    ex.arms_home = Side::BOTH.into_iter().enumerate().all(|(i, side)| {
        let home = model.arm(side).home;
        (0..7).all(|j| (arms[i].q[j] - home[j]).abs() < 1e-3)
    });
    ex
}
