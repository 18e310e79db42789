//! The `camera` process and `regrasp camera` on a machine without the configured camera: every
//! start-up error names what is wrong (the camera file's key, the calibration file, the
//! device), the exit is non-zero, nothing panics and no shared memory is left behind. The
//! V4L2 streaming itself is exercised where a device exists (`camera::v4l2` tests).

use regrasp_tests::{regrasp_bin, shm_files, unique_prefix};
use std::path::Path;
use std::process::Command;

fn write_files(dir: &Path, device: &str, calibration: &str) -> std::path::PathBuf {
    std::fs::write(
        dir.join("camera.toml"),
        format!(
            r#"
[pose]
position = [0.2, -0.15, 1.3]
look_at = [0.85, -0.45, 0.55]
[capture]
layout = "side-by-side"
device = "{device}"
format = "YUYV"
width = 1280
height = 480
fps = 30
[capture.calibration]
format = "ros"
files = {calibration}
"#
        ),
    )
    .unwrap();
    let pipeline = dir.join("pipeline.toml");
    std::fs::write(
        &pipeline,
        r#"
[pipeline]
prefix = "unused"
[services.stereo_frame]
type = "StereoFrame"
[services.camera_status]
type = "CameraStatus"
max_elements = 256
[[process]]
name = "camera"
command = "regrasp-camera"
outputs = { frame = "stereo_frame", status = "camera_status" }
"#,
    )
    .unwrap();
    pipeline
}

fn camera_process(pipeline: &Path, prefix: &str) -> (Option<i32>, String) {
    let bin = regrasp_bin().with_file_name("regrasp-camera");
    let out = Command::new(bin)
        .args(["--config"])
        .arg(pipeline)
        .args(["--name", "camera", "--prefix", prefix])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stderr).to_string();
    assert!(!text.contains("panicked"), "{text}");
    (out.status.code(), text)
}

#[test]
fn start_up_errors_name_the_calibration_and_the_device() {
    let before = shm_files();
    let dir = tempfile::tempdir().unwrap();
    let fixtures =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../processes/camera/tests/fixtures/rectify");
    let prefix = unique_prefix("camera");

    // No calibration: named before any device is touched.
    let pipeline = write_files(
        dir.path(),
        "/dev/video0",
        r#"["calib/left.yaml", "calib/right.yaml"]"#,
    );
    let (code, err) = camera_process(&pipeline, &prefix);
    assert_ne!(code, Some(0), "{err}");
    assert!(err.contains("calib/left.yaml"), "{err}");

    // A good 640x480 calibration, but no such device: named, with the way to list them.
    let files = format!(
        "[{:?}, {:?}]",
        fixtures.join("ros_left.yaml"),
        fixtures.join("ros_right.yaml")
    );
    let pipeline = write_files(dir.path(), "/dev/regrasp-no-such-camera", &files);
    let (code, err) = camera_process(&pipeline, &prefix);
    assert_ne!(code, Some(0), "{err}");
    assert!(err.contains("/dev/regrasp-no-such-camera"), "{err}");
    assert!(err.contains("camera list"), "{err}");

    // A camera file error names the key.
    let text = std::fs::read_to_string(dir.path().join("camera.toml")).unwrap();
    std::fs::write(
        dir.path().join("camera.toml"),
        text.replace("fps = 30", "fps = 0"),
    )
    .unwrap();
    let (code, err) = camera_process(&pipeline, &prefix);
    assert_ne!(code, Some(0), "{err}");
    assert!(err.contains("[capture].fps"), "{err}");

    assert_eq!(shm_files(), before, "shared memory left behind");
}

#[test]
fn camera_check_names_a_missing_device_and_list_runs() {
    let dir = tempfile::tempdir().unwrap();
    write_files(
        dir.path(),
        "/dev/regrasp-no-such-camera",
        r#"["l.yaml", "r.yaml"]"#,
    );
    let out = Command::new(regrasp_bin())
        .args(["camera", "check", "--seconds", "0.2", "--camera"])
        .arg(dir.path().join("camera.toml"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(!err.contains("panicked"), "{err}");
    assert!(err.contains("/dev/regrasp-no-such-camera"), "{err}");

    let out = Command::new(regrasp_bin())
        .args(["camera", "list"])
        .output()
        .unwrap();
    let all = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(out.status.success(), "{all}");
    assert!(!all.contains("panicked"), "{all}");
    assert!(all.contains("/dev/video"), "{all}");
}
