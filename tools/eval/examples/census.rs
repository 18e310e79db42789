//! Why handovers fail on the problems of `regrasp eval optimizer`: random cells of the paper's
//! grid, each evaluated, tallied by outcome (unreachable, the colliding pair, feasible), with
//! the cheapest motion seen per outcome (release build):
//! `cargo run --release -p eval --example census [configs_per_object] [cells]`.

use std::collections::BTreeMap;

use planner::Problem;
use planner::cost::{Infeasibility, evaluate};
use planner::grid::{Grid, Workspace};
use planner::problem::CostOptions;
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use robot::RobotModel;
use training::phases::{default_objects, default_world, sample_phases};

fn main() -> anyhow::Result<()> {
    let args: Vec<usize> = std::env::args()
        .skip(1)
        .filter_map(|a| a.parse().ok())
        .collect();
    let per = args.first().copied().unwrap_or(1);
    let cells = args.get(1).copied().unwrap_or(20_000);
    let model = RobotModel::default_herb();
    let world = default_world(&model)?;
    let lib = default_objects()?;
    let phases = sample_phases(&model, &world, &lib, per, 1000)?;
    let grid = Grid::over(
        &Workspace::handover(&model)?,
        planner::grid::PAPER_ANGLE_STEP,
        planner::grid::PAPER_POSITION_STEP,
    )?;
    for (phase, spec) in phases {
        let p = Problem::with_options(&model, spec, CostOptions::default())?;
        let mut rng = StdRng::seed_from_u64(1);
        let mut tally: BTreeMap<String, (usize, f64)> = BTreeMap::new();
        for _ in 0..cells {
            let x = grid.point(rng.random_range(0..grid.len()));
            let e = evaluate(&p, &x);
            let key = match &e.reason {
                None => "feasible".to_string(),
                Some(Infeasibility::Unreachable { .. }) => continue,
                Some(Infeasibility::Collision { a, b, .. }) => format!("{a} / {b}"),
                Some(r) => format!("{r:?}"),
            };
            let motion = match (e.q_giver, e.q_taker) {
                (Some(g), Some(t)) => planner::cost::motion_cost(&p, &g, &t),
                _ => f64::NAN,
            };
            let t = tally.entry(key).or_insert((0, f64::INFINITY));
            t.0 += 1;
            t.1 = t.1.min(motion);
        }
        println!(
            "{} {} {}→{}:",
            phase.object,
            phase.direction.name(),
            phase.giver_region,
            phase.taker_region
        );
        let mut rows: Vec<_> = tally.into_iter().collect();
        rows.sort_by_key(|r| std::cmp::Reverse(r.1.0));
        for (k, (n, m)) in rows {
            println!("  {n:6}  min motion {m:.3}  {k}");
        }
    }
    Ok(())
}
