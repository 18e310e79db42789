//! The product's processes over shared memory: `regrasp launch` starts a passthrough chain and
//! `regrasp replay`; every frame must arrive in order, intact, with its stamps; a stage killed
//! with SIGKILL under `restart = "on-failure"` comes back and the chain resumes.

use iceoryx2::prelude::*;
use iceoryx2::waitset::WaitSetRunResult;
use recording::StereoPair;
use recording::sample::{self, SampleSpec};
use regrasp_tests::launch::Launch;
use regrasp_tests::{regrasp_bin, shm_files, unique_prefix};
use runtime::config::PipelineConfig;
use runtime::{Ipc, Receiver};
use shared_types::topic::Meta as _;
use shared_types::{Component, ServiceNames, StereoFrame};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// The tests share /dev/shm bookkeeping: run them one at a time.
static SERIAL: Mutex<()> = Mutex::new(());

const W: u32 = 160;
const H: u32 = 120;

fn write_recording(dir: &Path, frames: u32) -> (PathBuf, Vec<u64>) {
    let spec = SampleSpec {
        width: W,
        height: H,
        frames,
        fps: 30.0,
    };
    let path = dir.join("rec.mcap");
    sample::write(&path, &spec, |_| {}).unwrap();
    let mut p = StereoPair::default();
    let sums = (0..frames)
        .map(|i| {
            sample::render(&spec, i, &mut p);
            p.checksum()
        })
        .collect();
    (path, sums)
}

fn write_config(dir: &Path, queue: &str, pass1_restart: &str, replay_args: &[&str]) -> PathBuf {
    let (queue, depth) = if queue == "fifo" {
        ("fifo", 64)
    } else {
        ("latest", 1)
    };
    let args: Vec<String> = replay_args.iter().map(|a| format!("{a:?}")).collect();
    let text = format!(
        r#"
[pipeline]
prefix = "unused"
ready_timeout_s = 30.0
[frame]
width = {W}
height = {H}
[services.frames]
type = "StereoFrame"
queue = "{queue}"
depth = {depth}
[services.a]
type = "StereoFrame"
queue = "{queue}"
depth = {depth}
[services.b]
type = "StereoFrame"
queue = "{queue}"
depth = {depth}
[[process]]
name = "pass1"
command = "regrasp-passthrough"
inputs = {{ frame = "frames" }}
outputs = {{ frame = "a" }}
components = ["denoising"]
restart = "{pass1_restart}"
backoff_ms = 50
[[process]]
name = "pass2"
command = "regrasp-passthrough"
inputs = {{ frame = "a" }}
outputs = {{ frame = "b" }}
components = ["pixel_selection"]
[[process]]
name = "replay"
command = "regrasp"
args = [{}]
outputs = {{ frame = "frames" }}
"#,
        args.join(", ")
    );
    let path = dir.join("pipeline.toml");
    std::fs::write(&path, text).unwrap();
    path
}

/// `regrasp launch` of a chain config (the launcher finds `regrasp-passthrough` beside
/// `regrasp`: both live in target/<profile>).
fn launch(config: &Path, prefix: &str) -> Launch {
    assert!(Path::new(env!("CARGO_BIN_EXE_regrasp-passthrough")).is_file());
    Launch::start("launch", config, prefix, &[])
}

/// What the test sees of one frame at the end of the chain.
struct Seen {
    seq: u64,
    checksum: u64,
    source_index: u32,
    acquisition: shared_types::Stamp,
    denoising: shared_types::Stamp,
    pixel_selection: shared_types::Stamp,
}

/// Subscribes to service `b` at the end of the chain.
struct Tail {
    _node: Node<Ipc>,
    rx: Receiver<StereoFrame>,
    ws: WaitSet<Ipc>,
}

impl Tail {
    fn open(config: &Path, prefix: &str) -> Tail {
        let cfg = PipelineConfig::load(config).unwrap();
        let names = ServiceNames::new(prefix).unwrap();
        let node = NodeBuilder::new()
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<Ipc>()
            .unwrap();
        let rx = Receiver::open(&node, &cfg, &names, "b").unwrap();
        let ws = WaitSetBuilder::new()
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<Ipc>()
            .unwrap();
        Tail {
            _node: node,
            rx,
            ws,
        }
    }

    /// Collects frames until `until` says stop or the timeout passes.
    fn collect(&self, timeout: Duration, mut until: impl FnMut(&[Seen]) -> bool) -> Vec<Seen> {
        let guard = self.ws.attach_notification(self.rx.listener()).unwrap();
        let end = Instant::now() + timeout;
        let mut seen = Vec::new();
        while Instant::now() < end && !until(&seen) {
            let r = self
                .ws
                .wait_and_process_once_with_timeout(
                    |_| CallbackProgression::Continue,
                    Duration::from_millis(200),
                )
                .unwrap();
            assert!(!matches!(
                r,
                WaitSetRunResult::TerminationRequest | WaitSetRunResult::Interrupt
            ));
            self.rx.clear_events();
            while let Some(s) = self.rx.receive().unwrap() {
                let m = s.user_header();
                let h = m.header();
                seen.push(Seen {
                    seq: h.seq,
                    checksum: recording::pair::checksum(&[s.payload()]),
                    source_index: m.source_index,
                    acquisition: h.stamp(Component::Acquisition),
                    denoising: h.stamp(Component::Denoising),
                    pixel_selection: h.stamp(Component::PixelSelection),
                });
            }
        }
        drop(guard);
        seen
    }
}

#[test]
fn every_replayed_frame_arrives_in_order_intact_and_stamped() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let shm_before = shm_files();
    let dir = tempfile::tempdir().unwrap();
    let frames = 25;
    let (rec, sums) = write_recording(dir.path(), frames);
    let config = write_config(
        dir.path(),
        "fifo",
        "never",
        &["replay", &rec.display().to_string(), "--rate", "0"],
    );
    let prefix = unique_prefix("chain");
    let tail = Tail::open(&config, &prefix);
    let mut launch = launch(&config, &prefix);
    launch.wait_for(&["process(es) ready"], Duration::from_secs(90));
    let seen = tail.collect(Duration::from_secs(90), |s| s.len() >= frames as usize);
    launch.wait_for(
        &["[exited]", "replay", "exit code 0"],
        Duration::from_secs(30),
    );
    let status = launch.stop();
    assert!(status.success(), "launcher exit: {status:?}");

    assert_eq!(
        seen.len(),
        frames as usize,
        "every frame arrives exactly once"
    );
    for (i, f) in seen.iter().enumerate() {
        assert_eq!(f.seq, i as u64 + 1, "in order");
        assert_eq!(f.source_index, i as u32);
        assert_eq!(f.checksum, sums[i], "frame {i} content intact");
        // Stamps appended along the chain, in order: replay, pass1, pass2.
        assert!(
            f.acquisition.is_set() && f.denoising.is_set() && f.pixel_selection.is_set(),
            "frame {i} stamps"
        );
        assert!(f.acquisition.start_ns <= f.acquisition.end_ns);
        assert!(
            f.acquisition.end_ns <= f.denoising.start_ns,
            "frame {i}: pass1 starts after replay published"
        );
        assert!(
            f.denoising.end_ns <= f.pixel_selection.start_ns,
            "frame {i}: pass2 starts after pass1 published"
        );
    }
    // Everything the pipeline created is gone (the test's own subscriber goes first).
    drop(tail);
    let leaked: Vec<_> = shm_files().difference(&shm_before).cloned().collect();
    assert!(leaked.is_empty(), "shared memory left behind: {leaked:?}");
}

#[test]
fn a_stage_killed_with_sigkill_is_restarted_and_the_chain_resumes() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let shm_before = shm_files();
    let dir = tempfile::tempdir().unwrap();
    let (rec, _) = write_recording(dir.path(), 10);
    let config = write_config(
        dir.path(),
        "latest",
        "on-failure",
        &[
            "replay",
            &rec.display().to_string(),
            "--rate",
            "1",
            "--loop",
        ],
    );
    let prefix = unique_prefix("restart");
    let tail = Tail::open(&config, &prefix);
    let mut launch = launch(&config, &prefix);
    let pid = launch.pid_of("pass1");
    launch.wait_for(&["process(es) ready"], Duration::from_secs(90));
    let before = tail.collect(Duration::from_secs(60), |s| s.len() >= 5);
    assert!(
        before.len() >= 5,
        "frames flow before the kill ({} seen)",
        before.len()
    );
    let last_before = before.last().unwrap().seq;

    nix::sys::signal::kill(
        nix::unistd::Pid::from_raw(pid),
        nix::sys::signal::Signal::SIGKILL,
    )
    .unwrap();
    launch.wait_for(
        &["[exited]", "pass1", "signal 9", "restarting"],
        Duration::from_secs(30),
    );
    let restarted = launch.wait_for(&["[ready]", "pass1", "restart 1"], Duration::from_secs(60));
    assert!(
        !restarted.contains(&format!("pid {pid} ")),
        "a new process: {restarted}"
    );

    let after = tail.collect(Duration::from_secs(60), |s| {
        s.iter().filter(|f| f.seq > last_before + 2).count() >= 5
    });
    let resumed: Vec<u64> = after
        .iter()
        .map(|f| f.seq)
        .filter(|&s| s > last_before + 2)
        .collect();
    assert!(
        resumed.len() >= 5,
        "the chain resumes after the restart: {resumed:?}"
    );
    assert!(
        resumed.windows(2).all(|w| w[0] < w[1]),
        "still in order: {resumed:?}"
    );

    let status = launch.stop();
    assert!(status.success(), "launcher exit: {status:?}");
    drop(tail);
    let leaked: Vec<_> = shm_files().difference(&shm_before).cloned().collect();
    assert!(
        leaked.is_empty(),
        "shared memory left behind (including the killed stage's): {leaked:?}"
    );
}

#[test]
fn a_join_stage_pairs_two_streams_by_sequence_number() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    assert!(Path::new(env!("CARGO_BIN_EXE_regrasp-test-join")).is_file());
    let dir = tempfile::tempdir().unwrap();
    let frames = 15;
    let (rec, sums) = write_recording(dir.path(), frames);
    let rec = rec.display().to_string();
    // frames -> pass1 -> a; (frames, a) -> join -> b
    let text = format!(
        r#"
[pipeline]
prefix = "unused"
ready_timeout_s = 30.0
[frame]
width = {W}
height = {H}
[services.frames]
type = "StereoFrame"
queue = "fifo"
depth = 64
max_borrowed = 8
[services.a]
type = "StereoFrame"
queue = "fifo"
depth = 64
max_borrowed = 8
[services.b]
type = "StereoFrame"
queue = "fifo"
depth = 64
[[process]]
name = "pass1"
command = "regrasp-passthrough"
inputs = {{ frame = "frames" }}
outputs = {{ frame = "a" }}
components = ["denoising"]
[[process]]
name = "join"
command = "regrasp-test-join"
inputs = {{ a = "frames", b = "a" }}
outputs = {{ joined = "b" }}
components = ["pixel_selection"]
[[process]]
name = "replay"
command = "regrasp"
args = ["replay", "{rec}", "--rate", "0"]
outputs = {{ frame = "frames" }}
"#
    );
    let config = dir.path().join("pipeline.toml");
    std::fs::write(&config, text).unwrap();
    let prefix = unique_prefix("join");
    let tail = Tail::open(&config, &prefix);
    let mut launch = launch(&config, &prefix);
    launch.wait_for(&["process(es) ready"], Duration::from_secs(90));
    let seen = tail.collect(Duration::from_secs(90), |s| s.len() >= frames as usize);
    let status = launch.stop();
    assert!(status.success(), "launcher exit: {status:?}");
    assert_eq!(
        seen.iter().map(|f| f.seq).collect::<Vec<_>>(),
        (1..=frames as u64).collect::<Vec<_>>()
    );
    for (i, f) in seen.iter().enumerate() {
        assert_eq!(f.checksum, sums[i]);
        // The join carries the stamps of both inputs: acquisition (frames) and denoising (a).
        assert!(
            f.acquisition.is_set() && f.denoising.is_set() && f.pixel_selection.is_set(),
            "frame {i}"
        );
        assert!(f.denoising.end_ns <= f.pixel_selection.start_ns);
    }
}

#[test]
fn record_and_monitor_see_the_replayed_frames() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let shm_before = shm_files();
    let dir = tempfile::tempdir().unwrap();
    let frames = 12;
    let (rec, sums) = write_recording(dir.path(), frames);
    let out = dir.path().join("recorded.mcap");
    let text = format!(
        r#"
[pipeline]
prefix = "unused"
ready_timeout_s = 30.0
[frame]
width = {W}
height = {H}
[services.frames]
type = "StereoFrame"
queue = "fifo"
depth = 64
[[process]]
name = "record"
command = "regrasp"
args = ["record", "-o", "{}", "--topics", "frames"]
[[process]]
name = "replay"
command = "regrasp"
args = ["replay", "{}", "--rate", "1", "--wait-subscribers", "2"]
outputs = {{ frame = "frames" }}
"#,
        out.display(),
        rec.display()
    );
    let config = dir.path().join("pipeline.toml");
    std::fs::write(&config, text).unwrap();
    let prefix = unique_prefix("record");
    // The monitor is the second subscriber the replay waits for.
    let monitor = Command::new(regrasp_bin())
        .args([
            "monitor",
            "--config",
            &config.display().to_string(),
            "--prefix",
            &prefix,
            "--duration",
            "6",
            "--refresh",
            "0.5",
            "--json",
        ])
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let mut launch = launch(&config, &prefix);
    launch.wait_for(
        &["[exited]", "replay", "exit code 0"],
        Duration::from_secs(90),
    );
    let status = launch.stop();
    assert!(status.success(), "launcher exit: {status:?}");
    let report = monitor.wait_with_output().unwrap();
    assert!(report.status.success());
    let json: serde_json::Value =
        serde_json::from_slice(&report.stdout).expect("monitor --json prints JSON");
    let svc = json["services"]
        .as_array()
        .unwrap()
        .iter()
        .find(|s| s["service"] == "frames")
        .unwrap()
        .clone();
    assert_eq!(
        svc["latency"]["count"].as_u64().unwrap(),
        frames as u64,
        "the monitor saw every frame: {svc}"
    );
    // A rate was measured; its value depends on the machine, so it is not checked.
    assert!(svc["latency"]["rate_hz"].as_f64().unwrap() > 0.0, "{svc}");
    assert_eq!(json["components"][0]["name"], "acquisition");

    // The recording holds every frame, intact, and replays as a recording of its own.
    let mut src = recording::FrameSource::open(&out, 10.0).unwrap();
    let mut p = StereoPair::default();
    let mut got = Vec::new();
    while src.next_into(&mut p).unwrap() {
        assert_eq!(p.calibration, sample::calibration(W, H));
        got.push(p.checksum());
    }
    assert_eq!(got, sums);
    let leaked: Vec<_> = shm_files().difference(&shm_before).cloned().collect();
    assert!(leaked.is_empty(), "shared memory left behind: {leaked:?}");
}

#[test]
fn a_paused_replay_sends_one_frame_per_step() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let dir = tempfile::tempdir().unwrap();
    let (rec, sums) = write_recording(dir.path(), 10);
    let config = write_config(dir.path(), "fifo", "never", &["unused"]);
    let prefix = unique_prefix("paused");
    // The test subscribes to `frames` itself; a Tail on `b` is not needed here.
    let cfg = PipelineConfig::load(&config).unwrap();
    let names = ServiceNames::new(&prefix).unwrap();
    let node = NodeBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<Ipc>()
        .unwrap();
    let rx: Receiver<StereoFrame> = Receiver::open(&node, &cfg, &names, "frames").unwrap();
    let cfg_s = config.display().to_string();
    let mut replay = Command::new(regrasp_bin())
        .args([
            "replay",
            &rec.display().to_string(),
            "--paused",
            "--config",
            &cfg_s,
            "--prefix",
            &prefix,
            "--service",
            "frames",
        ])
        .stdin(Stdio::null())
        .spawn()
        .unwrap();
    let count = |rx: &Receiver<StereoFrame>, want: usize| {
        let end = Instant::now() + Duration::from_secs(30);
        let mut got = Vec::new();
        while Instant::now() < end && got.len() < want {
            while let Some(s) = rx.receive().unwrap() {
                got.push(recording::pair::checksum(&[s.payload()]));
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        // Nothing beyond what was stepped.
        std::thread::sleep(Duration::from_millis(300));
        while let Some(s) = rx.receive().unwrap() {
            got.push(recording::pair::checksum(&[s.payload()]));
        }
        got
    };
    // The step service exists once the replay is up.
    let end = Instant::now() + Duration::from_secs(30);
    loop {
        let st = Command::new(regrasp_bin())
            .args([
                "step", "--count", "3", "--config", &cfg_s, "--prefix", &prefix,
            ])
            .output()
            .unwrap();
        if st.status.success() {
            break;
        }
        assert!(
            Instant::now() < end,
            "replay never offered its step service: {}",
            String::from_utf8_lossy(&st.stderr)
        );
        std::thread::sleep(Duration::from_millis(100));
    }
    let got = count(&rx, 3);
    assert_eq!(
        got,
        sums[..3].to_vec(),
        "three steps, three frames, in order"
    );
    nix::sys::signal::kill(
        nix::unistd::Pid::from_raw(replay.id() as i32),
        nix::sys::signal::Signal::SIGTERM,
    )
    .unwrap();
    let status = replay.wait().unwrap();
    assert!(status.success(), "{status:?}");
}
