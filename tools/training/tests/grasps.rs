//! Grasp synthesis end to end on generator scenes: trained on a small set, tested on held-out
//! scenes of another seed (both directions), and on the YCB objects it never saw.

use std::sync::OnceLock;
use std::sync::atomic::{AtomicUsize, Ordering};

use perception::synthesis::{GraspSynthesis, SynthesisParams};
use synth::{ObjectLibrary, RenderedPair, Scene, World};
use training::grasps::{
    CloudSource, GroundTruthCloud, SceneSet, SvmParams, evaluate, fit, load_world,
};

/// Render scale of the tests (a quarter of the pixels: fast, still 2-10 k points an object).
const SCALE: f64 = 0.5;

fn world() -> &'static (World, ObjectLibrary) {
    static W: OnceLock<(World, ObjectLibrary)> = OnceLock::new();
    W.get_or_init(|| {
        load_world(
            &[synth::config_dir().join("objects")],
            &synth::shared_data_root(),
            SCALE,
        )
        .expect("the trained objects load")
    })
}

fn model() -> &'static GraspSynthesis {
    static M: OnceLock<GraspSynthesis> = OnceLock::new();
    M.get_or_init(|| {
        let (world, lib) = world();
        let set = SceneSet {
            seed: 11,
            scenes: 96,
            points_per_scene: 16,
        };
        fit(
            world,
            lib,
            &set,
            &GroundTruthCloud::default(),
            SvmParams::default(),
            SynthesisParams::default(),
            &|| {},
        )
        .expect("training")
    })
}

#[test]
fn held_out_scenes_are_classified_and_oriented_in_both_directions() {
    let (world, lib) = world();
    let model = model();
    let set = SceneSet {
        seed: 12_345,
        scenes: 40,
        points_per_scene: 6,
    };
    let eval = evaluate(
        model,
        world,
        lib,
        &set,
        &GroundTruthCloud::default(),
        &|| {},
    )
    .unwrap();
    for r in eval.per_class(&lib.classes) {
        println!(
            "{:<14} {:>2} scenes  accuracy {:5.1}%  median error {:5.1} deg",
            r.class,
            r.test_scenes,
            100.0 * r.accuracy,
            r.median_orientation_error_deg
        );
    }
    let acc = eval.accuracy();
    let med = eval.median_error_deg();
    println!(
        "held out: {} scenes, accuracy {:.1}%, median orientation error {med:.1} deg ({} points)",
        eval.scenes.len(),
        100.0 * acc,
        eval.grasp_points()
    );
    assert!(eval.scenes.len() >= 36, "{} scenes", eval.scenes.len());
    assert!(acc >= 0.95, "class accuracy {acc}");
    assert!(med <= 15.0, "median orientation error {med} deg");
    for d in [synth::Direction::RightToLeft, synth::Direction::LeftToRight] {
        let a = eval.accuracy_of(|o| o.direction == d);
        let m = eval.median_error_of(|o| o.direction == d);
        println!("{d}: accuracy {:.1}%, median error {m:.1} deg", 100.0 * a);
        assert!(a >= 0.9, "{d}: accuracy {a}");
        assert!(m <= 15.0, "{d}: median error {m} deg");
    }
}

#[test]
fn the_cloud_source_is_a_seam_closures_plug_into() {
    let (world, lib) = world();
    let calls = AtomicUsize::new(0);
    let gt = GroundTruthCloud::default();
    let source = |w: &World, s: &Scene, p: &RenderedPair| {
        calls.fetch_add(1, Ordering::Relaxed);
        // Skip every scene of the can: the evaluation must skip it too.
        if s.class == "can" {
            return Ok(None);
        }
        gt.object_cloud(w, s, p)
    };
    let set = SceneSet {
        seed: 777,
        scenes: 6,
        points_per_scene: 4,
    };
    let eval = evaluate(model(), world, lib, &set, &source, &|| {}).unwrap();
    assert_eq!(calls.load(Ordering::Relaxed), 6);
    assert!(eval.scenes.iter().all(|s| s.class != "can"));
}

#[test]
fn ycb_objects_never_trained_on_map_to_some_class() {
    let root = synth::shared_data_root();
    if !root.join("objects").exists() {
        eprintln!(
            "skipped: no shared data at {} (set REGRASP_SHARED_DATA)",
            root.display()
        );
        return;
    }
    let (world, lib) = load_world(&[synth::config_dir().join("objects/ycb")], &root, SCALE)
        .expect("the YCB objects load");
    let model = model();
    let set = SceneSet {
        seed: 4242,
        scenes: 12,
        points_per_scene: 6,
    };
    let eval = evaluate(
        model,
        &world,
        &lib,
        &set,
        &GroundTruthCloud::default(),
        &|| {},
    )
    .unwrap();
    assert!(!eval.scenes.is_empty());
    for s in &eval.scenes {
        assert!(model.classes().contains(&s.predicted), "{s:?}");
    }
    println!(
        "YCB: {} scenes, {:.0}% mapped to their named class, median orientation error {:.1} deg",
        eval.scenes.len(),
        100.0 * eval.accuracy(),
        eval.median_error_deg()
    );
}
