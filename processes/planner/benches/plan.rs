//! One Nelder–Mead plan (Algorithm 1 from the default guess) and one cost evaluation on the
//! example problem: `cargo bench -p planner --bench plan` (the optimisers side by side on a
//! held-out phase: `cargo bench -p eval --bench optimizers`).

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use planner::cost::evaluate;
use planner::{PlanOptions, Problem, plan};
use robot::RobotModel;

fn bench_plan(c: &mut Criterion) {
    let model = RobotModel::default_herb();
    let problem = Problem::example(&model).expect("example problem");
    let guess = problem.default_guess();
    c.bench_function("evaluate/example", |b| {
        b.iter(|| evaluate(black_box(&problem), black_box(&guess)))
    });
    let mut g = c.benchmark_group("plan");
    g.sample_size(20);
    g.bench_function("nelder_mead/example", |b| {
        b.iter(|| {
            plan(
                black_box(&problem),
                black_box(&guess),
                &PlanOptions::default(),
            )
        })
    });
    g.finish();
}

criterion_group!(benches, bench_plan);
criterion_main!(benches);
