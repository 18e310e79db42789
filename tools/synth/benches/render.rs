//! Rendering one 640x480 stereo pair with all ground truth (both eyes rasterised and shaded,
//! sensor noise, disparity, depth, instance, grasp labels, normals, right-visibility), the
//! shipped camera and objects. Target: <= 30 ms.
//!
//! `CARGO_TARGET_DIR=... cargo bench -p synth --bench render`

use criterion::{Criterion, criterion_group, criterion_main};
use std::hint::black_box;
use synth::{ObjectLibrary, RenderOptions, Renderer, SceneParams, StereoCamera, World};

fn bench(c: &mut Criterion) {
    let cfg = synth::config_dir();
    let robot =
        robot::RobotConfig::from_toml_file(cfg.join("robot.toml")).expect("config/robot.toml");
    let camera = StereoCamera::load(&cfg.join("camera.toml")).expect("config/camera.toml");
    let world = World::new(robot, camera, &cfg.join("camera.toml")).expect("world");
    let lib = ObjectLibrary::load(&[cfg.join("objects")], None).expect("objects");
    let mut renderer = Renderer::new();
    let mut g = c.benchmark_group("render");
    for (name, clutter) in [("pair_640x480_gt", 0), ("pair_640x480_gt_clutter5", 5)] {
        let params = SceneParams {
            clutter,
            ..SceneParams::default()
        };
        let scene = world.sample_scene(&lib, &params, 0, 0).expect("scene");
        let mut opts = RenderOptions::for_camera(&world.camera);
        opts.noise_seed = scene.seed;
        g.bench_function(name, |b| {
            b.iter(|| {
                black_box(
                    world
                        .render(&mut renderer, &lib, &scene, &opts)
                        .expect("render"),
                )
            })
        });
    }
    // The YCB mesh (15 728 faces) when the shared data is there.
    let root = synth::shared_data_root();
    if root.join("objects").exists() {
        let ycb = ObjectLibrary::load(&[cfg.join("objects/ycb/power_drill.toml")], Some(&root))
            .expect("ycb");
        let scene = world
            .sample_scene(&ycb, &SceneParams::default(), 0, 0)
            .expect("scene");
        let opts = RenderOptions::for_camera(&world.camera);
        g.bench_function("pair_640x480_gt_ycb_drill", |b| {
            b.iter(|| {
                black_box(
                    world
                        .render(&mut renderer, &ycb, &scene, &opts)
                        .expect("render"),
                )
            })
        });
    } else {
        eprintln!("skipped ycb bench: ../shared missing");
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
