//! `regrasp train`: the offline parts that learn from example regrasps.

use anyhow::Result;
use std::process::ExitCode;

#[derive(Debug, clap::Subcommand)]
pub enum Train {
    /// Seed database of the planner: a sparse grid search over example regrasp phases, each
    /// best configuration stored for the nearest-neighbour guess (config/models/seeds.json).
    Seeds(planner::train::TrainArgs),
}

pub fn run(t: Train) -> Result<ExitCode> {
    match t {
        Train::Seeds(a) => planner::train::run_train(&a)?,
    }
    Ok(ExitCode::SUCCESS)
}
