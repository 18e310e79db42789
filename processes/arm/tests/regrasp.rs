//! A whole regrasp in the simulation: the planner's sequence for a hypothesis, executed by the
//! adapter on the simulated clock, in both directions. The object is handed over and set down
//! in the taker's goal region, standing as it stood, held by nothing and never dropped; both
//! arms end at home; no set-point leaves the joint limits, the arms never collide with each
//! other, the torso, the table or themselves (robot model), the object never enters the table
//! and no link but a hand comes into its envelope.

mod common;

use common::*;
use nalgebra::{Matrix3, Vector3};
use planner::stage::{PlannerSettings, PlannerStage, encode_command, example_hypothesis};
use robot::Side;
use robot::collision::{HeldObject, ObjectPlacement, SceneState};
use robot::math::Frame;
use shared_types::{
    ArmCommandMeta, ArmId, ArmJointState, ArmMode, Direction, GraspHypothesisMeta, GraspPair,
    HandGrasp, Header, JointWaypoint, PlanStatus, Pose, Rejection,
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

fn planner() -> PlannerStage {
    PlannerStage::new(PlannerSettings {
        execute: true,
        ..Default::default()
    })
    .unwrap()
}

/// The hypothesis of a generated phase: both grasps and the object's box as perception would
/// report them.
fn phase_hypothesis(spec: &planner::ProblemSpec) -> (GraspHypothesisMeta, GraspPair) {
    let giver = spec.giver_grasp.frame().to_isometry();
    let taker = spec.taker_grasp.frame().to_isometry();
    let object = giver * spec.object.pose_in_giver_hand;
    let pose = |iso: &nalgebra::Isometry3<f64>| {
        let m = iso.rotation.to_rotation_matrix();
        Pose {
            rotation: std::array::from_fn(|i| m[(i / 3, i % 3)]),
            translation: iso.translation.vector.into(),
        }
    };
    let hand = |iso| HandGrasp {
        pose: pose(iso),
        probability: 1.0,
        pixel: [0, 0],
    };
    let (right, left) = match spec.direction {
        Direction::RightToLeft => (hand(&giver), hand(&taker)),
        Direction::LeftToRight => (hand(&taker), hand(&giver)),
    };
    (
        GraspHypothesisMeta {
            direction: spec.direction.into(),
            object_half_extents: spec.object.half_extents.into(),
            object_pose: pose(&object),
            ..Default::default()
        },
        GraspPair {
            right,
            left,
            score: 1.0,
        },
    )
}

fn regrasp(direction: Direction) {
    let stage = planner();
    let (meta, pair) = hypothesis(&stage, direction);
    assert_eq!(run_regrasp(&stage, &meta, pair, direction), Outcome::Ran);
}

/// What became of one hypothesis.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Outcome {
    /// Handed over and set down in the taker's goal region.
    Ran,
    /// The planner found no feasible handover.
    Infeasible,
    /// The handover is feasible but its sequence is not (no collision-free path, nowhere to
    /// set the object down).
    NoMotion,
    /// The adapter refused the sequence (and nothing moved).
    Refused(Rejection),
}

/// The lowest point of a box (m).
fn bottom(o: &arm::backend::sim::ObjectState) -> f64 {
    let h: f64 = (0..3)
        .map(|k| o.half_extents[k] * o.pose.r[(2, k)].abs())
        .sum();
    o.pose.p.z - h
}

/// Plans the hypothesis from the simulated arms' state and runs it.
fn run_regrasp(
    stage: &PlannerStage,
    meta: &GraspHypothesisMeta,
    pair: GraspPair,
    direction: Direction,
) -> Outcome {
    let mut rig = Rig::new(settings());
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
    let planned = stage.plan(meta, &[pair], Some(&joints));
    match planned.status {
        PlanStatus::Feasible => {}
        PlanStatus::NoMotion => {
            eprintln!("no motion: {}", planned.reason.as_ref().unwrap());
            return Outcome::NoMotion;
        }
        _ => return Outcome::Infeasible,
    }
    let start_pose = rig.lp.backend.object().unwrap().pose;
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
    let before = rig.q();
    rig.send(&cmds);
    if let Some(r) = rig.adapter.last_refusal().copied() {
        // refused whole: nothing moves
        rig.run_for(1.0);
        assert!(max_diff(&before, &rig.q()) < 1e-9, "moved after {r}");
        assert_ne!(rig.mode(), ArmMode::Executing);
        return Outcome::Refused(r.reason);
    }
    let (giver, taker) = (direction.giver().index(), direction.taker().index());
    let model = rig.model.clone();
    let table = *model.collision().table().unwrap();
    let table_top = table.center.z + table.half_extents.z;
    let mut ticks = 0u64;
    let mut closest = f64::INFINITY;
    let mut lowest = f64::INFINITY;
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
            let o = *r.lp.backend.object().unwrap();
            // the object: never into the table (its box, below), no link but the hands in its
            // envelope (the hands are checked against its box by the planner)
            lowest = lowest.min(bottom(&o) - table_top);
            assert!(
                bottom(&o) >= table_top - 1e-3,
                "into the table at tick {ticks}"
            );
            let mut env = HeldObject::from_bounding_box(
                o.half_extents,
                o.pose.to_isometry(),
                ObjectPlacement::World,
            )
            .unwrap();
            env.grasped_by = vec![Side::Right, Side::Left];
            let rep = model
                .collision()
                .distances(
                    &model,
                    &SceneState {
                        right: Some(&q[0]),
                        left: Some(&q[1]),
                        object: Some(&env),
                    },
                )
                .unwrap();
            // the arms: clear of each other, the torso, the table and themselves
            let arms = [
                &rep.arm_arm,
                &rep.arm_torso,
                &rep.arm_table,
                &rep.self_collision,
            ];
            let d = arms
                .into_iter()
                .flatten()
                .map(|p| p.distance)
                .fold(f64::INFINITY, f64::min);
            closest = closest.min(d);
            assert!(d >= 0.0, "collision at tick {ticks}: {rep:?}");
            if let Some(p) = &rep.arm_object {
                assert!(p.distance >= 0.0, "{p:?} at tick {ticks}");
            }
        }
        r.status().sequences_done == 1
    });
    assert!(finished, "the sequence ran to its end");
    assert_eq!(rig.mode(), ArmMode::Ready);
    assert_eq!(rig.status().sequence, 77);
    rig.run_for(1.0);
    let arms = *rig.lp.backend.arms();
    let o = *rig.lp.backend.object().unwrap();
    assert_eq!(
        (o.drops, o.placements),
        (0, 1),
        "set down once, never dropped"
    );
    assert!(o.attached.is_none(), "held by nothing");
    // in the taker's goal region, standing as it stood
    let region = stage
        .settings()
        .sequence
        .place
        .region(direction.taker().into());
    assert!(
        region.contains(o.pose.p.x, o.pose.p.y, 1e-3),
        "{}",
        o.pose.p
    );
    assert!((bottom(&o) - table_top).abs() < 1e-6, "on the table");
    // standing as it stood: turned about the vertical only (the vertical is the same axis of
    // the object's own frame)
    let up = (o.pose.r.transpose() * Vector3::z()).dot(&(start_pose.r.transpose() * Vector3::z()));
    assert!(
        up > (1f64).to_radians().cos(),
        "tilted by {}°",
        up.acos().to_degrees()
    );
    // both hands open and empty, both arms home
    for (i, side) in Side::BOTH.into_iter().enumerate() {
        assert!(
            !arms[i].holding && arms[i].hand < 1e-6,
            "{side:?} {:?}",
            arms[i]
        );
        assert!(
            max_diff(&[arms[i].q; 2], &[model.arm(side).home; 2]) < 1e-3,
            "{side:?} home"
        );
    }
    let _ = (giver, taker);
    assert!(closest.is_finite() && lowest.is_finite());
    Outcome::Ran
}

#[test]
fn a_planned_regrasp_right_to_left_runs_whole_in_the_simulation() {
    regrasp(Direction::RightToLeft);
}

#[test]
fn a_planned_regrasp_left_to_right_runs_whole_in_the_simulation() {
    regrasp(Direction::LeftToRight);
}

/// From generated scenes (the scene generator's phases: each object placed where the giver
/// reaches an annotated grasp), the planner's sequence runs whole in the simulation for every
/// object in both directions: the object ends set down in the taker's goal region. The adapter
/// never refuses a planned sequence (the planner checks its paths at a larger margin); a
/// hypothesis without a feasible handover or sequence is counted, and the next phase of the
/// object is tried.
#[test]
fn each_of_the_four_objects_is_handed_over_in_both_directions_from_generated_scenes() {
    let stage = planner();
    let model = stage.model().clone();
    let world = training::phases::default_world(&model).unwrap();
    let lib = training::phases::default_objects().unwrap();
    assert_eq!(lib.objects.len(), 4);
    // up to eight phases per object and direction, until one is handed over
    let phases = training::phases::sample_phases(&model, &world, &lib, 16, 2024).unwrap();
    let mut outcomes = std::collections::BTreeMap::<_, Vec<Outcome>>::new();
    for (phase, spec) in &phases {
        let key = (phase.object.clone(), spec.direction.name());
        let seen = outcomes.entry(key).or_default();
        if seen.contains(&Outcome::Ran) {
            continue;
        }
        let (meta, pair) = phase_hypothesis(spec);
        let o = run_regrasp(&stage, &meta, pair, spec.direction);
        assert!(
            matches!(o, Outcome::Ran | Outcome::Infeasible | Outcome::NoMotion),
            "{}: {o:?}",
            phase.object
        );
        seen.push(o);
    }
    eprintln!("outcomes: {outcomes:?}");
    assert_eq!(outcomes.len(), 8, "{outcomes:?}");
    let missing: Vec<_> = outcomes
        .iter()
        .filter(|(_, o)| !o.contains(&Outcome::Ran))
        .collect();
    assert!(missing.is_empty(), "never handed over: {missing:?}");
}
