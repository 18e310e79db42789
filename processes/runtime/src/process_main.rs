//! The `main` every stage binary shares: the launcher's arguments, logging, the context, the
//! stage built from its settings, the one loop; one error line and a non-zero exit instead of a
//! panic.

use crate::args::ProcessArgs;
use crate::context::Context;
use crate::run::run;
use crate::stage::Stage;
use clap::{Args as _, FromArgMatches as _};
use std::process::ExitCode;

/// A boxed error of any library, printed with its source chain.
pub type BoxError = Box<dyn std::error::Error + Send + Sync>;

/// Parses the process arguments (`--config`, `--name`, `--prefix`), builds the stage with
/// `build` and runs it until SIGINT/SIGTERM. `about` is the `--help` line.
pub fn stage_main<S, E>(
    binary: &'static str,
    about: &'static str,
    build: impl FnOnce(&Context) -> Result<S, E>,
) -> ExitCode
where
    S: Stage,
    E: Into<BoxError>,
{
    let command = ProcessArgs::augment_args(clap::Command::new(binary).about(about));
    let args = match ProcessArgs::from_arg_matches(&command.get_matches()) {
        Ok(a) => a,
        Err(e) => e.exit(),
    };
    process_main(binary, &args, |ctx| {
        let stage = build(&ctx).map_err(Into::into)?;
        run(&ctx, stage)?;
        Ok(())
    })
}

/// Runs `body` with the process's context; errors are printed as `<name>: <error chain>`.
pub fn process_main(
    name: &str,
    args: &ProcessArgs,
    body: impl FnOnce(Context) -> Result<(), BoxError>,
) -> ExitCode {
    crate::logging::init("info");
    match Context::new(args).map_err(BoxError::from).and_then(body) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("{name}: {}", error_chain(e.as_ref()));
            ExitCode::FAILURE
        }
    }
}

/// `error: cause: cause ...`, the way `{:#}` prints an `anyhow::Error`.
pub fn error_chain(e: &(dyn std::error::Error + 'static)) -> String {
    let mut s = e.to_string();
    let mut source = e.source();
    while let Some(cause) = source {
        let text = cause.to_string();
        // thiserror's `transparent` and `{0}` messages repeat their source: print it once.
        if !s.ends_with(&text) {
            s.push_str(": ");
            s.push_str(&text);
        }
        source = cause.source();
    }
    s
}
