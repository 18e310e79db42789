//! `cargo run --release -p robot --example eval_ik -- --poses 10000 [--json] [--config PATH]`
//!
//! The TRAC-IK protocol of `robot::eval::ik::run`, ours vs. the `k` crate, on the same poses.

use std::path::PathBuf;
use std::time::Duration;

use anyhow::Context;
use clap::Parser;
use robot::eval::ik::{IkEvalOptions, run};
use robot::{RobotModel, Side};

#[derive(Parser, Debug)]
#[command(about = "IK evaluation: success rate and timing, analytic solver vs. k")]
struct Args {
    /// Number of random poses.
    #[arg(long, default_value_t = 10_000)]
    poses: usize,
    /// Print the report as JSON.
    #[arg(long)]
    json: bool,
    /// Robot config (default: the built-in HERB-like robot, equal to config/robot.toml).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Arm: right or left.
    #[arg(long, default_value = "right")]
    side: String,
    /// Random seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Time cap of k's random restarts (ms).
    #[arg(long, default_value_t = 5.0)]
    k_cap_ms: f64,
    /// Skip the k baseline.
    #[arg(long)]
    no_k: bool,
    /// k: step scale of the Jacobian solver.
    #[arg(long, default_value_t = 1.0)]
    k_multiplier: f64,
    /// k: steps per attempt before a random restart.
    #[arg(long, default_value_t = 15)]
    k_iterations: usize,
}

fn main() -> anyhow::Result<()> {
    let args = Args::parse();
    let model = match &args.config {
        Some(p) => {
            RobotModel::from_toml_file(p).with_context(|| format!("loading {}", p.display()))?
        }
        None => RobotModel::default_herb(),
    };
    let side = match args.side.as_str() {
        "right" => Side::Right,
        "left" => Side::Left,
        other => anyhow::bail!("--side: expected `right` or `left`, got `{other}`"),
    };
    anyhow::ensure!(
        args.k_cap_ms.is_finite() && args.k_cap_ms > 0.0,
        "--k-cap-ms: expected a positive number of milliseconds, got {}",
        args.k_cap_ms
    );
    let opts = IkEvalOptions {
        poses: args.poses,
        seed: args.seed,
        side,
        k_time_cap: Duration::from_secs_f64(args.k_cap_ms * 1e-3),
        run_k: !args.no_k,
        k_jacobian_multiplier: args.k_multiplier,
        k_iterations: args.k_iterations,
        ..IkEvalOptions::default()
    };
    let report = run(&model, &opts)?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        println!("{report}");
    }
    Ok(())
}
