//! The launcher over a long day: restart counts reset after a healthy run, an exit while
//! another process starts is acted on, and a killed launcher takes its processes with it.
//! The processes are plain shell commands (no readiness, no shared memory).

use regrasp_tests::launch::Launch;
use regrasp_tests::unique_prefix;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// A config of shell processes: (name, script, extra keys).
fn write_config(dir: &Path, procs: &[(&str, &str, &str)]) -> PathBuf {
    let mut text = String::from(
        "[pipeline]\nprefix = \"unused\"\nready_timeout_s = 30.0\nshutdown_timeout_s = 5.0\n",
    );
    for (name, script, extra) in procs {
        // The launcher appends `--config .. --name .. --prefix ..`: `sh -c` takes them as $0..
        text.push_str(&format!(
            "[[process]]\nname = \"{name}\"\ncommand = \"sh\"\nargs = [\"-c\", {script:?}]\n{extra}\n"
        ));
    }
    let path = dir.join("launch.toml");
    std::fs::write(&path, text).unwrap();
    path
}

#[test]
fn a_run_longer_than_healthy_after_s_resets_the_restart_count() {
    let dir = tempfile::tempdir().unwrap();
    // Each run lasts 1 s, twice healthy_after_s: without the reset the second exit would
    // exhaust max_restarts = 1 and the launcher would give up.
    let config = write_config(
        dir.path(),
        &[(
            "flaky",
            "sleep 1; exit 3",
            "notify_ready = false\nrestart = \"on-failure\"\nmax_restarts = 1\nbackoff_ms = 50\nhealthy_after_s = 0.5",
        )],
    );
    let mut launch = Launch::start("launch", &config, &unique_prefix("healthy"), &[]);
    let mut from = 0;
    for _ in 0..4 {
        from = launch.wait_line(
            from,
            &["[exited]", "flaky", "exit code 3", "restarting", "(1/1)"],
            Duration::from_secs(60),
        ) + 1;
    }
    assert!(
        !launch.seen.iter().any(|l| l.contains("gave up")),
        "{:?}",
        launch.seen
    );
    launch.stop_ok();
}

#[test]
fn a_crash_loop_still_gives_up_after_max_restarts() {
    let dir = tempfile::tempdir().unwrap();
    let config = write_config(
        dir.path(),
        &[(
            "broken",
            "exit 3",
            "notify_ready = false\nrestart = \"on-failure\"\nmax_restarts = 2\nbackoff_ms = 20\nhealthy_after_s = 30",
        )],
    );
    let mut launch = Launch::start("launch", &config, &unique_prefix("crashloop"), &[]);
    launch.wait_for(
        &["[failed]", "broken", "gave up after 2 restarts"],
        Duration::from_secs(60),
    );
    let status = launch
        .wait_exit(Duration::from_secs(60))
        .expect("the launcher ends when a required process keeps failing");
    assert_eq!(status.code(), Some(1));
}

#[test]
fn a_required_process_that_dies_while_another_starts_stops_the_launch() {
    let dir = tempfile::tempdir().unwrap();
    // `slow` never reports ready (it is not required, and its timeout is long): before the
    // fix, the death of `first` during its start went unnoticed and the launch hung on.
    let config = write_config(
        dir.path(),
        &[
            (
                "first",
                "sleep 0.5; exit 4",
                "notify_ready = false\nrestart = \"never\"",
            ),
            ("slow", "exec sleep 600", "required = false"),
        ],
    );
    let mut launch = Launch::start(
        "launch",
        &config,
        &unique_prefix("startexit"),
        &["--ready-timeout", "300"],
    );
    let status = launch
        .wait_exit(Duration::from_secs(120))
        .expect("the launch stops when a required process fails during another's start");
    assert_eq!(status.code(), Some(1), "{:?}", launch.seen);
    launch.drain();
    assert!(
        launch
            .seen
            .iter()
            .any(|l| l.contains("required process `first` failed (exit code 4)")),
        "{:?}",
        launch.seen
    );
}

fn alive(pid: i32) -> bool {
    // A zombie still answers kill(0); /proc tells it apart.
    let state = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap_or_default();
    let state = state.rsplit(')').next().unwrap_or("").trim_start();
    !(state.is_empty() || state.starts_with('Z') || state.starts_with('X'))
}

#[test]
fn a_killed_launcher_takes_its_processes_with_it() {
    let dir = tempfile::tempdir().unwrap();
    let config = write_config(
        dir.path(),
        &[("sleeper", "exec sleep 600", "notify_ready = false")],
    );
    let mut launch = Launch::start("launch", &config, &unique_prefix("orphan"), &[]);
    let pid = launch.pid_of("sleeper");
    launch.wait_for(&["process(es) ready"], Duration::from_secs(60));
    assert!(alive(pid));
    nix::sys::signal::kill(launch.pid(), nix::sys::signal::Signal::SIGKILL).unwrap();
    launch
        .wait_exit(Duration::from_secs(30))
        .expect("SIGKILL ends the launcher");
    let end = Instant::now() + Duration::from_secs(30);
    while alive(pid) && Instant::now() < end {
        std::thread::sleep(Duration::from_millis(50));
    }
    let orphaned = alive(pid);
    if orphaned {
        let _ = nix::sys::signal::kill(
            nix::unistd::Pid::from_raw(pid),
            nix::sys::signal::Signal::SIGKILL,
        );
    }
    assert!(!orphaned, "process {pid} outlived its SIGKILLed launcher");
}
