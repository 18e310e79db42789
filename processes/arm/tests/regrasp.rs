//! A whole regrasp in the simulation: the planner's sequence for a hypothesis, executed by the
//! adapter on the simulated clock, in both directions. The object is handed over and set down
//! in the taker's goal region, standing as it stood, held by nothing and never dropped; both
//! arms end at home; no set-point leaves the joint limits, the arms never collide with each
//! other, the torso, the table or themselves (robot model), the object never enters the table
//! and no link but a hand comes into its envelope.

mod common;

use common::*;
use planner::stage::{PlannerSettings, PlannerStage, encode_commands, example_hypothesis};
use shared_types::{
    ArmMode, Direction, GraspHypothesisMeta, GraspPair, HandGrasp, Header, PlanStatus, Pose,
    Rejection,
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
        ..Default::default()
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

/// Plans the hypothesis from the simulated arms' state and runs it.
fn run_regrasp(
    stage: &PlannerStage,
    meta: &GraspHypothesisMeta,
    pair: GraspPair,
    direction: Direction,
) -> Outcome {
    let mut rig = Rig::new(settings());
    assert_eq!(rig.mode(), ArmMode::Ready);
    rig.place_object(meta.object_half_extents, &meta.object_pose);
    // the planner plans from the measured joint state
    let joints = rig.joint_states();
    let planned = stage.plan(meta, &[pair], Some(&joints));
    match planned.status {
        PlanStatus::Feasible => {}
        PlanStatus::NoMotion => {
            eprintln!("no motion: {}", planned.reason.as_ref().unwrap());
            return Outcome::NoMotion;
        }
        _ => return Outcome::Infeasible,
    }
    let cmds: Vec<Cmd> = encode_commands(&planned, Header::new(1, 0), 77)
        .into_iter()
        .map(Cmd::from)
        .collect();
    let before = rig.q();
    let ex = arm::offline::execute(&mut rig, &cmds, 120.0, 25);
    if let Some(r) = ex.refused {
        // refused whole: nothing moves
        rig.run_for(1.0);
        assert!(max_diff(&before, &rig.q()) < 1e-9, "moved after {r:?}");
        assert_ne!(rig.mode(), ArmMode::Executing);
        return Outcome::Refused(r);
    }
    assert_eq!(rig.mode(), ArmMode::Ready);
    assert_eq!(rig.status().sequence, 77);
    let region = stage
        .settings()
        .sequence
        .place
        .region(direction.taker().into());
    assert_eq!(
        ex.failure(|x, y| region.contains(x, y, 1e-3)),
        None,
        "{ex:?}"
    );
    let o = ex.object.unwrap();
    let table = *rig.model.collision().table().unwrap();
    let table_top = table.center.z + table.half_extents.z;
    assert!(
        (arm::offline::bottom(&o) - table_top).abs() < 1e-6,
        "on the table"
    );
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
    // up to sixteen phases per object and direction, until one is handed over (a grasp on
    // the can's lid or base with the other hand on its body is often infeasible)
    let phases = training::phases::sample_phases(&model, &world, &lib, 32, 2024).unwrap();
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
