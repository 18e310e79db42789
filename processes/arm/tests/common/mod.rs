//! The adapter's command side and control loop on a simulated clock: every test here is
//! deterministic and never looks at this machine's time.

#![allow(dead_code)]

#[allow(unused_imports)]
pub use arm::offline::{Cmd, Rig, offline_settings as settings};
use robot::timing::Trajectory;
use robot::{JointVector, RobotModel, Side};
use shared_types::{ArmCommandMeta, ArmId, CommandKind, Header, JointWaypoint};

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
