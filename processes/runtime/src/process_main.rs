//! The `main` every stage binary shares: logging, the context from the launcher's arguments,
//! the stage body, and one error line plus a non-zero exit instead of a panic.

use crate::args::ProcessArgs;
use crate::context::Context;
use std::process::ExitCode;

/// Runs `body` with the process's context; errors are printed as `<name>: <error chain>`.
pub fn process_main(
    name: &str,
    args: &ProcessArgs,
    body: impl FnOnce(Context) -> anyhow::Result<()>,
) -> ExitCode {
    crate::logging::init("info");
    match Context::new(args).and_then(body) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("{name}: {e:#}");
            ExitCode::FAILURE
        }
    }
}
