use anyhow::{Context as _, Result};
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

#[derive(Debug, clap::Subcommand)]
pub enum Eval {
    /// IK: TRAC-IK's protocol (random configurations -> FK -> IK from mid-limits), ours vs the k crate.
    Ik(IkArgs),
    /// Stereo: bad-1, bad-2, mean error on non-occluded pixels, density and time on Middlebury scenes.
    Stereo(stereo::cli::EvalArgs),
    /// Handover optimisers (paper Fig. 5): quality against the best solution, time, and how
    /// often each beats brute force, on 10 configurations of each of 4 objects.
    Optimizer(planner::eval::EvalOptimizerArgs),
}

#[derive(Debug, clap::Args)]
pub struct IkArgs {
    /// Number of random poses.
    #[arg(long, default_value_t = 10_000)]
    pub poses: usize,
    /// Print the report as JSON.
    #[arg(long)]
    pub json: bool,
    /// Robot config.
    #[arg(long, default_value = "config/robot.toml")]
    pub robot: PathBuf,
    /// Arm: right or left.
    #[arg(long, default_value = "right")]
    pub side: String,
    /// Random seed.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Time cap of k's random restarts per pose, ms.
    #[arg(long, default_value_t = 5.0)]
    pub k_cap_ms: f64,
    /// Skip the k baseline.
    #[arg(long)]
    pub no_k: bool,
}

pub fn run(e: Eval) -> Result<ExitCode> {
    match e {
        Eval::Ik(a) => ik(a),
        Eval::Stereo(a) => {
            stereo::cli::run_eval(&a)?;
            Ok(ExitCode::SUCCESS)
        }
        Eval::Optimizer(a) => {
            planner::eval::run_eval_optimizer(&a)?;
            Ok(ExitCode::SUCCESS)
        }
    }
}

fn ik(a: IkArgs) -> Result<ExitCode> {
    let model = robot::RobotModel::from_toml_file(&a.robot)
        .with_context(|| format!("loading {}", a.robot.display()))?;
    let side = match a.side.as_str() {
        "right" => robot::Side::Right,
        "left" => robot::Side::Left,
        other => anyhow::bail!("--side: expected `right` or `left`, got `{other}`"),
    };
    anyhow::ensure!(a.poses > 0, "--poses must be at least 1");
    anyhow::ensure!(
        a.k_cap_ms.is_finite() && a.k_cap_ms > 0.0,
        "--k-cap-ms: expected a positive number of milliseconds, got {}",
        a.k_cap_ms
    );
    let opts = robot::eval::ik::IkEvalOptions {
        poses: a.poses,
        seed: a.seed,
        side,
        k_time_cap: Duration::from_secs_f64(a.k_cap_ms * 1e-3),
        run_k: !a.no_k,
        ..Default::default()
    };
    let spinner = indicatif::ProgressBar::new_spinner();
    spinner.set_message(format!("solving {} poses with each solver", a.poses));
    spinner.enable_steady_tick(Duration::from_millis(120));
    let report = robot::eval::ik::run(&model, &opts)?;
    spinner.finish_and_clear();
    if a.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        println!("{report}");
    }
    Ok(ExitCode::SUCCESS)
}
