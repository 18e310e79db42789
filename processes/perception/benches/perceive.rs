//! Per-frame time of each perception kernel on generated 640x480 scenes of the four objects
//! (rendered, matched by the stereo stage): denoising (isolation), pixel selection (crop, Canny,
//! features, classifier, pair) with the shipped grasp-point model and with Saxena's full 459
//! features, and the whole frame (`Perceiver::perceive`, all five components). Beside them, in
//! the same run, one bare pass over the cloud: the memory-bound floor of denoising.
//!
//! `cargo bench -p perception --bench perceive`

use criterion::{Criterion, criterion_group, criterion_main};
use glam::Vec3;
use perception::crop::Channels;
use perception::features::FeatureSpec;
use perception::isolate::{IsolationParams, IsolationScratch, isolate};
use perception::perceive::FrameInput;
use perception::pixels::{PixelInput, PixelParams, PixelScratch, select_pixels};
use perception::{Models, Perceiver, PerceptionSettings};
use shared_types::{Header, ImageEncoding, StereoFrameMeta};
use std::hint::black_box;
use std::path::Path;
use stereo::stage::{CloudFrame, StereoSettings, StereoStage};
use synth::render::{RenderOptions, Renderer};
use synth::scene::{Direction, SceneParams, World};
use synth::{ObjectLibrary, StereoCamera};

struct Frame {
    image: Vec<u8>,
    cloud: Vec<Vec3>,
    viewpoint: Vec3,
}

fn frames() -> Vec<Frame> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let world = World::new(
        robot::RobotConfig::default_herb(),
        StereoCamera::default_bumblebee(),
        Path::new("<built-in camera>"),
    )
    .unwrap();
    let lib = ObjectLibrary::load(&[root.join("config/objects")], None).unwrap();
    let mut stereo = StereoStage::new(StereoSettings {
        num_disparities: 96,
        frame: CloudFrame::Torso,
        threads: 1,
        ..StereoSettings::default()
    })
    .unwrap();
    (0..4)
        .map(|i| {
            let scene = world
                .sample_scene(
                    &lib,
                    &SceneParams {
                        direction: Direction::RightToLeft,
                        ..SceneParams::default()
                    },
                    5,
                    i,
                )
                .unwrap();
            let camera = world.camera_for(Direction::RightToLeft);
            let pair = world
                .render(
                    &mut Renderer::new(),
                    &lib,
                    &scene,
                    &RenderOptions::for_camera(&camera),
                )
                .unwrap();
            let meta = StereoFrameMeta {
                header: Header::new(1, 1),
                width: pair.width as u32,
                height: pair.height as u32,
                encoding: ImageEncoding::Rgb8.into(),
                source_index: 0,
                calibration: camera.calibration,
                camera_to_torso: synth::camera::iso_to_pose(&pair.camera_to_torso),
            };
            let mut data = pair.left.clone();
            data.extend_from_slice(&pair.right);
            let mut pts = vec![[f32::NAN; 3]; pair.width * pair.height];
            stereo.run(&meta, &data, &mut pts).unwrap();
            let t = pair.camera_to_torso.translation.vector;
            Frame {
                image: pair.left,
                cloud: pts.into_iter().map(Vec3::from_array).collect(),
                viewpoint: Vec3::new(t.x as f32, t.y as f32, t.z as f32),
            }
        })
        .collect()
}

fn bench(c: &mut Criterion) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/models");
    let models = Models::load(&root.join("grasp_points.json"), &root.join("grasps.json"))
        .expect("the shipped models (regrasp train grasp-points / grasps)");
    let frames = frames();
    let params = IsolationParams::default();
    let mut iso = IsolationScratch::default();
    let objects: Vec<_> = frames
        .iter()
        .map(|f| {
            isolate(&f.cloud, 640, 480, f.viewpoint, &params, &mut iso)
                .unwrap()
                .object
        })
        .collect();

    // What the kernels work on, so the times can be read against the paper's search space.
    {
        let mut s = PixelScratch::default();
        for (i, f) in frames.iter().enumerate() {
            let sel = select_pixels(
                PixelInput {
                    image: &f.image,
                    channels: Channels::Rgb,
                    cloud: &f.cloud,
                    object: &objects[i],
                    left_base: Vec3::new(0.351, 0.216, 0.913),
                    oracle: None,
                },
                &models.grasp_points.features,
                &models.grasp_points.folded(),
                &PixelParams::default(),
                &mut s,
            );
            eprintln!(
                "scene {i}: C^G {} points, crop {}, R {}, good {}",
                objects[i].points.len(),
                sel.space.crop,
                sel.space.region,
                sel.space.good
            );
        }
    }
    let mut g = c.benchmark_group("perception_640x480");
    g.sample_size(20);
    // The floor under any isolation: one pass over the cloud (a height per point, a count).
    g.bench_function("baseline_cloud_pass", |b| {
        let mut k = 0;
        b.iter(|| {
            let f = &frames[k % frames.len()];
            k += 1;
            let plane = objects[0].table;
            black_box(
                f.cloud
                    .iter()
                    .filter(|&&p| plane.height(p).abs() < 0.01)
                    .count(),
            )
        })
    });
    g.bench_function("denoising", |b| {
        let mut k = 0;
        b.iter(|| {
            let f = &frames[k % frames.len()];
            k += 1;
            black_box(isolate(&f.cloud, 640, 480, f.viewpoint, &params, &mut iso).is_ok())
        })
    });
    let shipped = models.grasp_points.features.clone();
    let folded = models.grasp_points.folded();
    // Saxena's 459 with the same pixel pipeline (weights are irrelevant to the time).
    let saxena = FeatureSpec {
        sqrt: shipped.sqrt,
        ..FeatureSpec::saxena()
    };
    let saxena_folded = perception::classifier::FoldedModel {
        weights: vec![1e-3; saxena.len()],
        bias: 0.0,
        shape: folded.shape.clone(),
    };
    // The shipped filters without the shape features, for what those cost.
    let image_only = perception::classifier::FoldedModel {
        shape: Vec::new(),
        ..folded.clone()
    };
    // The paper's pair alone, for the cost of the alternative pairs offered to the planner.
    let paper_pair_only = PixelParams {
        alternative_pairs: 0,
        ..PixelParams::default()
    };
    for (name, spec, model, params) in [
        ("pixel_selection", &shipped, &folded, PixelParams::default()),
        (
            "pixel_selection_paper_pair_only",
            &shipped,
            &folded,
            paper_pair_only,
        ),
        (
            "pixel_selection_image_features_only",
            &shipped,
            &image_only,
            PixelParams::default(),
        ),
        (
            "pixel_selection_saxena459",
            &saxena,
            &saxena_folded,
            PixelParams::default(),
        ),
    ] {
        let mut s = PixelScratch::default();
        g.bench_function(name, |b| {
            let mut k = 0;
            b.iter(|| {
                let i = k % frames.len();
                k += 1;
                let input = PixelInput {
                    image: &frames[i].image,
                    channels: Channels::Rgb,
                    cloud: &frames[i].cloud,
                    object: &objects[i],
                    left_base: Vec3::new(0.351, 0.216, 0.913),
                    oracle: None,
                };
                black_box(select_pixels(input, spec, model, &params, &mut s).space)
            })
        });
    }
    let mut perceiver = Perceiver::new(PerceptionSettings::default(), models);
    g.bench_function("whole_frame", |b| {
        let mut k = 0;
        b.iter(|| {
            let f = &frames[k % frames.len()];
            k += 1;
            black_box(
                perceiver
                    .perceive(FrameInput {
                        image: &f.image,
                        channels: Channels::Rgb,
                        width: 640,
                        height: 480,
                        cloud: &f.cloud,
                        viewpoint: f.viewpoint,
                        oracle: None,
                    })
                    .status,
            )
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
