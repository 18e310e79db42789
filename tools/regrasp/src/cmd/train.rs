//! `regrasp train`: the offline parts that learn from example regrasps.

use anyhow::Result;
use std::path::PathBuf;
use std::process::ExitCode;

use training::seeds::{DEFAULT_SEED_PATH, TrainGrid, TrainSeedsOptions};

#[derive(Debug, clap::Subcommand)]
pub enum Train {
    /// Seed database of the planner: a sparse grid search over example regrasp phases, each
    /// best configuration stored for the nearest-neighbour guess (config/models/seeds.json).
    Seeds(SeedsArgs),
}

/// `regrasp train seeds`.
#[derive(Debug, Clone, clap::Args)]
pub struct SeedsArgs {
    /// Example regrasping phases to sample and search.
    #[arg(long, default_value_t = 150)]
    pub phases: usize,
    /// Sampling seed.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Worker threads (0: one per core).
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
    /// Output file.
    #[arg(short, long, default_value = DEFAULT_SEED_PATH)]
    pub output: PathBuf,
    /// Grid resolution.
    #[arg(long, value_enum, default_value_t = GridArg::Coarse)]
    pub grid: GridArg,
    /// Store the grid optima as found, without the Nelder–Mead refinement.
    #[arg(long)]
    pub no_polish: bool,
    /// Robot configuration (default: the built-in HERB model, equal to config/robot.toml).
    #[arg(long)]
    pub robot: Option<PathBuf>,
}

/// Resolution of the training grid ([`TrainGrid`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum GridArg {
    /// 60° and 25 cm, the hierarchical search's first layer (~17 k cells a phase).
    Coarse,
    /// 45° and 15 cm (~10× the cells).
    Fine,
}

impl From<GridArg> for TrainGrid {
    fn from(g: GridArg) -> Self {
        match g {
            GridArg::Coarse => TrainGrid::Coarse,
            GridArg::Fine => TrainGrid::Fine,
        }
    }
}

impl From<SeedsArgs> for TrainSeedsOptions {
    fn from(a: SeedsArgs) -> Self {
        Self {
            phases: a.phases,
            seed: a.seed,
            threads: a.threads,
            output: a.output,
            grid: a.grid.into(),
            no_polish: a.no_polish,
            robot: a.robot,
        }
    }
}

pub fn run(t: Train) -> Result<ExitCode> {
    match t {
        Train::Seeds(a) => training::seeds::run_train(&a.into())?,
    }
    Ok(ExitCode::SUCCESS)
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(clap::Parser)]
    struct Cli {
        #[command(flatten)]
        train: SeedsArgs,
    }

    #[test]
    fn args_parse_with_the_library_defaults() {
        let c = Cli::parse_from(["x"]);
        assert_eq!(
            TrainSeedsOptions::from(c.train),
            TrainSeedsOptions::default()
        );
        let c = Cli::parse_from(["x", "--phases", "3", "-o", "/tmp/s.json", "--grid", "fine"]);
        let o = TrainSeedsOptions::from(c.train);
        assert_eq!((o.phases, o.grid), (3, TrainGrid::Fine));
        assert_eq!(o.output, PathBuf::from("/tmp/s.json"));
        assert!(Cli::try_parse_from(["x", "--grid", "huge"]).is_err());
    }
}
