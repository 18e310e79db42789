//! The checks the planner runs per candidate handover: every distance of both arms with a held
//! object (arm–arm, arm–torso, arm–table, self, arm–object, object–environment), and the
//! synchronised move time of both arms. `cargo bench -p robot --bench collision`

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::{Isometry3, Vector3};
use rand::{RngExt, SeedableRng, rngs::StdRng};
use robot::collision::{HeldObject, ObjectPlacement, SceneState};
use robot::{JointVector, RobotModel, Side};

fn bench_collision(c: &mut Criterion) {
    let model = RobotModel::default_herb();
    let mut rng = StdRng::seed_from_u64(9);
    let mut random_q = |side: Side| -> JointVector {
        let arm = model.arm(side);
        std::array::from_fn(|i| rng.random_range(arm.lower[i]..=arm.upper[i]))
    };
    let pairs: Vec<(JointVector, JointVector)> = (0..256)
        .map(|_| (random_q(Side::Right), random_q(Side::Left)))
        .collect();
    // a 0.2 m can held 5 cm in front of the right palm
    let object = HeldObject::from_bounding_box(
        Vector3::new(0.05, 0.05, 0.1),
        Isometry3::translation(0.0, 0.0, 0.05),
        ObjectPlacement::InHand(Side::Right),
    )
    .unwrap();
    let collision = model.collision();
    let mut i = 0;
    c.bench_function("collision/distances/both_arms_held_object", |b| {
        b.iter(|| {
            i = (i + 1) & 255;
            let (r, l) = &pairs[i];
            let state = SceneState {
                right: Some(r),
                left: Some(l),
                object: Some(&object),
            };
            black_box(collision.distances(&model, black_box(&state)).unwrap())
        })
    });
    let mut i = 0;
    c.bench_function("timing/dual_move_time", |b| {
        b.iter(|| {
            i = (i + 1) & 255;
            let (r, l) = &pairs[i];
            let (r2, l2) = &pairs[(i + 1) & 255];
            black_box(model.dual_move_time((r, r2), (l, l2)).unwrap())
        })
    });
}

criterion_group!(benches, bench_collision);
criterion_main!(benches);
