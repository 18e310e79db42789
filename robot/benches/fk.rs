//! Forward kinematics per arm: hand pose in the torso frame.
//! `cargo bench -p robot --bench fk`

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use rand::{RngExt, SeedableRng, rngs::StdRng};
use robot::{JointVector, RobotModel, Side};

fn configs(model: &RobotModel, side: Side, n: usize) -> Vec<JointVector> {
    let arm = model.arm(side);
    let mut rng = StdRng::seed_from_u64(5);
    (0..n)
        .map(|_| std::array::from_fn(|i| rng.random_range(arm.lower[i]..=arm.upper[i])))
        .collect()
}

fn bench_fk(c: &mut Criterion) {
    let model = RobotModel::default_herb();
    for side in Side::BOTH {
        let arm = model.arm(side);
        let qs = configs(&model, side, 1024);
        let mut i = 0;
        c.bench_function(&format!("fk/{side}/frame_unchecked"), |b| {
            b.iter(|| {
                i = (i + 1) & 1023;
                black_box(arm.hand_frame_unchecked(black_box(&qs[i])))
            })
        });
        let mut i = 0;
        c.bench_function(&format!("fk/{side}/checked_isometry"), |b| {
            b.iter(|| {
                i = (i + 1) & 1023;
                black_box(arm.fk(black_box(&qs[i])).unwrap())
            })
        });
    }
}

criterion_group!(benches, bench_fk);
criterion_main!(benches);
