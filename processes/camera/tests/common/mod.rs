//! Shared by the camera tests: a small side-by-side camera file, an ideal rig, YUYV frames.
#![allow(dead_code)]

use camera::calib::{EyeCalibration, StereoRig};
use std::path::Path;

/// One eye's width and height.
pub const W: u32 = 64;
pub const H: u32 = 48;

/// A camera file for a side-by-side YUYV camera of two 64x48 eyes.
pub fn camera_file(dir: &Path, extra: &str) -> std::path::PathBuf {
    let p = dir.join("camera.toml");
    std::fs::write(
        &p,
        format!(
            r#"
[pose]
position = [0.2, -0.15, 1.3]
look_at = [0.85, -0.45, 0.55]
[capture]
layout = "side-by-side"
device = "memory"
format = "YUYV"
width = {}
height = {H}
fps = 30
max_age_ms = 60000
{extra}
[capture.calibration]
format = "ros"
files = ["left.yaml", "right.yaml"]
"#,
            2 * W
        ),
    )
    .unwrap();
    p
}

/// An ideal rig: no distortion, no rotation, the right eye 0.1 m to the right.
pub fn ideal_rig() -> StereoRig {
    let f = 60.0;
    let eye = |tx: f64| EyeCalibration {
        width: W,
        height: H,
        k: [[f, 0.0, 31.5], [0.0, f, 23.5], [0.0, 0.0, 1.0]],
        distortion: vec![0.0; 5],
        r: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
        p: [
            [f, 0.0, 31.5, -f * tx],
            [0.0, f, 23.5, 0.0],
            [0.0, 0.0, 1.0, 0.0],
        ],
        origin: Default::default(),
    };
    StereoRig {
        left: eye(0.0),
        right: eye(0.1),
    }
}

/// A side-by-side YUYV frame whose luma encodes (eye, x, y).
pub fn yuyv_frame(k: u8) -> Vec<u8> {
    let (w, h) = (2 * W as usize, H as usize);
    let mut f = vec![128u8; w * h * 2];
    for y in 0..h {
        for x in 0..w {
            f[(y * w + x) * 2] = (16 + (x * 3 + y * 5 + k as usize) % 200) as u8;
        }
    }
    f
}
