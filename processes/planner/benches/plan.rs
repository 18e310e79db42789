//! One Nelder–Mead plan (Algorithm 1 from the default guess) and one cost evaluation on the
//! example problem, and the optimisers side by side from the shipped trained seed on a held-out
//! phase: `cargo bench -p planner --bench plan`.

use std::hint::black_box;
use std::path::Path;

use criterion::{Criterion, criterion_group, criterion_main};
use planner::argmin_peer::{self, ArgminOptions};
use planner::cmaes::{self, CmaesOptions};
use planner::cost::{cost, evaluate};
use planner::examples_table::{ObjectKind, PhaseRegion, sample_phases};
use planner::nelder_mead::POSE_STEPS;
use planner::seed_file::load_seed_database;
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

fn bench_optimizers(c: &mut Criterion) {
    let model = RobotModel::default_herb();
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/models/seeds.json");
    let seeds = load_seed_database(&path, &model).expect("shipped seed database");
    // a held-out coffee-can phase (the training samples with small seeds)
    let (_, spec) = sample_phases(
        &model,
        &[ObjectKind::CoffeeCan],
        &PhaseRegion::default(),
        1,
        4242,
    )
    .pop()
    .expect("a reachable phase");
    let problem = Problem::new(&model, spec).expect("valid phase");
    let f = |x: &[f64; 6]| cost(&problem, x);
    let mut g = c.benchmark_group("optimizers");
    g.sample_size(20);
    g.bench_function("nelder_mead/seed", |b| {
        b.iter(|| {
            let guess = seeds.guess(black_box(&problem));
            plan(&problem, &guess, &PlanOptions::default())
        })
    });
    g.bench_function("nelder_mead/default_guess", |b| {
        b.iter(|| plan(&problem, &problem.default_guess(), &PlanOptions::default()))
    });
    g.bench_function("argmin_nelder_mead/seed", |b| {
        b.iter(|| {
            let guess = seeds.guess(black_box(&problem));
            argmin_peer::minimize(&f, &guess, &POSE_STEPS, &ArgminOptions::default())
        })
    });
    g.bench_function("cmaes/seed", |b| {
        b.iter(|| {
            let guess = seeds.guess(black_box(&problem));
            cmaes::minimize(f, &guess, &POSE_STEPS, &CmaesOptions::default())
        })
    });
    g.finish();
}

criterion_group!(benches, bench_plan, bench_optimizers);
criterion_main!(benches);
