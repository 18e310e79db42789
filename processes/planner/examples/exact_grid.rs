//! The branch-and-bound brute force on the example problem (release build):
//! `cargo run --release -p planner --example exact_grid [angle_deg position_m] [--check]
//! [--left-to-right]` (default: the paper's 10° and 0.05 m; `--check` also runs the plain
//! exhaustive search and compares optimum and time; `--left-to-right` mirrors the problem).

use std::time::Instant;

use planner::Problem;
use planner::baselines::brute_force;
use planner::cost::cost;
use planner::exact::{ExactProgress, exact_brute_force};
use planner::grid::{Grid, Workspace};
use robot::RobotModel;

fn main() {
    let check = std::env::args().any(|a| a == "--check");
    let mirror = std::env::args().any(|a| a == "--left-to-right");
    let args: Vec<f64> = std::env::args()
        .skip(1)
        .filter_map(|a| a.parse().ok())
        .collect();
    let angle = args.first().copied().unwrap_or(10.0).to_radians();
    let position = args.get(1).copied().unwrap_or(0.05);
    let model = RobotModel::default_herb();
    let mut p = Problem::example(&model).expect("example problem");
    if mirror {
        let spec = p.spec().mirrored(&model).expect("mirrored example");
        p = Problem::new(&model, spec).expect("mirrored problem");
    }
    println!("{:?}", p.spec().direction);
    let grid =
        Grid::over(&Workspace::handover(&model).expect("box"), angle, position).expect("grid");
    println!(
        "grid {:.0}°/{position} m: {} cells ({:?})",
        angle.to_degrees(),
        grid.len(),
        grid.axes.map(|a| a.count)
    );
    let t = Instant::now();
    let r = exact_brute_force(&p, &grid, &ExactProgress::none());
    let s = t.elapsed().as_secs_f64();
    println!("exact: cost {:.6} at {:?} in {s:.2} s", r.best.f, r.best.x);
    println!("{:#?}", r.stats);
    if check {
        let t = Instant::now();
        let b = brute_force(&grid, |x| cost(&p, x));
        let sb = t.elapsed().as_secs_f64();
        println!(
            "plain: cost {:.6} at {:?} in {sb:.2} s; same: {}; speed-up {:.1}x",
            b.f,
            b.x,
            b.x == r.best.x && b.f == r.best.f,
            sb / s
        );
    }
}
