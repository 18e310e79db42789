//! Support for regrasp's cross-process tests (see `tests/`): building and locating binaries.

pub mod launch;

use std::path::PathBuf;
use std::sync::OnceLock;

/// The `regrasp` binary of this build profile, built on first use (integration tests cannot
/// depend on another package's binary directly), with the product's stage binaries beside it.
pub fn regrasp_bin() -> PathBuf {
    static BUILT: OnceLock<PathBuf> = OnceLock::new();
    BUILT
        .get_or_init(|| {
            let exe = std::env::current_exe().expect("test executable path");
            // target/<profile>/deps/<test> -> target/<profile>
            let dir = exe
                .parent()
                .and_then(|d| d.parent())
                .expect("target dir")
                .to_path_buf();
            let profile_release = dir.file_name().is_some_and(|n| n == "release");
            let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
            let mut cmd = std::process::Command::new(cargo);
            cmd.args([
                "build",
                "-q",
                "-p",
                "regrasp",
                "--bin",
                "regrasp",
                "-p",
                "stereo",
                "--bin",
                "regrasp-stereo",
                "-p",
                "planner",
                "--bin",
                "regrasp-planner",
                "-p",
                "camera",
                "--bin",
                "regrasp-camera",
                "-p",
                "perception",
                "--bin",
                "regrasp-perception",
                "-p",
                "bridge",
                "--bin",
                "regrasp-zenoh",
                "-p",
                "arm",
                "--bin",
                "regrasp-arm",
            ]);
            if profile_release {
                cmd.arg("--release");
            }
            let status = cmd
                .status()
                .expect("running cargo build for the regrasp binary");
            assert!(
                status.success(),
                "cargo build of the regrasp binaries failed"
            );
            let bin = dir.join("regrasp");
            assert!(bin.is_file(), "{} not found after the build", bin.display());
            bin
        })
        .clone()
}

/// A service prefix no other test (or pipeline) uses.
pub fn unique_prefix(test: &str) -> String {
    format!(
        "t_{}_{}_{}",
        test,
        std::process::id(),
        std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.subsec_nanos())
            .unwrap_or(0)
    )
}

/// Shared-memory files, except iceoryx2's one global management file.
pub fn shm_files() -> std::collections::BTreeSet<String> {
    std::fs::read_dir("/dev/shm")
        .map(|d| {
            d.filter_map(|e| e.ok())
                .map(|e| e.file_name().to_string_lossy().to_string())
                .filter(|n| n.starts_with("iox2_") && !n.ends_with(".global_mgmt"))
                .collect()
        })
        .unwrap_or_default()
}

/// Stops a `regrasp launch` child with SIGTERM, as Ctrl-C would; asserts a clean exit and that
/// no shared-memory file beyond `before` is left behind.
pub fn stop_launch_cleanly(
    launch: &mut std::process::Child,
    before: &std::collections::BTreeSet<String>,
) {
    nix::sys::signal::kill(
        nix::unistd::Pid::from_raw(launch.id() as i32),
        nix::sys::signal::Signal::SIGTERM,
    )
    .expect("signalling the launcher");
    let status = launch.wait().expect("waiting for the launcher");
    assert!(status.success(), "launcher exit: {status:?}");
    let leaked: Vec<_> = shm_files().difference(before).cloned().collect();
    assert!(leaked.is_empty(), "shared memory left behind: {leaked:?}");
}
