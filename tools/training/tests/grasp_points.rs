//! `regrasp train grasp-points` end to end on a handful of generated scenes: rendering with
//! augmentation, stereo, isolation, Canny, features, both fits, the model file.

use perception::classifier::GraspPointModel;
use std::path::Path;
use synth::ObjectLibrary;
use synth::camera::StereoCamera;
use synth::scene::World;
use training::grasp_points::{TrainGraspPointsOptions, train};

#[test]
fn a_small_training_run_writes_a_model_that_beats_chance() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let world = World::new(
        robot::RobotConfig::default_herb(),
        // Half resolution (320x240) keeps the debug-build test short.
        StereoCamera::default_bumblebee().scaled(0.5),
        Path::new("<built-in camera>"),
    )
    .unwrap();
    let lib = ObjectLibrary::load(&[root.join("config/objects")], None).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let opts = TrainGraspPointsOptions {
        train_scenes: 6,
        test_scenes: 3,
        pixels_per_scene: 300,
        selected_filters: 4,
        threads: 2,
        output: dir.path().join("models/gp.json"),
        ..TrainGraspPointsOptions::default()
    };
    let r = train(&opts, &world, &lib).unwrap();
    let loaded = GraspPointModel::load(&opts.output).unwrap();
    assert_eq!(loaded, r.model);
    assert_eq!(r.full.features, 459);
    assert_eq!(r.selected.features, 4 * 2 * 3 * 5);
    assert_eq!(r.skipped, (0, 0), "isolation failed on a generated scene");
    let info = &loaded.training;
    assert!(
        info.train_pixels > 500 && info.test_pixels > 200,
        "{info:?}"
    );
    // The fit separates its own (balanced) pixels: a sign or label-order slip would not.
    assert!(r.train_fit.balanced_accuracy > 0.65, "{:?}", r.train_fit);
    assert_eq!(r.ranking.len(), 17);
    // The shape features are fitted beside the filters, and the filters alone scored too.
    let shape = loaded
        .theta
        .shape
        .as_ref()
        .expect("shape features in the model");
    assert_eq!(shape.weights.len(), perception::shape::SHAPE_FEATURES);
    assert!(shape.weights.iter().any(|w| *w != 0.0));
    assert!(r.without_shape.is_some());
    assert!(info.notes.iter().any(|n| n.starts_with("shape features")));
    // Per-class θ over the same features, for classes of the library; a class without one
    // (too few scenes of it here) is named in the notes.
    assert!(!loaded.classes.is_empty());
    assert_eq!(r.classes.len(), loaded.classes.len());
    for c in &lib.classes {
        let term = loaded.classes.iter().find(|t| &t.class == c);
        match term {
            Some(t) => {
                assert_eq!(t.theta.weights.len(), loaded.theta.weights.len());
                assert!(t.theta.shape.is_some());
                assert!(t.train_pixels > 0);
            }
            None => assert!(
                info.notes
                    .iter()
                    .any(|n| n.starts_with(&format!("class `{c}`: no θ"))),
                "{:?}",
                info.notes
            ),
        }
    }
    assert!(
        loaded
            .classes
            .iter()
            .all(|t| lib.classes.contains(&t.class))
    );
    // A bad option is refused before any rendering.
    let bad = TrainGraspPointsOptions {
        selected_filters: 0,
        ..opts.clone()
    };
    assert!(train(&bad, &world, &lib).is_err());
}
