//! A whole regrasp in the simulation: the planner's sequence for a hypothesis, executed by the
//! adapter on the simulated clock, in both directions. The object ends in the taker's hand,
//! the giver's hand open, never dropped; no set-point leaves the joint limits and the arms
//! never collide (robot model) on the way.

mod common;

use common::*;
use nalgebra::{Matrix3, Vector3};
use planner::stage::{PlannerSettings, PlannerStage, encode_command, example_hypothesis};
use robot::Side;
use robot::collision::SceneState;
use robot::math::Frame;
use shared_types::{
    ArmCommandMeta, ArmId, ArmJointState, ArmMode, Direction, GraspHypothesisMeta, GraspPair,
    HandGrasp, Header, JointWaypoint, PlanStatus, Pose,
};

fn mirror_pose(p: &Pose) -> Pose {
    // y -> -y: R' = M R M, t' = M t, with M = diag(1, -1, 1)
    let s = [1.0, -1.0, 1.0];
    Pose {
        rotation: std::array::from_fn(|i| p.rotation[i] * s[i / 3] * s[i % 3]),
        translation: [p.translation[0], -p.translation[1], p.translation[2]],
    }
}

fn mirror_grasp(g: &HandGrasp) -> HandGrasp {
    HandGrasp {
        pose: mirror_pose(&g.pose),
        ..*g
    }
}

/// The example hypothesis (the can, the right arm giving), or its mirror image (the left
/// arm giving).
fn hypothesis(stage: &PlannerStage, direction: Direction) -> (GraspHypothesisMeta, GraspPair) {
    let (meta, pair) = example_hypothesis(stage.model()).unwrap();
    match direction {
        Direction::RightToLeft => (meta, pair),
        Direction::LeftToRight => (
            GraspHypothesisMeta {
                direction: Direction::LeftToRight.into(),
                object_pose: mirror_pose(&meta.object_pose),
                ..meta
            },
            GraspPair {
                right: mirror_grasp(&pair.left),
                left: mirror_grasp(&pair.right),
                score: pair.score,
            },
        ),
    }
}

fn regrasp(direction: Direction) {
    let mut rig = Rig::new(settings());
    let stage = PlannerStage::new(PlannerSettings {
        execute: true,
        ..Default::default()
    })
    .unwrap();
    let (meta, pair) = hypothesis(&stage, direction);
    let pose = &meta.object_pose;
    rig.lp.backend.place_object(
        Vector3::from(meta.object_half_extents),
        Frame {
            r: Matrix3::from_row_slice(&pose.rotation),
            p: Vector3::from(pose.translation),
        },
    );
    // the planner plans from the measured joint state
    let s = rig.status();
    let joints: Vec<ArmJointState> = (0..2)
        .map(|i| ArmJointState {
            arm: ArmId::ALL[i].into(),
            q: s.measured[i].q,
            qd: s.measured[i].qd,
            hand: s.measured[i].hand,
            ..Default::default()
        })
        .collect();
    let planned = stage.plan(&meta, &[pair], Some(&joints));
    assert_eq!(planned.status, PlanStatus::Feasible, "{:?}", planned.reason);
    let count = planned.commands.len();
    let cmds: Vec<Cmd> = planned
        .commands
        .iter()
        .enumerate()
        .map(|(i, step)| {
            let mut m = ArmCommandMeta::default();
            let mut w = vec![JointWaypoint::default(); step.waypoints.len()];
            encode_command(Header::new(1, 0), step, (77, i, count), &mut m, &mut w);
            Cmd {
                meta: m,
                waypoints: w,
            }
        })
        .collect();
    rig.send(&cmds);
    assert_eq!(
        rig.adapter.last_refusal(),
        None,
        "the planner's sequence passes the checks"
    );
    let (giver, taker) = (direction.giver().index(), direction.taker().index());
    let model = rig.model.clone();
    let mut ticks = 0u64;
    let mut closest = f64::INFINITY;
    let finished = rig.run_until(120.0, |r| {
        ticks += 1;
        let sp = r.lp.core.setpoints();
        for (i, side) in Side::BOTH.into_iter().enumerate() {
            assert!(
                model.arm(side).within_limits(&sp.arms[i].q),
                "set-point out of the limits"
            );
        }
        if ticks.is_multiple_of(25) {
            let q = r.q();
            let rep = model
                .collision()
                .distances(
                    &model,
                    &SceneState {
                        right: Some(&q[0]),
                        left: Some(&q[1]),
                        object: None,
                    },
                )
                .unwrap();
            let d = rep.min().map_or(f64::INFINITY, |p| p.distance);
            closest = closest.min(d);
            assert!(d >= 0.0, "collision at tick {ticks}: {:?}", rep.min());
        }
        r.status().sequences_done == 1
    });
    assert!(finished, "the sequence ran to its end");
    assert_eq!(rig.mode(), ArmMode::Ready);
    assert_eq!(rig.status().sequence, 77);
    rig.run_for(1.0);
    let arms = *rig.lp.backend.arms();
    let o = *rig.lp.backend.object().unwrap();
    assert_eq!(o.drops, 0, "never dropped");
    assert_eq!(
        o.attached.map(|a| a.0.index()),
        Some(taker),
        "the taker holds it"
    );
    assert!(
        arms[taker].holding && arms[taker].hand < 0.95,
        "{:?}",
        arms[taker]
    );
    assert!(
        !arms[giver].holding && arms[giver].hand < 1e-6,
        "the giver let go"
    );
    assert!(closest.is_finite());
}

#[test]
fn a_planned_regrasp_right_to_left_runs_whole_in_the_simulation() {
    regrasp(Direction::RightToLeft);
}

#[test]
fn a_planned_regrasp_left_to_right_runs_whole_in_the_simulation() {
    regrasp(Direction::LeftToRight);
}
