//! The planner stage on one grasp hypothesis, as the process runs it (IK of the giving grasp,
//! the optimisation, the move time; with `execute`, the sampled regrasp sequence), against the
//! optimisation budget: `cargo bench -p planner --bench stage`.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use planner::stage::{PlannerSettings, PlannerStage, example_hypothesis};

fn bench_stage(c: &mut Criterion) {
    let mut g = c.benchmark_group("planner_stage");
    g.sample_size(20);
    for execute in [false, true] {
        let stage = PlannerStage::new(PlannerSettings {
            execute,
            ..Default::default()
        })
        .expect("default settings");
        let (meta, pair) = example_hypothesis(stage.model()).expect("example hypothesis");
        let name = if execute { "plan+sequence" } else { "plan" };
        g.bench_function(name, |b| {
            b.iter(|| stage.plan(black_box(&meta), black_box(&[pair]), None))
        });
    }
    g.finish();
}

criterion_group!(benches, bench_stage);
criterion_main!(benches);
