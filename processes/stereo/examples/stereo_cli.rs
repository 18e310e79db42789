//! Mounts the library's `stereo` and `eval stereo` commands the way `regrasp` does:
//!
//! ```text
//! cargo run --release -p stereo --example stereo_cli -- stereo --left L.png --right R.png -d 64 -o disp.pfm
//! cargo run --release -p stereo --example stereo_cli -- eval stereo ../shared/data/stereo/middlebury2014_Q/*
//! ```

use clap::{Parser, Subcommand};
use stereo::cli::{EvalArgs, StereoArgs, run_eval, run_stereo};

#[derive(Parser)]
#[command(
    name = "stereo_cli",
    about = "regrasp stereo commands (library example)"
)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Left disparity of a rectified pair as PFM.
    Stereo(StereoArgs),
    /// Evaluation commands.
    Eval {
        #[command(subcommand)]
        what: EvalCmd,
    },
}

#[derive(Subcommand)]
enum EvalCmd {
    /// Score the matcher on Middlebury scene directories.
    Stereo(EvalArgs),
}

fn main() -> anyhow::Result<()> {
    match Cli::parse().cmd {
        Cmd::Stereo(a) => run_stereo(&a),
        Cmd::Eval {
            what: EvalCmd::Stereo(a),
        } => run_eval(&a).map(|_| ()),
    }
}
