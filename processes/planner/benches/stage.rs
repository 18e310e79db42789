//! The planner stage on one grasp hypothesis, as the process runs it (IK of the giving grasp,
//! the optimisation from the guess, the move time; with `execute`, the sampled regrasp
//! sequence), per optimiser and guess, against the optimisation budget; and the regrasp
//! sequence alone (its path checks, the placement search, the sampling):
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
            "multi_start/seeds",
            OptimizerChoice::MultiStart,
            true,
            false,
        ),
        (
            "multi_start/seeds+sequence",
            OptimizerChoice::MultiStart,
            true,
            true,
        ),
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

/// The example plan's regrasp sequence: every move checked, the placement searched.
fn bench_sequence(c: &mut Criterion) {
    use planner::sequence::{SequenceInput, SequenceOptions, regrasp_sequence};
    use planner::{PlanOptions, Problem, plan};
    use robot::{RobotModel, Side};
    let m = RobotModel::default_herb();
    let p = Problem::example(&m).expect("example");
    let pl = plan(&p, &p.default_guess(), &PlanOptions::default());
    let input = SequenceInput {
        direction: planner::Direction::RightToLeft,
        q_giver_now: m.arm(Side::Right).home,
        q_giver_grasp: p.spec().q_giver,
        q_giver_handover: pl.evaluation.q_giver.expect("feasible"),
        q_taker_now: p.spec().q_taker,
        q_taker_handover: pl.evaluation.q_taker.expect("feasible"),
        object_half_extents: p.spec().object.half_extents,
        object_in_giver_hand: p.spec().object.pose_in_giver_hand,
    };
    let opts = SequenceOptions::default();
    let mut g = c.benchmark_group("regrasp_sequence");
    g.sample_size(20);
    g.bench_function("example", |b| {
        b.iter(|| regrasp_sequence(&m, black_box(&input), &opts).expect("sequence"))
    });
    g.finish();
}

criterion_group!(benches, bench_stage, bench_sequence);
criterion_main!(benches);
