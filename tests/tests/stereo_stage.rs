//! The real `stereo` stage between `regrasp replay` and a subscriber: every frame becomes an
//! organised cloud in the torso frame, and the table of the bundled scene comes out where it is.

use iceoryx2::prelude::*;
use recording::sample::{self, SampleSpec};
use regrasp_tests::{regrasp_bin, shm_files, stop_launch_cleanly, unique_prefix};
use runtime::config::PipelineConfig;
use runtime::{Ipc, Receiver};
use shared_types::topic::Meta as _;
use shared_types::{Component, FrameId, PointCloud, ServiceNames};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const W: u32 = 160;
const H: u32 = 120;

#[test]
fn stereo_stage_turns_replayed_frames_into_torso_clouds() {
    let before = shm_files();
    let dir = tempfile::tempdir().unwrap();
    let frames = 6u32;
    let rec = dir.path().join("rec.mcap");
    sample::write(
        &rec,
        &SampleSpec {
            width: W,
            height: H,
            frames,
            fps: 30.0,
        },
        |_| {},
    )
    .unwrap();
    let config = dir.path().join("pipeline.toml");
    std::fs::write(
        &config,
        format!(
            r#"
[pipeline]
prefix = "unused"
ready_timeout_s = 30.0
[frame]
width = {W}
height = {H}
[services.stereo_frame]
type = "StereoFrame"
queue = "fifo"
depth = 16
[services.point_cloud]
type = "PointCloud"
queue = "fifo"
depth = 16
[[process]]
name = "stereo"
command = "regrasp-stereo"
inputs = {{ frame = "stereo_frame" }}
outputs = {{ cloud = "point_cloud" }}
components = ["acquisition"]
[process.settings]
num_disparities = 32
frame = "torso"
threads = 2
[[process]]
name = "replay"
command = "regrasp"
args = ["replay", "{}", "--rate", "0"]
outputs = {{ frame = "stereo_frame" }}
"#,
            rec.display()
        ),
    )
    .unwrap();
    let prefix = unique_prefix("stereo");
    let cfg = PipelineConfig::load(&config).unwrap();
    let names = ServiceNames::new(&prefix).unwrap();
    let node = NodeBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<Ipc>()
        .unwrap();
    let rx: Receiver<PointCloud> = Receiver::open(&node, &cfg, &names, "point_cloud").unwrap();
    let mut launch = Command::new(regrasp_bin())
        .args(["launch", &config.display().to_string(), "--prefix", &prefix])
        .stdout(Stdio::null())
        .spawn()
        .unwrap();

    let end = Instant::now() + Duration::from_secs(120);
    let mut clouds = 0;
    while clouds < frames && Instant::now() < end {
        let Some(s) = rx.receive().unwrap() else {
            std::thread::sleep(Duration::from_millis(20));
            continue;
        };
        let m = s.user_header();
        let h = m.header();
        clouds += 1;
        assert_eq!(h.seq, clouds as u64, "in order, none lost");
        assert_eq!((m.width, m.height), (W, H));
        assert_eq!(m.frame(), Ok(FrameId::Torso));
        let pts = s.payload();
        assert_eq!(pts.len(), (W * H) as usize);
        let valid = pts.iter().filter(|p| p.is_valid()).count();
        assert_eq!(valid, m.valid_points as usize);
        assert!(
            valid > pts.len() / 2,
            "dense cloud: {valid} of {} points",
            pts.len()
        );
        // Acquisition spans capture (replay) to the end of matching (stereo).
        let acq = h.stamp(Component::Acquisition);
        assert!(acq.is_set() && acq.start_ns == h.capture_ns && acq.end_ns > acq.start_ns);
        // The table top of the scene is at z = 0.75 m: the lower left of the image (the can
        // stands to the right) sees only table.
        let mut z: Vec<f32> = (H as usize * 3 / 4..H as usize - 4)
            .flat_map(|y| (40..(W as usize / 2)).map(move |x| (x, y)))
            .map(|(x, y)| pts[y * W as usize + x])
            .filter(|p| p.is_valid())
            .map(|p| p.z)
            .collect();
        assert!(z.len() > 200, "table points: {}", z.len());
        z.sort_by(f32::total_cmp);
        let median = z[z.len() / 2];
        assert!(
            (median - 0.75).abs() < 0.02,
            "table height {median} m, expected 0.75 m"
        );
    }
    assert_eq!(clouds, frames, "every frame became a cloud");
    drop(rx);
    drop(node);
    stop_launch_cleanly(&mut launch, &before);
}
