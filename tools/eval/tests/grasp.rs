//! `regrasp eval grasp`: the metrics on fabricated known cases, and the whole run on a tiny
//! generated recording (half resolution, three scenes).

use eval::grasp::score::{
    ComponentTimes, SceneTruth, TOLERANCE_PX, isolation_score, near_region, score_scene,
};
use eval::grasp::{
    FrameAnnotations, FramePipeline, GraspEvalOptions, GraspReport, evaluate_recording,
};
use glam::{Quat, Vec3};
use perception::pair::Candidate;
use perception::perceive::Grasps;
use perception::synthesis::GraspOrientation;
use perception::{Models, Perception, PerceptionSettings};
use shared_types::{Component, Direction, PerceptionStatus};
use std::path::{Path, PathBuf};

const W: usize = 10;
const H: usize = 6;

/// Grasp labels: columns 0..4 region 1, the rest 0. Instance: the object on columns 0..5.
fn truth_images() -> (Vec<u8>, Vec<u8>) {
    let grasp = (0..W * H).map(|k| if k % W < 4 { 1 } else { 0 }).collect();
    let instance = (0..W * H).map(|k| if k % W < 5 { 3 } else { 2 }).collect();
    (grasp, instance)
}

fn orientation(q: Quat) -> GraspOrientation {
    GraspOrientation {
        rotation: q,
        approach: q * Vec3::Z,
        surface_normal: None,
        database_distance: 0.0,
        corrected: false,
        roll_symmetry: 1,
    }
}

fn with_pair(right: [u32; 2], left: [u32; 2], rotation: Quat) -> Perception {
    let c = |pixel| Candidate {
        pixel,
        probability: 0.95,
        point: Vec3::new(0.5, 0.0, 0.8),
    };
    Perception {
        status: PerceptionStatus::Ok,
        class: Some((0, "can".into(), vec![3])),
        grasps: Some(Grasps {
            right: c(right),
            left: c(left),
            score: 1.0,
            right_rotation: orientation(rotation),
            left_rotation: orientation(rotation),
            direction: Direction::RightToLeft,
        }),
        timings: vec![
            (Component::Denoising, 1_000_000, 3_500_000),
            (Component::PixelSelection, 3_500_000, 9_500_000),
        ],
        ..Perception::default()
    }
}

#[test]
fn pixels_in_and_out_of_the_label_image_score_one_and_zero() {
    let (grasp, instance) = truth_images();
    let truth = SceneTruth {
        width: W,
        height: H,
        instance: &instance,
        grasp: &grasp,
        class: "can",
    };
    let annotated = Quat::from_rotation_x(0.4);
    let ann = |_k: usize| Some(vec![annotated]);
    let cloud = vec![Vec3::ZERO; W * H];
    // Both inside region 1: 1, right class, zero orientation error.
    let p = with_pair([1, 1], [3, 4], annotated);
    let s = score_scene(0, "coffee_can", &truth, &p, &[], &cloud, &ann);
    assert!(s.both_in_region && s.both_in_region_tolerant, "{s:?}");
    assert_eq!(s.predicted_class.as_deref(), Some("can"));
    let e = s.right.as_ref().unwrap().orientation_error_deg.unwrap();
    assert!(e.abs() < 0.1, "{e}");
    // One outside but within 2 px of the region: 0, the tolerant variant 1.
    let p = with_pair(
        [1, 1],
        [5, 2],
        annotated * Quat::from_rotation_z(30f32.to_radians()),
    );
    let s = score_scene(1, "coffee_can", &truth, &p, &[], &cloud, &ann);
    assert!(!s.both_in_region && s.both_in_region_tolerant, "{s:?}");
    let e = s.right.as_ref().unwrap().orientation_error_deg.unwrap();
    assert!((e - 30.0).abs() < 0.1, "{e}");
    assert_eq!(s.left.as_ref().unwrap().label, 0);
    assert_eq!(s.left.as_ref().unwrap().orientation_error_deg, None);
    // Far outside: 0 and 0.
    let p = with_pair([8, 1], [9, 5], annotated);
    let s = score_scene(2, "coffee_can", &truth, &p, &[], &cloud, &ann);
    assert!(!s.both_in_region && !s.both_in_region_tolerant, "{s:?}");
    // No pair: a failure, with its status.
    let p = Perception {
        status: PerceptionStatus::NoGoodPoints,
        reason: Some("too few".into()),
        ..Perception::default()
    };
    let s = score_scene(3, "drill", &truth, &p, &[], &cloud, &ann);
    assert!(!s.both_in_region && s.right.is_none());
    assert!(
        near_region(&truth, [5, 0], TOLERANCE_PX) && !near_region(&truth, [6, 0], TOLERANCE_PX)
    );

    let scores: Vec<_> = (0..4)
        .map(|i| {
            let p = match i {
                0 => with_pair([1, 1], [3, 4], annotated),
                1 => with_pair([1, 1], [5, 2], annotated),
                2 => with_pair([8, 1], [9, 5], annotated),
                _ => Perception {
                    status: PerceptionStatus::NoGoodPoints,
                    ..Perception::default()
                },
            };
            score_scene(
                i,
                if i < 3 { "coffee_can" } else { "drill" },
                &truth,
                &p,
                &[],
                &cloud,
                &ann,
            )
        })
        .collect();
    let r = GraspReport::new("test".into(), scores);
    assert_eq!(r.overall.scenes, 4);
    assert_eq!(r.overall.pairs, 3);
    assert!((r.overall.both_in_region - 0.25).abs() < 1e-9);
    assert!((r.overall.both_in_region_tolerant - 0.5).abs() < 1e-9);
    assert!((r.overall.class_accuracy - 0.75).abs() < 1e-9);
    assert_eq!(r.per_object["coffee_can"].both_in_region, 1.0 / 3.0);
    assert_eq!(r.per_object["drill"].pairs, 0);
    assert_eq!(r.status["ok"], 3);
    assert_eq!(r.status["no_good_points"], 1);
    let den = r.times.iter().find(|t| t.component == "denoising").unwrap();
    assert_eq!((den.frames, den.budget_ms), (3, Some(3.0)));
    assert!((den.p50_ms - 2.5).abs() < 1e-9);
    assert!(r.to_string().contains("coffee_can"));
}

#[test]
fn isolation_precision_and_recall_on_a_known_mask() {
    let (grasp, instance) = truth_images();
    let truth = SceneTruth {
        width: W,
        height: H,
        instance: &instance,
        grasp: &grasp,
        class: "can",
    };
    // Depth on every pixel but column 0: the object has 4 x 6 = 24 pixels with depth.
    let cloud: Vec<Vec3> = (0..W * H)
        .map(|k| if k % W == 0 { Vec3::NAN } else { Vec3::ONE })
        .collect();
    // C^G: columns 1..3 of the object (18 px) plus 4 table pixels of column 7.
    let mut cg: Vec<u32> = (0..W * H)
        .filter(|k| (1..4).contains(&(k % W)))
        .map(|k| k as u32)
        .collect();
    cg.extend((0..4).map(|r| (r * W + 7) as u32));
    let s = isolation_score(&truth, &cloud, &cg);
    assert!((s.precision - 18.0 / 22.0).abs() < 1e-9, "{s:?}");
    assert!((s.recall - 18.0 / 24.0).abs() < 1e-9, "{s:?}");
    // The wrong thing isolated: only table pixels.
    let s = isolation_score(&truth, &cloud, &[7, 8, 9]);
    assert_eq!(s.precision, 0.0);
    assert_eq!(s.recall, 0.0);
    assert!(isolation_score(&truth, &cloud, &[]).precision.is_nan());
    let t = ComponentTimes::from_timings(&[
        (Component::Classification, 0, 500_000),
        (Component::Orientation, 0, 250_000),
        (Component::NearestNeighbour, 0, 250_000),
    ]);
    assert!((t.synthesis().unwrap() - 1.0).abs() < 1e-12);
}

fn config_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../config")
}

fn pipeline() -> FramePipeline {
    let settings = PerceptionSettings::default().resolve_paths(&config_dir());
    let models = Models::load(&settings.grasp_point_model, &settings.grasp_model).unwrap();
    FramePipeline::new(Default::default(), settings, models).unwrap()
}

fn tiny_recording(path: &Path) -> synth::ObjectLibrary {
    let (world, lib) = training::grasps::load_world(
        &[config_dir().join("objects")],
        &synth::shared_data_root(),
        0.5,
    )
    .unwrap();
    synth::record::write_recording(
        path,
        &world,
        &lib,
        &synth::SceneParams::default(),
        &synth::record::RecordOptions {
            scenes: 3,
            seed: 4242,
            fps: 10.0,
            compression: recording::mcap_write::Compression::Lz4,
        },
        |_| {},
    )
    .unwrap();
    lib
}

#[test]
fn a_generated_recording_is_scored_against_its_ground_truth() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("tiny.mcap");
    let lib = tiny_recording(&path);
    let libs = [lib];
    let mut calls = Vec::new();
    let report = evaluate_recording(
        &path,
        &mut pipeline(),
        &libs,
        GraspEvalOptions::default(),
        &mut |d, n| calls.push((d, n)),
    )
    .unwrap();
    assert_eq!(calls, vec![(1, 3), (2, 3), (3, 3)]);
    assert_eq!(report.overall.scenes, 3);
    assert_eq!(report.status.values().sum::<usize>(), 3);
    let frames = synth::gt::read_ground_truth(&path).unwrap();
    for (s, f) in report.scenes.iter().zip(&frames) {
        assert_eq!(s.object, f.meta.scene.object);
        assert!(s.times_ms.denoising.is_some(), "{s:?}");
        if let Some(i) = s.isolation {
            assert!(
                (0.0..=1.0).contains(&i.precision) && (0.0..=1.0).contains(&i.recall),
                "{i:?}"
            );
        }
        // The headline figure agrees with the label image read back independently.
        if let (Some(r), Some(l)) = (&s.right, &s.left) {
            let w = f.meta.width as usize;
            let at = |p: [u32; 2]| f.grasp[p[1] as usize * w + p[0] as usize];
            assert_eq!(s.both_in_region, at(r.pixel) > 0 && at(l.pixel) > 0);
        } else {
            assert!(!s.both_in_region && s.status != "ok");
        }
        // Annotations exist on graspable pixels and match themselves, none elsewhere.
        let ann = FrameAnnotations::new(f, &libs);
        assert!(ann.has_object());
        let k = f
            .grasp
            .iter()
            .position(|&g| g > 0)
            .expect("a graspable pixel");
        let a = ann.at(k).expect("annotated");
        assert!(!a.is_empty());
        let e = perception::synthesis::metric::orientation_error(
            a[0],
            &a,
            perception::synthesis::metric::HandSymmetry::None,
        )
        .unwrap();
        assert!(e < 1e-3, "{e}");
        let z = f.grasp.iter().position(|&g| g == 0).unwrap();
        assert!(ann.at(z).is_none());
    }
    // --limit.
    let r = evaluate_recording(
        &path,
        &mut pipeline(),
        &libs,
        GraspEvalOptions { limit: Some(1) },
        &mut |_, _| {},
    )
    .unwrap();
    assert_eq!(r.overall.scenes, 1);
    let json = serde_json::to_value(&r).unwrap();
    assert_eq!(json["overall"]["scenes"], 1);
}

#[test]
fn bad_input_is_an_error_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let libs: [synth::ObjectLibrary; 0] = [];
    // Not an MCAP at all.
    let junk = dir.path().join("junk.mcap");
    std::fs::write(&junk, b"this is not a recording").unwrap();
    let e = evaluate_recording(
        &junk,
        &mut pipeline(),
        &libs,
        Default::default(),
        &mut |_, _| {},
    )
    .unwrap_err();
    assert!(format!("{e:#}").contains("junk.mcap"), "{e:#}");
    // A replayable recording without ground truth.
    let plain = dir.path().join("plain.mcap");
    let spec = recording::sample::SampleSpec {
        width: 64,
        height: 48,
        frames: 1,
        fps: 10.0,
    };
    recording::sample::write(&plain, &spec, |_| {}).unwrap();
    let e = evaluate_recording(
        &plain,
        &mut pipeline(),
        &libs,
        Default::default(),
        &mut |_, _| {},
    )
    .unwrap_err();
    let m = format!("{e:#}");
    assert!(
        m.contains("plain.mcap") && m.contains("no ground truth"),
        "{m}"
    );
    // Missing.
    let e = evaluate_recording(
        &dir.path().join("absent.mcap"),
        &mut pipeline(),
        &libs,
        Default::default(),
        &mut |_, _| {},
    )
    .unwrap_err();
    assert!(format!("{e:#}").contains("absent.mcap"), "{e:#}");
}
