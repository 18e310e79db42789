//! `regrasp`: the one command users type. A thin dispatcher over the libraries.

mod cmd;
mod fig2;
mod plot;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

#[derive(Parser)]
#[command(name = "regrasp", version, about = "In-air bimanual regrasping: process set, replay, record, monitor, benchmarks", long_about = None)]
#[command(
    after_help = "Logs: set RUST_LOG (e.g. RUST_LOG=debug). Config: config/pipeline.toml by default (REGRASP_CONFIG)."
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

// Parsed once at start-up: the size of the largest verb's arguments does not matter.
#[allow(clippy::large_enum_variant)]
#[derive(Subcommand)]
enum Command {
    /// Start the process set of a pipeline config, supervise it, stop it on Ctrl-C.
    Launch(cmd::launch::Args),
    /// Feed recorded stereo frames (MCAP, Middlebury or numbered-pair folder) into the pipeline.
    Replay(cmd::replay::Args),
    /// Record live topics to an MCAP file (opens in Foxglove).
    Record(cmd::record::Args),
    /// Live rate and latency per stage and paper component, against the budgets.
    Monitor(cmd::monitor::Args),
    /// Step a paused replay by one or more frames.
    Step(cmd::step::Args),
    /// Left disparity of a rectified pair as a Middlebury PFM (the stereo stage's matcher).
    Stereo(cmd::stereo::StereoArgs),
    /// The live stereo camera: list the V4L2 devices, check the configured one.
    #[command(subcommand)]
    Camera(cmd::camera::Camera),
    /// Stereo and perception on one rectified pair: the grasp hypothesis and each component's time.
    Perceive(cmd::perceive::Args),
    /// Stereo and perception on one frame of a recording, drawn as the paper's Fig. 2 (PNG).
    Inspect(cmd::inspect::Args),
    /// Write the bundled sample recording (a procedural stereo scene).
    Sample(cmd::sample::Args),
    /// The main job on bundled data: generated scenes of the paper objects, pipeline, replay and monitor.
    Demo(cmd::demo::Args),
    /// Benchmarks measured against a bare baseline in the same run.
    #[command(subcommand)]
    Bench(cmd::bench::Bench),
    /// Evaluations against ground truth and peers, side by side in the same run.
    #[command(subcommand)]
    Eval(cmd::eval::Eval),
    /// Generated world: rendered stereo scenes with ground truth as a replayable recording
    /// (`synth -o rec.mcap`), or training sets (`synth dataset`).
    Synth(synth::cli::SynthArgs),
    /// Offline training from example regrasps.
    #[command(subcommand)]
    Train(cmd::train::Train),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    // The benchmark's child process stays quiet so its logs do not mix into the report.
    let quiet = matches!(cli.command, Command::Bench(cmd::bench::Bench::IpcChild(_)));
    // Zenoh reports its sessions at info (bench ipc --zenoh opens several): warnings only.
    // Evaluations run the stages in-process, scene after scene: their per-scene logs (the arm
    // adapter's mode changes, the planner's infeasible plans) are in the report already.
    let eval = matches!(cli.command, Command::Eval(_));
    runtime::logging::init(if quiet {
        "warn"
    } else if eval {
        "info,zenoh=warn,arm=warn,planner=warn,perception=warn,stereo=warn"
    } else {
        "info,zenoh=warn"
    });
    let result = match cli.command {
        Command::Launch(a) => cmd::launch::run(a),
        Command::Replay(a) => cmd::replay::run(a),
        Command::Record(a) => cmd::record::run(a),
        Command::Monitor(a) => cmd::monitor::run(a),
        Command::Step(a) => cmd::step::run(a),
        Command::Sample(a) => cmd::sample::run(a),
        Command::Stereo(a) => cmd::stereo::run_stereo(&a).map(|()| ExitCode::SUCCESS),
        Command::Demo(a) => cmd::demo::run(a),
        Command::Perceive(a) => cmd::perceive::run(a),
        Command::Camera(c) => cmd::camera::run(c),
        Command::Inspect(a) => cmd::inspect::run(a),
        Command::Bench(b) => cmd::bench::run(b),
        Command::Eval(e) => cmd::eval::run(e),
        Command::Train(t) => cmd::train::run(t),
        Command::Synth(a) => synth::cli::run_synth(&a).map(|()| ExitCode::SUCCESS),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
