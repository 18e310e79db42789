//! The optimisers side by side from the shipped trained seeds on a held-out phase (the
//! planner's multi-start on two threads and on one, a single Nelder–Mead run, CMA-ES, and
//! argmin's Nelder–Mead as a peer):
//! `cargo bench -p eval --bench optimizers`.

use std::hint::black_box;
use std::path::Path;

use criterion::{Criterion, criterion_group, criterion_main};
use eval::optimizer::argmin_peer::{self, ArgminOptions};
use planner::cmaes::{self, CmaesOptions};
use planner::cost::cost;
use planner::multi_start::{MultiStartOptions, multi_start};
use planner::nelder_mead::POSE_STEPS;
use planner::seed_file::load_seed_database;
use planner::{PlanOptions, Problem, plan};
use robot::RobotModel;
use training::phases::{PhaseSampler, default_objects, default_world};

fn bench_optimizers(c: &mut Criterion) {
    let model = RobotModel::default_herb();
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/models/seeds.json");
    let seeds = load_seed_database(&path, &model).expect("shipped seed database");
    // a held-out coffee-can phase (the training samples with small seeds)
    let world = default_world(&model).expect("the generator's world");
    let lib = default_objects().expect("config/objects");
    let can = lib
        .objects
        .iter()
        .find(|o| o.name == "coffee_can")
        .expect("the coffee can");
    let (_, spec) = PhaseSampler::new(&model, &world, can)
        .and_then(|s| s.sample(&[synth::Direction::RightToLeft], 1, 4242))
        .expect("a reachable phase")
        .pop()
        .expect("one phase");
    let problem = Problem::new(&model, spec).expect("valid phase");
    let f = |x: &[f64; 6]| cost(&problem, x);
    let mut g = c.benchmark_group("optimizers");
    g.sample_size(20);
    for (name, parallel) in [
        ("multi_start/seeds", true),
        ("multi_start/seeds_one_thread", false),
    ] {
        let opts = MultiStartOptions {
            parallel,
            ..MultiStartOptions::default()
        };
        g.bench_function(name, |b| {
            b.iter(|| {
                let guesses = seeds.guesses(black_box(&problem), opts.candidates);
                multi_start(&problem, &guesses, &opts)
            })
        });
    }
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

criterion_group!(benches, bench_optimizers);
criterion_main!(benches);
