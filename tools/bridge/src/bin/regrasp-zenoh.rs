//! `regrasp-zenoh`: the bridge process between hosts. Started by `regrasp launch` like any
//! stage; its `[process.settings]` say which services cross and how the Zenoh session is set up.

use clap::{Args as _, FromArgMatches as _};
use runtime::ProcessArgs;
use std::process::ExitCode;

const BINARY: &str = "regrasp-zenoh";

fn main() -> ExitCode {
    // Zenoh logs its connection attempts at info; keep them for RUST_LOG=debug.
    runtime::logging::init(
        "info,zenoh=warn,zenoh_transport=warn,zenoh_link_tcp=warn,zenoh_config=warn,zenoh_runtime=warn,zenoh_task=warn",
    );
    let command = ProcessArgs::augment_args(
        clap::Command::new(BINARY)
            .about("Forwards chosen services between local shared memory and Zenoh"),
    );
    let args = match ProcessArgs::from_arg_matches(&command.get_matches()) {
        Ok(a) => a,
        Err(e) => e.exit(),
    };
    runtime::process_main(BINARY, &args, |ctx| {
        bridge::zenoh::run(&ctx).map_err(runtime::BoxError::from)
    })
}
