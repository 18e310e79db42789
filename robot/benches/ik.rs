//! Inverse kinematics from the mid-limits seed on poses of random configurations (the TRAC-IK
//! protocol's inner call), default and fast presets. `cargo bench -p robot --bench ik`

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::Isometry3;
use rand::{RngExt, SeedableRng, rngs::StdRng};
use robot::ik::{IkOptions, IkSolver};
use robot::{RobotModel, Side};

fn bench_ik(c: &mut Criterion) {
    let model = RobotModel::default_herb();
    let arm = model.arm(Side::Right);
    let solver = IkSolver::new(arm).unwrap();
    let mut rng = StdRng::seed_from_u64(6);
    let poses: Vec<Isometry3<f64>> = (0..1024)
        .map(|_| {
            let q: robot::JointVector =
                std::array::from_fn(|i| rng.random_range(arm.lower[i]..=arm.upper[i]));
            arm.fk(&q).unwrap()
        })
        .collect();
    let seed = arm.mid_limits();
    for (name, opts) in [
        ("default", IkOptions::default()),
        ("fast", IkOptions::fast()),
    ] {
        let mut i = 0;
        c.bench_function(&format!("ik/right/{name}"), |b| {
            b.iter(|| {
                i = (i + 1) & 1023;
                black_box(solver.solve(black_box(&poses[i]), &seed, &opts).is_ok())
            })
        });
    }
    // near reference: the planner's case (reference = a configuration close to the answer)
    let near: Vec<(Isometry3<f64>, robot::JointVector)> = (0..1024)
        .map(|_| {
            let q: robot::JointVector =
                std::array::from_fn(|i| rng.random_range(arm.lower[i]..=arm.upper[i]));
            let r: robot::JointVector = std::array::from_fn(|i| {
                (q[i] + rng.random_range(-0.1..0.1)).clamp(arm.lower[i], arm.upper[i])
            });
            (arm.fk(&q).unwrap(), r)
        })
        .collect();
    let opts = IkOptions::default();
    let mut i = 0;
    c.bench_function("ik/right/default_near_reference", |b| {
        b.iter(|| {
            i = (i + 1) & 1023;
            let (p, r) = &near[i];
            black_box(solver.solve(black_box(p), r, &opts).is_ok())
        })
    });
}

criterion_group!(benches, bench_ik);
criterion_main!(benches);
