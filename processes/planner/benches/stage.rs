//! The planner stage on one grasp hypothesis, as the process runs it (IK of the giving grasp,
//! the optimisation from the guess, the move time; with `execute`, the sampled regrasp
//! sequence), per optimiser and guess, against the optimisation budget:
//! `cargo bench -p planner --bench stage`.

use std::hint::black_box;
use std::path::PathBuf;

use criterion::{Criterion, criterion_group, criterion_main};
use planner::stage::{OptimizerChoice, PlannerSettings, PlannerStage, example_hypothesis};

fn bench_stage(c: &mut Criterion) {
    let seeds = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../config/models/seeds.json");
    let mut g = c.benchmark_group("planner_stage");
    g.sample_size(20);
    let cases = [
        ("cmaes/default_guess", OptimizerChoice::Cmaes, false, false),
        ("cmaes/seeds", OptimizerChoice::Cmaes, true, false),
        ("cmaes/seeds+sequence", OptimizerChoice::Cmaes, true, true),
        (
            "nelder_mead/seeds",
            OptimizerChoice::NelderMead,
            true,
            false,
        ),
        (
            "nelder_mead_then_cmaes/seeds",
            OptimizerChoice::NelderMeadThenCmaes,
            true,
            false,
        ),
    ];
    for (name, optimizer, use_seeds, execute) in cases {
        let stage = PlannerStage::new(PlannerSettings {
            optimizer,
            seeds: use_seeds.then(|| seeds.clone()),
            execute,
            ..Default::default()
        })
        .expect("settings");
        let (meta, pair) = example_hypothesis(stage.model()).expect("example hypothesis");
        g.bench_function(name, |b| {
            b.iter(|| stage.plan(black_box(&meta), black_box(&[pair]), None))
        });
    }
    g.finish();
}

criterion_group!(benches, bench_stage);
criterion_main!(benches);
