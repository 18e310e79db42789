//! Bad input to the `regrasp` binary: a clear message naming the thing, a non-zero exit, no
//! panic, no shared memory left behind.

use regrasp_tests::{regrasp_bin, shm_files, unique_prefix};
use std::path::Path;
use std::process::Command;
use std::sync::Mutex;

static SERIAL: Mutex<()> = Mutex::new(());

struct Run {
    code: Option<i32>,
    stderr: String,
    stdout: String,
}

fn regrasp(args: &[&str]) -> Run {
    let out = Command::new(regrasp_bin()).args(args).output().unwrap();
    let r = Run {
        code: out.status.code(),
        stderr: String::from_utf8_lossy(&out.stderr).into(),
        stdout: String::from_utf8_lossy(&out.stdout).into(),
    };
    assert!(
        !r.stderr.contains("panicked"),
        "regrasp {args:?} panicked:\n{}",
        r.stderr
    );
    r
}

fn fails_with(args: &[&str], needles: &[&str]) {
    let r = regrasp(args);
    assert_ne!(
        r.code,
        Some(0),
        "regrasp {args:?} should fail; stdout:\n{}\nstderr:\n{}",
        r.stdout,
        r.stderr
    );
    let all = format!("{}{}", r.stdout, r.stderr);
    for n in needles {
        assert!(
            all.contains(n),
            "regrasp {args:?}: expected `{n}` in the message:\n{all}"
        );
    }
}

const BASE: &str = r#"
[pipeline]
prefix = "unused"
ready_timeout_s = 20.0
[frame]
width = 64
height = 48
max_width = 128
max_height = 96
[services.frames]
type = "StereoFrame"
[services.out]
type = "StereoFrame"
"#;

fn config(dir: &Path, extra: &str) -> String {
    let p = dir.join("pipeline.toml");
    std::fs::write(&p, format!("{BASE}{extra}")).unwrap();
    p.display().to_string()
}

#[test]
fn config_errors_name_the_key() {
    let _s = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let dir = tempfile::tempdir().unwrap();
    let cfg = config(dir.path(), "[services.bad]\ntype = \"Cloud\"\n");
    fails_with(
        &["launch", &cfg],
        &["pipeline.toml", "services.bad.type", "Cloud"],
    );
    let cfg = config(
        dir.path(),
        "[services.x]\ntype = \"PointCloud\"\nqueue_depth = 3\n",
    );
    fails_with(&["launch", &cfg], &["queue_depth"]);
    let cfg = config(
        dir.path(),
        "[[process]]\nname = \"p\"\ncommand = \"regrasp-passthrough\"\ninputs = { frame = \"framez\" }\n",
    );
    fails_with(&["launch", &cfg], &["process[0].inputs.frame", "framez"]);
    fails_with(
        &["launch", "/nonexistent/pipeline.toml"],
        &["/nonexistent/pipeline.toml", "cannot read"],
    );
}

#[test]
fn launch_fails_when_a_required_process_cannot_start() {
    let _s = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    assert!(Path::new(env!("CARGO_BIN_EXE_regrasp-passthrough")).is_file());
    let before = shm_files();
    let dir = tempfile::tempdir().unwrap();
    // A binary that does not exist.
    let cfg = config(
        dir.path(),
        "[[process]]\nname = \"ghost\"\ncommand = \"regrasp-no-such-stage\"\n",
    );
    fails_with(
        &["launch", &cfg],
        &["ghost", "regrasp-no-such-stage", "not found"],
    );
    // A stage that exits before it is ready (its settings have an unknown key), after one that started.
    let cfg = config(
        dir.path(),
        "[[process]]\nname = \"ok\"\ncommand = \"regrasp-passthrough\"\ninputs = { frame = \"frames\" }\noutputs = { frame = \"out\" }\n\
         [[process]]\nname = \"broken\"\ncommand = \"regrasp-passthrough\"\ninputs = { frame = \"frames\" }\noutputs = { frame = \"out\" }\n[process.settings]\ncrash_aftr = 3\n",
    );
    let prefix = unique_prefix("cli");
    fails_with(
        &["launch", &cfg, "--prefix", &prefix],
        &["broken", "could not start", "[stopped]"],
    );
    let leaked: Vec<_> = shm_files().difference(&before).cloned().collect();
    assert!(leaked.is_empty(), "shared memory left behind: {leaked:?}");
}

#[test]
fn replay_rejects_bad_recordings_and_oversized_frames() {
    let _s = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let before = shm_files();
    let dir = tempfile::tempdir().unwrap();
    let cfg = config(dir.path(), "");
    let prefix = unique_prefix("replay");
    let junk = dir.path().join("junk.mcap");
    std::fs::write(&junk, b"not an mcap file").unwrap();
    fails_with(
        &[
            "replay",
            &junk.display().to_string(),
            "--config",
            &cfg,
            "--prefix",
            &prefix,
            "--service",
            "frames",
        ],
        &["junk.mcap", "corrupt"],
    );
    fails_with(
        &[
            "replay",
            "/nonexistent.mcap",
            "--config",
            &cfg,
            "--prefix",
            &prefix,
            "--service",
            "frames",
        ],
        &["/nonexistent.mcap"],
    );
    // 160x120 frames against a 128x96 maximum.
    let rec = dir.path().join("big.mcap");
    let r = regrasp(&[
        "sample",
        "-o",
        &rec.display().to_string(),
        "--frames",
        "2",
        "--width",
        "160",
        "--height",
        "120",
    ]);
    assert_eq!(r.code, Some(0), "{}", r.stderr);
    fails_with(
        &[
            "replay",
            &rec.display().to_string(),
            "--config",
            &cfg,
            "--prefix",
            &prefix,
            "--service",
            "frames",
        ],
        &["160x120", "128x96", "max_width"],
    );
    fails_with(
        &[
            "replay",
            &rec.display().to_string(),
            "--config",
            &cfg,
            "--prefix",
            &prefix,
            "--service",
            "frames",
            "--rate=-1",
        ],
        &["--rate"],
    );
    // A folder without calibration.
    let folder = dir.path().join("pairs");
    std::fs::create_dir(&folder).unwrap();
    for side in ["left", "right"] {
        image_png(&folder.join(format!("{side}_000.png")));
    }
    fails_with(
        &[
            "replay",
            &folder.display().to_string(),
            "--config",
            &cfg,
            "--prefix",
            &prefix,
            "--service",
            "frames",
        ],
        &["missing calibration"],
    );
    let leaked: Vec<_> = shm_files().difference(&before).cloned().collect();
    assert!(leaked.is_empty(), "shared memory left behind: {leaked:?}");
}

/// A tiny valid PNG (8x8 grey), written without an image crate dependency in this test.
fn image_png(path: &Path) {
    // Decode-able 1x1 PNG is enough: the folder scan fails on calibration first.
    const PNG_1X1: [u8; 67] = [
        0x89, 0x50, 0x4E, 0x47, 0x0D, 0x0A, 0x1A, 0x0A, 0x00, 0x00, 0x00, 0x0D, 0x49, 0x48, 0x44,
        0x52, 0x00, 0x00, 0x00, 0x01, 0x00, 0x00, 0x00, 0x01, 0x08, 0x06, 0x00, 0x00, 0x00, 0x1F,
        0x15, 0xC4, 0x89, 0x00, 0x00, 0x00, 0x0A, 0x49, 0x44, 0x41, 0x54, 0x78, 0x9C, 0x63, 0x00,
        0x01, 0x00, 0x00, 0x05, 0x00, 0x01, 0x0D, 0x0A, 0x2D, 0xB4, 0x00, 0x00, 0x00, 0x00, 0x49,
        0x45, 0x4E, 0x44, 0xAE, 0x42, 0x60, 0x82,
    ];
    std::fs::write(path, PNG_1X1).unwrap();
}

#[test]
fn new_verbs_reject_bad_options_by_name() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    fails_with(&["eval", "stereo"], &["no scenes"]);
    fails_with(
        &["synth", "--camera", "/nonexistent/camera.toml"],
        &["/nonexistent/camera.toml"],
    );
    fails_with(&["synth", "--noise=-1", "-o", "/dev/null"], &["--noise"]);
    fails_with(
        &[
            "eval",
            "optimizer",
            "--seeds",
            "/nonexistent/seeds.json",
            "--quick",
        ],
        &["/nonexistent/seeds.json"],
    );
}
