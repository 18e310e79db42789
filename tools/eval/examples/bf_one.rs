//! One problem's exact brute force on the paper grid, with its statistics:
//! `cargo run --release -p eval --example bf_one -- [problem index 0..40] [threads]`
//! (the committed reference's cost and time beside it).

use eval::optimizer::{BruteForceCache, EvalConfig, EvalGrid};
use planner::exact::{ExactProgress, exact_brute_force};
use planner::grid::{Grid, Workspace};
use planner::problem::Problem;
use robot::RobotModel;
use std::time::Instant;
use training::phases::{default_world, sample_phases};

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let index: usize = a.get(1).and_then(|s| s.parse().ok()).unwrap_or(0);
    let threads: usize = a.get(2).and_then(|s| s.parse().ok()).unwrap_or(0);
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let model = RobotModel::default_herb();
    let cfg = EvalConfig::paper(EvalGrid::Paper, 10, 1000);
    let ws = Workspace::handover(&model).expect("workspace");
    let grid = Grid::over(&ws, cfg.grid_steps.0, cfg.grid_steps.1).expect("grid");
    let world = default_world(&model).expect("world");
    let lib = synth::ObjectLibrary::load(&cfg.objects, None).expect("objects");
    let phases = sample_phases(&model, &world, &lib, 10, 1000).expect("phases");
    let reference = BruteForceCache::new(root.join("config/eval/brute_force"));
    if a.get(1).is_some_and(|s| s == "list") {
        for (i, (_, spec)) in phases.iter().enumerate() {
            let p = Problem::with_options(&model, spec.clone(), cfg.cost.clone()).expect("problem");
            if let Some((r, _)) = reference.load(&p, &grid) {
                println!("{i:2} {:7.1} s {:9} giver solves", r.seconds, r.evaluations);
            }
        }
        return;
    }
    let spec = phases[index].1.clone();
    let p = Problem::with_options(&model, spec, cfg.cost.clone()).expect("problem");
    if let Some((r, _)) = reference.load(&p, &grid) {
        println!(
            "reference: cost {} in {:.1} s, {} giver solves",
            r.cost, r.seconds, r.evaluations
        );
    }
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .expect("pool");
    let t = Instant::now();
    let phase =
        |name: &str, units: u64| eprintln!("{:7.1} s {name} ({units})", t.elapsed().as_secs_f64());
    let advance = |_n: u64| {};
    let r = pool.install(|| {
        exact_brute_force(
            &p,
            &grid,
            &ExactProgress {
                phase: &phase,
                advance: &advance,
            },
        )
    });
    println!(
        "cost {} at {:?} in {:.1} s",
        r.best.f,
        r.best.x,
        t.elapsed().as_secs_f64()
    );
    println!("{:#?}", r.stats);
}
