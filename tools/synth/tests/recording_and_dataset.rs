//! Recordings with ground truth read back, replayable pairs, and datasets.

mod common;

use recording::mcap_read::McapPairReader;
use recording::mcap_write::Compression;
use synth::dataset::{DatasetOptions, Split, read_manifest, split_of, write_dataset};
use synth::gt::read_ground_truth;
use synth::record::{RecordOptions, write_recording};
use synth::{Renderer, SceneParams};

/// `x` after a trip through JSON text (serde_json's float parsing may move the last bit).
fn json_round<T: serde::Serialize + serde::de::DeserializeOwned>(x: &T) -> T {
    serde_json::from_str(&serde_json::to_string(x).unwrap()).unwrap()
}

#[test]
fn recording_round_trip() {
    let world = common::world(0.25);
    let lib = common::procedural();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("synth.mcap");
    let params = SceneParams {
        clutter: 2,
        ..SceneParams::default()
    };
    let opts = RecordOptions {
        scenes: 3,
        seed: 9,
        fps: 10.0,
        compression: Compression::Lz4,
    };
    let mut seen = Vec::new();
    let summary = write_recording(&path, &world, &lib, &params, &opts, |i| seen.push(i)).unwrap();
    assert_eq!(seen, [1, 2, 3]);
    assert_eq!(summary.frames, 3);
    // Ground truth reads back equal to a fresh render of the same scenes.
    let frames = read_ground_truth(&path).unwrap();
    assert_eq!(frames.len(), 3);
    let mut r = Renderer::new();
    for (i, f) in frames.iter().enumerate() {
        let scene = world.sample_scene(&lib, &params, 9, i as u32).unwrap();
        assert_eq!(f.meta.scene, json_round(&scene));
        assert_eq!(f.meta.index, i as u32);
        let mut o = synth::RenderOptions::for_camera(&world.camera);
        o.noise_seed = scene.seed;
        let pair = world.render(&mut r, &lib, &scene, &o).unwrap();
        assert!(f.matches(&pair.gt), "frame {i} ground truth differs");
        let cam = synth::camera::pose_to_iso(&f.meta.camera_to_torso);
        assert!(
            (cam.translation.vector - world.camera.camera_to_torso.translation.vector).norm()
                < 1e-12
        );
        assert!(
            cam.rotation
                .angle_to(&world.camera.camera_to_torso.rotation)
                < 1e-9
        );
        assert_eq!(
            f.meta.grasp_regions.len(),
            lib.objects[scene.object_index].grasps.len()
        );
    }
    // The pairs replay through the recording crate's reader, with the calibration.
    let mut reader = McapPairReader::open(&path, None).unwrap();
    let mut pair = recording::StereoPair::default();
    let mut n = 0;
    while reader.next_into(&mut pair).unwrap() {
        assert_eq!(
            (pair.width, pair.height),
            (world.camera.width, world.camera.height)
        );
        assert!((pair.calibration.baseline_m - 0.12).abs() < 1e-12);
        n += 1;
    }
    assert_eq!(n, 3);
}

#[test]
fn ground_truth_of_a_plain_recording_is_an_error() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("sample.mcap");
    let spec = recording::sample::SampleSpec {
        width: 64,
        height: 48,
        frames: 1,
        fps: 10.0,
    };
    recording::sample::write(&path, &spec, |_| {}).unwrap();
    // No ground-truth channels: no frames (not an error); a missing file is an error naming it.
    assert!(read_ground_truth(&path).unwrap().is_empty());
    let e = read_ground_truth(&dir.path().join("none.mcap"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("none.mcap"), "{e}");
}

#[test]
fn dataset_layout_and_splits() {
    let world = common::world(0.25);
    let lib = common::procedural();
    let dir = tempfile::tempdir().unwrap();
    let opts = DatasetOptions {
        scenes: 6,
        seed: 4,
        test_fraction: 0.5,
        orientation_points: 5,
    };
    let m = write_dataset(
        dir.path(),
        &world,
        &lib,
        &SceneParams::default(),
        &opts,
        |_| {},
    )
    .unwrap();
    assert_eq!(read_manifest(dir.path()).unwrap(), json_round(&m));
    assert_eq!(m.grasp_points.len(), 6);
    assert_eq!(m.classes, lib.classes);
    for (e, c) in m.grasp_points.iter().zip(&m.object_clouds) {
        assert_eq!(e.split, split_of(4, e.index, 0.5));
        for f in [
            "left.png",
            "right.png",
            "depth.pfm",
            "disparity.pfm",
            "object_mask.png",
            "grasp_label.png",
        ] {
            assert!(dir.path().join(&e.dir).join(f).exists(), "{}/{f}", e.dir);
        }
        let label = image::open(dir.path().join(&e.dir).join("grasp_label.png"))
            .unwrap()
            .to_luma8();
        assert_eq!(
            label.pixels().filter(|p| p.0[0] > 0).count(),
            e.grasp_pixels
        );
        let ply = std::fs::read(dir.path().join(&c.file)).unwrap();
        let header = b"end_header\n";
        let at = ply.windows(header.len()).position(|w| w == header).unwrap() + header.len();
        assert_eq!(ply.len() - at, 12 * c.points);
        assert_eq!(c.points, e.object_pixels);
        assert_eq!(m.classes[c.class_index], c.class);
    }
    // Orientation entries: unit approach vectors equal to the rotation's third column.
    let mut total = 0;
    for (split, file, count) in &m.orientations {
        let entries: Vec<synth::dataset::OrientationEntry> =
            serde_json::from_slice(&std::fs::read(dir.path().join(file)).unwrap()).unwrap();
        assert_eq!(entries.len(), *count);
        for e in &entries {
            assert_eq!(split_of(4, e.scene, 0.5), *split);
            for o in &e.orientations {
                let r = o.rotation;
                assert!(
                    (r[2] - o.approach[0]).abs() < 1e-9
                        && (r[5] - o.approach[1]).abs() < 1e-9
                        && (r[8] - o.approach[2]).abs() < 1e-9
                );
                let n = (o.approach.iter().map(|v| v * v).sum::<f64>()).sqrt();
                assert!((n - 1.0).abs() < 1e-9);
            }
        }
        total += count;
    }
    assert!(total > 0);
    // The split is a function of the seed.
    let tests: Vec<u32> = (0..200)
        .filter(|&i| split_of(4, i, 0.2) == Split::Test)
        .collect();
    assert!((20..60).contains(&tests.len()), "{}", tests.len());
    assert_ne!(
        tests,
        (0..200)
            .filter(|&i| split_of(5, i, 0.2) == Split::Test)
            .collect::<Vec<_>>()
    );
}
