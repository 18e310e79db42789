//! Time of the grasp synthesis per frame (classification + orientation + nearest neighbour)
//! on a generated C^G of ~20 k points: the trained model `config/models/grasps.json` when it
//! exists, otherwise a model trained here on synthetic shapes.

use criterion::{Criterion, criterion_group, criterion_main};
use glam::{Quat, Vec3};
use perception::synthesis::classify::{OneVsOneSvm, SvmParams};
use perception::synthesis::cloud::PreparedCloud;
use perception::synthesis::database::{GraspDatabase, GraspSample};
use perception::synthesis::descriptor::describe;
use perception::synthesis::orientation::estimate_frame;
use perception::synthesis::{GraspSynthesis, ModelMetadata, SynthesisParams};
use perception::{ObjectCloud, Plane};
use std::hint::black_box;

const VIEW: Vec3 = Vec3::new(0.2, 0.0, 1.3);

/// The visible half of an upright cylinder (a can), `n` points on a noisy grid.
fn can_cloud(n: usize, radius: f32, height: f32, yaw: f32) -> ObjectCloud {
    let origin = Vec3::new(0.8, -0.35, 0.55);
    let mut points = Vec::with_capacity(n);
    let mut pixels = Vec::with_capacity(n);
    let rows = (n as f32).sqrt() as usize;
    let cols = n / rows;
    let towards = (VIEW - origin).truncate().normalize();
    let a0 = towards.y.atan2(towards.x) + yaw;
    for i in 0..rows {
        for j in 0..cols {
            let a = a0 + (j as f32 / cols as f32 - 0.5) * std::f32::consts::PI * 0.95;
            let z = height * i as f32 / rows as f32;
            let jitter = 0.002 * (((i * 31 + j * 17) % 13) as f32 / 13.0 - 0.5);
            let r = radius + jitter;
            points.push(origin + Vec3::new(r * a.cos(), r * a.sin(), z));
            pixels.push(((rows - i) * 640 + 200 + j) as u32);
        }
    }
    ObjectCloud {
        points,
        pixels,
        width: 640,
        height: 480,
        table: Plane {
            normal: Vec3::Z,
            offset: -0.55,
        },
    }
}

fn synthetic_model() -> GraspSynthesis {
    let mut x = Vec::new();
    let mut y = Vec::new();
    for k in 0..40 {
        let (radius, height, label) = if k % 2 == 0 {
            (0.05, 0.14, 0)
        } else {
            (0.033, 0.2, 1)
        };
        let cloud = can_cloud(
            4000,
            radius + 0.001 * (k % 5) as f32,
            height,
            0.1 * k as f32,
        );
        let pc = PreparedCloud::new(&cloud, 4096).unwrap();
        let f = estimate_frame(&pc, VIEW);
        x.push(describe(&pc, &f, VIEW).to_f64().to_vec());
        y.push(label);
    }
    let svm = OneVsOneSvm::fit(
        &x,
        &y,
        vec!["can".into(), "bottle".into()],
        SvmParams::default(),
    )
    .unwrap();
    let samples: Vec<GraspSample> = (0..5000)
        .map(|k| {
            let a = k as f32 * 0.01;
            GraspSample {
                point: [0.05 * a.cos(), 0.05 * a.sin(), 0.0001 * k as f32 - 0.07],
                rotations: vec![Quat::from_rotation_z(a).to_array()],
            }
        })
        .collect();
    let dbs = (0..2)
        .map(|_| GraspDatabase::new(samples.clone()).unwrap())
        .collect();
    GraspSynthesis::new(
        svm,
        dbs,
        VIEW,
        SynthesisParams::default(),
        ModelMetadata::default(),
    )
    .unwrap()
}

fn bench(c: &mut Criterion) {
    let path =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/models/grasps.json");
    let (model, which) = match GraspSynthesis::load(&path) {
        Ok(m) => (m, "trained model"),
        Err(_) => (synthetic_model(), "synthetic model"),
    };
    let cloud = can_cloud(20_000, 0.051, 0.14, 0.2);
    let n = cloud.points.len();
    let right = cloud.points[n / 2];
    let left = cloud.points[n / 3];
    c.bench_function(&format!("synthesize ({n} points, {which})"), |b| {
        b.iter(|| black_box(model.synthesize(black_box(&cloud), right, left).unwrap()))
    });
    let params = model.params;
    c.bench_function("stage: prepare (checks, subsample, grid)", |b| {
        b.iter(|| black_box(PreparedCloud::new(black_box(&cloud), params.max_points).unwrap()))
    });
    let pc = PreparedCloud::new(&cloud, params.max_points).unwrap();
    c.bench_function("stage: frame", |b| {
        b.iter(|| black_box(estimate_frame(black_box(&pc), VIEW)))
    });
    let frame = estimate_frame(&pc, VIEW);
    c.bench_function("stage: descriptor", |b| {
        b.iter(|| black_box(describe(black_box(&pc), &frame, VIEW)))
    });
    let d = describe(&pc, &frame, VIEW).to_f64();
    c.bench_function("stage: classify", |b| {
        b.iter(|| black_box(model.classifier.classify(black_box(&d)).unwrap()))
    });
    let big = can_cloud(40_000, 0.051, 0.14, 0.2);
    let n = big.points.len();
    c.bench_function(&format!("synthesize ({n} points, {which})"), |b| {
        b.iter(|| black_box(model.synthesize(black_box(&big), right, left).unwrap()))
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
