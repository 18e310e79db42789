//! The adapter's command side and control loop on a simulated clock: every test here is
//! deterministic and never looks at this machine's time.

#![allow(dead_code)]

use arm::backend::sim::SimBackend;
use arm::control::Status;
use arm::process::{Adapter, Liveness};
use arm::rt::{RtLoop, queues};
use arm::safety::Checker;
use arm::settings::ArmSettings;
use robot::timing::Trajectory;
use robot::{JointVector, RobotModel, Side};
use shared_types::{ArmCommandMeta, ArmId, ArmMode, CommandKind, Header, JointWaypoint};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// A commander whose liveness the test switches.
pub struct Switch(pub Arc<AtomicBool>);

impl Liveness for Switch {
    fn arm(&mut self) {}
    fn alive(&mut self) -> bool {
        self.0.load(Ordering::SeqCst)
    }
}

/// One command as it comes off the wire.
#[derive(Clone)]
pub struct Cmd {
    pub meta: ArmCommandMeta,
    pub waypoints: Vec<JointWaypoint>,
}

pub struct Rig {
    pub adapter: Adapter,
    pub lp: RtLoop<SimBackend>,
    pub now: u64,
    pub period: u64,
    pub alive: Arc<AtomicBool>,
    pub model: RobotModel,
    pub settings: ArmSettings,
    pub states: Vec<Status>,
}

pub fn settings() -> ArmSettings {
    let mut s = ArmSettings {
        publish_divisor: 1,
        ..Default::default()
    };
    s.realtime.enabled = false;
    s
}

impl Rig {
    pub fn new(settings: ArmSettings) -> Rig {
        let model = RobotModel::default_herb();
        let (cmd, lp_side) = queues();
        let sim = SimBackend::new(model.clone(), settings.sim);
        let core = arm::process::core(&settings, &model);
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
        assert_eq!(rig.mode(), ArmMode::Ready);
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

    pub fn send(&mut self, cmds: &[Cmd]) {
        for c in cmds {
            self.adapter.on_command(self.now, &c.meta, &c.waypoints);
        }
    }

    pub fn status(&self) -> Status {
        *self.adapter.status().expect("a status")
    }

    pub fn mode(&self) -> ArmMode {
        self.lp.core.mode()
    }

    /// The simulated arms' positions.
    pub fn q(&self) -> [JointVector; 2] {
        let a = self.lp.backend.arms();
        [a[0].q, a[1].q]
    }

    pub fn home(&self, side: Side) -> JointVector {
        self.model.arm(side).home
    }
}

pub fn meta(arm: ArmId, sequence: u64, index: u32, count: u32, step: u32) -> ArmCommandMeta {
    ArmCommandMeta {
        header: Header::new(1, 0),
        arm: arm.into(),
        step,
        kind: CommandKind::Trajectory.into(),
        index,
        count,
        _reserved: 0,
        sequence,
    }
}

pub fn request(kind: CommandKind) -> Cmd {
    Cmd {
        meta: ArmCommandMeta {
            kind: kind.into(),
            ..Default::default()
        },
        waypoints: Vec::new(),
    }
}

/// A rest-to-rest move of `side` through `qs`, timed under the model's limits, from `t0`.
pub fn timed(
    model: &RobotModel,
    side: Side,
    qs: &[JointVector],
    t0: f64,
    hand: f64,
) -> Vec<JointWaypoint> {
    let tr = Trajectory::through(model.arm(side), qs).expect("timed");
    tr.sample(0.02)
        .expect("sampled")
        .into_iter()
        .map(|p| JointWaypoint {
            time_s: t0 + p.t,
            q: p.q,
            qd: p.qd,
            hand_close: hand,
        })
        .collect()
}

/// One command moving `side` from `from` to `to` as a whole sequence of one.
pub fn single_move(
    model: &RobotModel,
    side: Side,
    from: JointVector,
    to: JointVector,
    sequence: u64,
) -> Cmd {
    Cmd {
        meta: meta(side.into(), sequence, 0, 1, 1),
        waypoints: timed(model, side, &[from, to], 0.0, 0.0),
    }
}

/// Largest |a - b| over the joints of both arms.
pub fn max_diff(a: &[JointVector; 2], b: &[JointVector; 2]) -> f64 {
    (0..2)
        .flat_map(|i| (0..7).map(move |j| (a[i][j] - b[i][j]).abs()))
        .fold(0.0, f64::max)
}
