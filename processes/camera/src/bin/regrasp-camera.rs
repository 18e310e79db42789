//! The `camera` process: a USB stereo camera (V4L2) -> rectified StereoFrames in shared memory.
//!
//! Settings: see `camera::process`; the device, format, calibration and pose come from the
//! camera file (`config/camera.toml`, `[capture]` and `[pose]`).

use clap::{Args as _, FromArgMatches as _};
use std::process::ExitCode;

fn main() -> ExitCode {
    let command = runtime::ProcessArgs::augment_args(
        clap::Command::new("regrasp-camera")
            .about("regrasp camera process: V4L2 stereo camera -> rectified StereoFrame"),
    );
    let args = match runtime::ProcessArgs::from_arg_matches(&command.get_matches()) {
        Ok(a) => a,
        Err(e) => e.exit(),
    };
    runtime::process_main("regrasp-camera", &args, |ctx| camera::process::run(&ctx))
}
