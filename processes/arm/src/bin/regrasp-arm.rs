//! The `arm` process: ArmCommand -> the 500 Hz control loop -> the arms (sim or udp), and
//! JointState back. `regrasp-arm bench` measures the loop instead (see `arm::bench`);
//! `regrasp-arm estop | reset | hold [--config F] [--prefix P]` sends that request to a
//! running arm process (see `arm::request`).
//!
//! Settings (`[process.settings]` of the arm entry in pipeline.toml): see `arm::settings`.

use clap::{Args as _, FromArgMatches as _};
use std::process::ExitCode;

fn main() -> ExitCode {
    if std::env::args().nth(1).as_deref() == Some("bench") {
        runtime::logging::init("info");
        let args: Vec<String> = std::env::args().skip(2).collect();
        return match arm::bench::main(&args) {
            Ok(()) => ExitCode::SUCCESS,
            Err(e) => {
                eprintln!("regrasp-arm bench: {}", runtime::error_chain(e.as_ref()));
                ExitCode::FAILURE
            }
        };
    }
    let request = match std::env::args().nth(1).as_deref() {
        Some("estop") => Some(shared_types::CommandKind::EStop),
        Some("reset") => Some(shared_types::CommandKind::Reset),
        Some("hold") => Some(shared_types::CommandKind::Hold),
        _ => None,
    };
    if let Some(kind) = request {
        runtime::logging::init("warn");
        let args: Vec<String> = std::env::args().skip(2).collect();
        return match arm::request::main(kind, &args) {
            Ok(()) => ExitCode::SUCCESS,
            Err(e) => {
                eprintln!("regrasp-arm: {}", runtime::error_chain(e.as_ref()));
                ExitCode::FAILURE
            }
        };
    }
    let command = runtime::ProcessArgs::augment_args(
        clap::Command::new("regrasp-arm")
            .about("regrasp arm adapter: ArmCommand -> 500 Hz control loop -> arms; JointState"),
    );
    let args = match runtime::ProcessArgs::from_arg_matches(&command.get_matches()) {
        Ok(a) => a,
        Err(e) => e.exit(),
    };
    runtime::process_main("regrasp-arm", &args, |ctx| arm::process::run(&ctx))
}
