//! Study of the multi-start's settings on `regrasp eval optimizer`'s 40 problems:
//! `cargo run --release -p eval --example multi_start_study -- [candidates] [starts] [cap] [scales,..] [serial]`
//! prints, per problem, the cost beside the committed brute-force optimum, then the share at
//! least as good, the median and p99 time and the evaluations.

use eval::optimizer::{BruteForceCache, EvalConfig, EvalGrid};
use planner::grid::{Grid, Workspace};
use planner::multi_start::{MultiStartOptions, multi_start};
use planner::nelder_mead::NelderMeadOptions;
use planner::problem::Problem;
use planner::seed_file::load_seed_database;
use robot::RobotModel;
use std::time::Instant;
use training::phases::{default_world, sample_phases};

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let arg = |i: usize, d: usize| a.get(i).and_then(|s| s.parse().ok()).unwrap_or(d);
    let scales: Vec<f64> = a
        .get(4)
        .map(|s| s.split(',').filter_map(|x| x.parse().ok()).collect())
        .unwrap_or_else(|| vec![0.5]);
    let scales: &'static [f64] = Box::leak(scales.into_boxed_slice());
    let opts = MultiStartOptions {
        candidates: arg(1, 64),
        starts: arg(2, 2),
        restart_scales: scales,
        nelder_mead: NelderMeadOptions {
            max_evaluations: arg(3, 2500),
            ..NelderMeadOptions::default()
        },
        parallel: a.get(5).is_none_or(|s| s != "serial"),
    };
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let model = RobotModel::default_herb();
    let seeds = load_seed_database(&root.join("config/models/seeds.json"), &model).expect("seeds");
    let cfg = EvalConfig::paper(EvalGrid::Paper, 10, 1000);
    let ws = Workspace::handover(&model).expect("workspace");
    let grid = Grid::over(&ws, cfg.grid_steps.0, cfg.grid_steps.1).expect("grid");
    let world = default_world(&model).expect("world");
    let lib = synth::ObjectLibrary::load(&cfg.objects, None).expect("objects");
    let phases = sample_phases(&model, &world, &lib, 10, 1000).expect("phases");
    let reference = BruteForceCache::new(root.join("config/eval/brute_force"));
    let (mut wins, mut times, mut evals) = (0, Vec::new(), Vec::new());
    for (i, (_, spec)) in phases.iter().enumerate() {
        let p = Problem::with_options(&model, spec.clone(), cfg.cost.clone()).expect("problem");
        let bf = reference.load(&p, &grid).expect("reference").0;
        // best of 3 timings (the machine stalls), the same result each time
        let mut best = f64::INFINITY;
        let mut plan = None;
        for _ in 0..3 {
            let t = Instant::now();
            let g = seeds.guesses(&p, opts.candidates);
            let r = multi_start(&p, &g, &opts);
            best = best.min(t.elapsed().as_secs_f64());
            plan = Some(r);
        }
        let r = plan.expect("ran");
        let win = r.evaluation.cost <= bf.cost;
        wins += usize::from(win);
        times.push(best * 1e3);
        evals.push(r.evaluations);
        println!(
            "{i:2} {:8.4} bf {:8.4} {:+6.2}% {:6.2} ms {:5} evals {}",
            r.evaluation.cost,
            bf.cost,
            100.0 * (r.evaluation.cost / bf.cost - 1.0),
            best * 1e3,
            r.evaluations,
            if win { "" } else { "MISS" }
        );
    }
    times.sort_by(f64::total_cmp);
    evals.sort();
    let q = |v: &[f64], f: f64| v[((v.len() - 1) as f64 * f).round() as usize];
    println!(
        "{opts:?}\n>=BF {wins}/{} median {:.2} ms p99 {:.2} ms max {:.2} ms, evals median {} max {}",
        times.len(),
        q(&times, 0.5),
        q(&times, 0.99),
        times[times.len() - 1],
        evals[evals.len() / 2],
        evals[evals.len() - 1]
    );
}
