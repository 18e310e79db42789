//! `regrasp eval regrasp`: generated scenes of the drill through stereo, perception, the planner
//! and the arm adapter on the simulated robot; every outcome is consistent with its stages, and
//! the drill handed over from the right arm is handed over in the simulation.

use eval::grasp::FramePipeline;
use eval::regrasp::{
    RegraspReport, RegraspRunner, SceneSet, Stage, evaluate_scenes, scene_recording, true_box,
};
use perception::{Models, PerceptionSettings};
use planner::stage::{PlannerSettings, PlannerStage};
use shared_types::Direction;
use std::path::PathBuf;

fn config_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../config")
}

fn runner() -> RegraspRunner {
    let settings = PerceptionSettings::default().resolve_paths(&config_dir());
    let models = Models::load(&settings.grasp_point_model, &settings.grasp_model).unwrap();
    let planner = PlannerStage::new(
        PlannerSettings {
            execute: true,
            ..PlannerSettings::default()
        }
        .resolve_paths(&config_dir()),
    )
    .unwrap();
    let arm = arm::offline::offline_settings();
    RegraspRunner {
        pipeline: FramePipeline::new(Default::default(), settings, models).unwrap(),
        planner,
        arm,
        timeout_s: 120.0,
        oracle: false,
    }
}

#[test]
fn generated_drill_scenes_are_regrasped_in_the_simulation() {
    let dir = tempfile::tempdir().unwrap();
    let (world, lib) = training::grasps::load_world(
        &[config_dir().join("objects")],
        &synth::shared_data_root(),
        1.0,
    )
    .unwrap();
    let (k, drill) = lib
        .objects
        .iter()
        .enumerate()
        .find(|(_, o)| o.name == "drill")
        .unwrap();
    let set = SceneSet {
        dir: dir.path().to_path_buf(),
        per_object: 4,
        seed: 52_000,
    };
    let d = Direction::RightToLeft;
    let path = scene_recording(&set, &world, &synth::SceneParams::default(), drill, k, d).unwrap();
    // rendered once, then reused
    let again = scene_recording(&set, &world, &synth::SceneParams::default(), drill, k, d).unwrap();
    assert_eq!(path, again);
    let libs = [lib.clone()];
    let mut runner = runner();
    let mut n = 0;
    let scenes = evaluate_scenes(&path, &mut runner, drill, &libs, d, &mut || n += 1).unwrap();
    assert_eq!((n, scenes.len()), (4, 4));
    let frames = synth::gt::read_ground_truth(&path).unwrap();
    for (o, f) in scenes.iter().zip(&frames) {
        assert_eq!((o.object.as_str(), o.direction), ("drill", "right-to-left"));
        // the outcome agrees with its stages
        assert_eq!(o.success, o.failure.is_none(), "{o:?}");
        assert_eq!(o.success, o.sim_success && o.both_in_region, "{o:?}");
        match &o.failure {
            Some((Stage::Plan, _)) => assert_ne!(o.plan.as_deref(), Some("Feasible"), "{o:?}"),
            Some((Stage::Execution, _)) => assert_eq!(o.executed, Some(false), "{o:?}"),
            _ => {}
        }
        if o.perception != "ok" {
            assert!(o.plan.is_none() && matches!(o.failure, Some((Stage::Perception, _))));
        }
        // the simulated object stands where the scene put it: on the table, the size of the drill
        let (half, pose) = true_box(f, drill);
        let b = &drill.bbox;
        for (k, h) in half.iter().enumerate() {
            assert!((2.0 * h - (b.max[k] - b.min[k])).abs() < 1e-9);
        }
        let table = runner.planner.model().collision().table().unwrap();
        let top = table.center.z + table.half_extents.z;
        let z_extent: f64 = (0..3).map(|k| half[k] * pose.rotation[6 + k].abs()).sum();
        assert!(
            (pose.translation[2] - z_extent - top).abs() < 0.02,
            "box bottom {:.3} vs table top {top:.3}",
            pose.translation[2] - z_extent
        );
    }
    assert!(
        scenes.iter().any(|o| o.success),
        "no drill scene handed over: {scenes:#?}"
    );
    let report = RegraspReport::new(4, vec![path.display().to_string()], scenes);
    assert_eq!(report.overall.scenes, 4);
    assert_eq!(report.per_object["drill"]["right-to-left"].scenes, 4);
    assert!(report.to_string().contains("over 4 scenes"));
    assert!(!report.to_string().contains("oracle"));

    // With the ground truth as the classifier, every pair offered is graspable.
    runner.oracle = true;
    let scenes = evaluate_scenes(&path, &mut runner, drill, &libs, d, &mut || ()).unwrap();
    let offered: Vec<_> = scenes.iter().filter(|o| o.pairs > 0).collect();
    assert!(!offered.is_empty(), "{scenes:#?}");
    for o in offered {
        assert!(o.both_in_region, "{o:?}");
        assert!(!matches!(o.failure, Some((Stage::Perception, _))), "{o:?}");
    }
    let mut report = RegraspReport::new(4, vec![path.display().to_string()], scenes);
    report.oracle_grasp_points = true;
    assert!(report.to_string().contains("--oracle-grasp-points"));
}
