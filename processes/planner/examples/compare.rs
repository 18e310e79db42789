//! Nelder–Mead vs. the grid baselines on the example problem (release build):
//! `cargo run --release -p planner --example compare [angle_deg position_m]`
//! (the brute-force grid, default 45° and 0.15 m).

use std::time::Instant;

use planner::baselines::{
    HierarchicalOptions, brute_force, hierarchical_search, random_grid_search,
};
use planner::cost::{cost, evaluate};
use planner::grid::{Grid, Workspace};
use planner::nelder_mead::{NelderMeadOptions, POSE_STEPS, minimize};
use planner::reachability::{rank_cells, reachability_search};
use planner::{CostMetric, CostOptions, PlanOptions, Problem, plan};
use robot::{IkOptions, RobotModel};

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    let args: Vec<f64> = std::env::args()
        .skip(1)
        .filter_map(|a| a.parse().ok())
        .collect();
    let skip_grid = std::env::var_os("SKIP_GRID").is_some();
    let angle = args.first().copied().unwrap_or(45.0).to_radians();
    let position = args.get(1).copied().unwrap_or(0.15);
    let model = RobotModel::default_herb();
    for (name, ik) in [
        ("default IK", IkOptions::default()),
        ("fast IK", IkOptions::fast()),
    ] {
        let p = Problem::example(&model)
            .and_then(|p| {
                p.with_cost_options(CostOptions {
                    ik,
                    ..CostOptions::default()
                })
            })
            .expect("example problem");
        let guess = p.default_guess();
        let mut times = Vec::new();
        let mut result = None;
        for _ in 0..21 {
            let t = Instant::now();
            let m = minimize(
                |x| cost(&p, x),
                &guess,
                &POSE_STEPS,
                &NelderMeadOptions::default(),
            );
            times.push(t.elapsed().as_secs_f64());
            result = Some(m);
        }
        let m = result.unwrap();
        let e = evaluate(&p, &m.x);
        println!(
            "NM ({name}): median {:.1} ms, {} evaluations, {} iterations, {:?}; f = {:.4} (guess {:.4}), feasible {}",
            median(times) * 1e3,
            m.evaluations,
            m.iterations,
            m.termination,
            m.f,
            cost(&p, &guess),
            e.feasible
        );
        println!("   x = {:?}", m.x);
        for restarts in [3, 10] {
            let opts = PlanOptions {
                restarts,
                ..PlanOptions::default()
            };
            let mut times = Vec::new();
            let mut r = None;
            for _ in 0..5 {
                let t = Instant::now();
                r = Some(plan(&p, &guess, &opts));
                times.push(t.elapsed().as_secs_f64());
            }
            let r = r.unwrap();
            println!(
                "   + up to {restarts} restarts: median {:.1} ms, {} evaluations, {} runs, f = {:.4}",
                median(times) * 1e3,
                r.evaluations,
                r.runs,
                r.evaluation.cost
            );
        }
    }
    if skip_grid {
        return;
    }
    let p = Problem::example(&model).expect("example problem");
    let ws = Workspace::handover(&model).expect("workspace");
    let grid = Grid::over(&ws, angle, position).expect("grid");
    let t = Instant::now();
    let bf = brute_force(&grid, |x| cost(&p, x));
    println!(
        "brute force ({:.0}°, {position} m, {} cells, {} threads): {:.1} s, f = {:.4}, x = {:?}",
        angle.to_degrees(),
        grid.len(),
        rayon::current_num_threads(),
        t.elapsed().as_secs_f64(),
        bf.f,
        bf.x
    );
    let t = Instant::now();
    let nm = minimize(
        |x| cost(&p, x),
        &bf.x,
        &POSE_STEPS,
        &NelderMeadOptions::default(),
    );
    println!(
        "   NM from the brute-force cell (a trained seed): {:.1} ms, {} evaluations, f = {:.4}",
        t.elapsed().as_secs_f64() * 1e3,
        nm.evaluations,
        nm.f
    );
    let t = Instant::now();
    let rgs = random_grid_search(
        &Grid::paper(&model).expect("grid"),
        |x| cost(&p, x),
        5000,
        1,
    );
    println!(
        "random grid search (paper grid, 5000 cells): {:.2} s, f = {:.4}, improvements {:?}",
        t.elapsed().as_secs_f64(),
        rgs.best.f,
        rgs.improvements
    );
    let t = Instant::now();
    let h = hierarchical_search(&ws, |x| cost(&p, x), &HierarchicalOptions::default())
        .expect("hierarchical");
    println!(
        "hierarchical (3 layers, 60°/25 cm halved): {:.1} s, {} evaluations, f = {:.4}",
        t.elapsed().as_secs_f64(),
        h.evaluations,
        h.f
    );
    let t = Instant::now();
    let paper = Grid::paper(&model).expect("grid");
    let ranking = rank_cells(&p, &paper, 1_000_000, 1);
    let rs = reachability_search(&paper, &ranking, |x| cost(&p, x), 5000);
    println!(
        "reachability subspace (paper grid, 1e6 samples per arm, {} ranked cells, 5000 evaluated): {:.2} s, f = {:?}",
        ranking.len(),
        t.elapsed().as_secs_f64(),
        rs.map(|r| r.best.f)
    );
    let mt = Problem::example(&model)
        .and_then(|p| {
            p.with_cost_options(CostOptions {
                metric: CostMetric::MoveTime,
                ..CostOptions::default()
            })
        })
        .expect("example problem");
    let t = Instant::now();
    let r = plan(&mt, &mt.default_guess(), &PlanOptions::default());
    println!(
        "NM on the move-time cost: {:.1} ms, {} evaluations, {:.3} s (guess {:.3} s)",
        t.elapsed().as_secs_f64() * 1e3,
        r.evaluations,
        r.evaluation.cost,
        cost(&mt, &mt.default_guess())
    );
}
