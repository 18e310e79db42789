//! The camera process's path after the ioctl layer, through real iceoryx2 shared memory:
//! side-by-side YUYV frames from memory → capture threads → decode, split, rectify into the
//! loaned sample → StereoFrame and CameraStatus, read back by a subscriber.

use camera::assemble::{Assembler, load_rig};
use camera::capture::{Capture, Timing};
use camera::config::CaptureConfig;
use camera::decode::yuyv_window;
use camera::live::Publisher;
use camera::source::{MemoryOpener, MemorySource, RawFrame, Scripted};
use iceoryx2::prelude::*;
use runtime::config::PipelineConfig;
use runtime::{Ipc, Receiver, Sender};
use shared_types::clock::monotonic_ns;
use shared_types::topic::Meta as _;
use shared_types::{
    CameraState, CameraStatus, Component, ImageEncoding, ServiceNames, StereoFrame,
};
use std::path::Path;
use std::time::Duration;

mod common;
use common::{H, W, camera_file, ideal_rig, yuyv_frame};

fn pipeline(dir: &Path) -> PipelineConfig {
    let p = dir.join("pipeline.toml");
    std::fs::write(
        &p,
        r#"
[pipeline]
prefix = "unused"
[frame]
width = 64
height = 48
[services.stereo_frame]
type = "StereoFrame"
queue = "fifo"
depth = 8
[services.camera_status]
type = "CameraStatus"
queue = "fifo"
depth = 8
max_elements = 256
"#,
    )
    .unwrap();
    PipelineConfig::load(&p).unwrap()
}

#[test]
fn frames_from_memory_arrive_rectified_in_shared_memory() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = CaptureConfig::load(&camera_file(dir.path(), "")).unwrap();
    let rig = ideal_rig();
    let pcfg = pipeline(dir.path());
    let names = ServiceNames::new(&format!("camtest_{}", std::process::id())).unwrap();
    let node = NodeBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<Ipc>()
        .unwrap();
    let tx: Sender<StereoFrame> = Sender::open(&node, &pcfg, &names, "stereo_frame").unwrap();
    let st: Sender<CameraStatus> = Sender::open(&node, &pcfg, &names, "camera_status").unwrap();
    let rx: Receiver<StereoFrame> = Receiver::open(&node, &pcfg, &names, "stereo_frame").unwrap();
    let srx: Receiver<CameraStatus> =
        Receiver::open(&node, &pcfg, &names, "camera_status").unwrap();

    // Three good frames, a short (half-written) one, then a fourth good one.
    let t0 = monotonic_ns();
    let frame = |k: u8, t: u64, data: Vec<u8>| {
        Scripted::Frame(RawFrame {
            data,
            timestamp_ns: t,
            sequence: k as u32,
            corrupt: false,
        })
    };
    let script = vec![
        frame(0, t0, yuyv_frame(0)),
        frame(1, t0 + 1, yuyv_frame(1)),
        frame(2, t0 + 2, yuyv_frame(2)),
        frame(3, t0 + 3, vec![0; 100]),
        frame(4, t0 + 4, yuyv_frame(4)),
    ];
    let src = MemorySource::new("memory", script);
    let timing = camera::process::timing(&cfg);
    let mut capture = Capture::start(
        vec![Box::new(MemoryOpener::new("memory", [Some(src)]))],
        Timing {
            stall_timeout: Duration::from_secs(60),
            ..timing
        },
    )
    .unwrap();
    let mut assembler = Assembler::new(&cfg, &rig, cfg.pose);
    let mut publisher = Publisher::new();
    let mut received = Vec::new();
    let end = monotonic_ns() + 10_000_000_000;
    while capture.counters().captured < 5 && monotonic_ns() < end {
        // Take every frame as it comes (slots hold one; a slow take may see fewer).
        publisher
            .step(&mut capture, &mut assembler, &tx, Duration::from_millis(20))
            .unwrap();
        while let Some(s) = rx.receive().unwrap() {
            received.push((*s.user_header(), s.payload().to_vec()));
        }
    }
    for _ in 0..20 {
        publisher
            .step(&mut capture, &mut assembler, &tx, Duration::from_millis(10))
            .unwrap();
    }
    while let Some(s) = rx.receive().unwrap() {
        received.push((*s.user_header(), s.payload().to_vec()));
    }
    publisher.status(&capture, &st);

    assert!(!received.is_empty());
    let n = (W * H * 3) as usize;
    for (i, (meta, payload)) in received.iter().enumerate() {
        // Sequence numbers count published frames only: no gap for the dropped one.
        assert_eq!(meta.header().seq, i as u64 + 1);
        assert_eq!((meta.width, meta.height), (W, H));
        assert_eq!(meta.encoding().unwrap(), ImageEncoding::Rgb8);
        let c = meta.calibration;
        assert_eq!(
            (c.fx, c.cx_left, c.cx_right, c.cy),
            (60.0, 31.5, 31.5, 23.5)
        );
        assert!((c.baseline_m - 0.1).abs() < 1e-12);
        assert_eq!(meta.camera_to_torso, cfg.pose);
        // Acquisition starts at the buffer timestamp.
        let a = meta.header().stamp(Component::Acquisition);
        assert_eq!(a.start_ns, meta.header().capture_ns);
        assert!(a.end_ns >= a.start_ns);
        let k = (meta.header().capture_ns - t0) as u8;
        assert_ne!(k, 3, "the short frame was published");
        // The ideal rig maps each pixel onto itself: the payload is the decoded halves.
        let src = yuyv_frame(k);
        let mut want = vec![0u8; 2 * n];
        let (l, r) = want.split_at_mut(n);
        yuyv_window(
            &src,
            4 * W as usize,
            0,
            W as usize,
            H as usize,
            ImageEncoding::Rgb8,
            l,
        );
        yuyv_window(
            &src,
            4 * W as usize,
            W as usize,
            W as usize,
            H as usize,
            ImageEncoding::Rgb8,
            r,
        );
        assert!(
            payload == &want,
            "frame {k} differs from its decoded halves"
        );
    }
    let report = publisher.report(&capture);
    assert_eq!(report.published as usize, received.len());
    // The short frame was either decoded and refused, or replaced in its slot before.
    assert!(report.corrupt <= 1);
    let status = srx.receive().unwrap().expect("a status");
    let m = *status.user_header();
    assert_eq!(m.state().unwrap(), CameraState::Streaming);
    assert_eq!(m.published, report.published);
    assert_eq!(m.captured, 5);
    assert_eq!(m.corrupt + m.overwritten + m.published, 5);
    capture.stop();
}

#[test]
fn the_shipped_camera_file_parses_and_a_missing_calibration_is_named() {
    let file = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/camera.toml");
    let cfg = CaptureConfig::load(&file).unwrap();
    assert_eq!(cfg.eye_size(), (640, 480));
    let e = load_rig(&cfg).unwrap_err().to_string();
    assert!(e.contains("left.yaml"), "{e}");
}

#[test]
fn a_calibration_of_another_size_is_refused_at_start_up() {
    let dir = tempfile::tempdir().unwrap();
    let fixtures = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/rectify");
    let cfg_text = std::fs::read_to_string(camera_file(dir.path(), "")).unwrap();
    // Point the calibration at the OpenCV-made fixture pair (a different image size).
    let left = fixtures.join("ros_left.yaml");
    let right = fixtures.join("ros_right.yaml");
    let text = cfg_text.replace(
        "files = [\"left.yaml\", \"right.yaml\"]",
        &format!("files = [{:?}, {:?}]", left, right),
    );
    let cfg = CaptureConfig::from_toml_str(&text, &dir.path().join("camera.toml")).unwrap();
    let e = load_rig(&cfg).unwrap_err().to_string();
    eprintln!("{e}");
    assert!(e.contains("640x480") && e.contains("64x48"), "{e}");
}
