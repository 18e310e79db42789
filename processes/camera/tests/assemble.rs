//! Frame assembly on every layout: side-by-side (eyes swapped or not, one thread or two) and two
//! devices; with an ideal rig each rectified eye is exactly its decoded image.

use camera::assemble::Assembler;
use camera::capture::Frames;
use camera::config::CaptureConfig;
use camera::decode::yuyv_window;
use camera::source::RawFrame;
use shared_types::ImageEncoding;

mod common;
use common::{H, W, camera_file, ideal_rig, yuyv_frame};

fn decoded(frame: &[u8], stride_px: usize, x0: usize) -> Vec<u8> {
    let mut out = vec![0u8; (W * H * 3) as usize];
    yuyv_window(
        frame,
        2 * stride_px,
        x0,
        W as usize,
        H as usize,
        ImageEncoding::Rgb8,
        &mut out,
    );
    out
}

#[test]
fn side_by_side_swapped_or_not_on_one_or_two_threads() {
    let frame = yuyv_frame(3);
    let (left, right) = (
        decoded(&frame, 2 * W as usize, 0),
        decoded(&frame, 2 * W as usize, W as usize),
    );
    for (extra, swapped) in [
        ("threads = 1", false),
        ("threads = 2", false),
        ("threads = 1\nswap_eyes = true", true),
        ("threads = 2\nswap_eyes = true", true),
    ] {
        let dir = tempfile::tempdir().unwrap();
        let cfg = CaptureConfig::load(&camera_file(dir.path(), extra)).unwrap();
        let mut a = Assembler::new(&cfg, &ideal_rig(), cfg.pose);
        let mut out = vec![0u8; a.payload_len()];
        let f = Frames::One(RawFrame {
            data: frame.clone(),
            ..RawFrame::default()
        });
        a.assemble(&f, &mut out).unwrap();
        let (l, r) = out.split_at(out.len() / 2);
        let (want_l, want_r) = if swapped {
            (&right, &left)
        } else {
            (&left, &right)
        };
        assert!(l == &want_l[..] && r == &want_r[..], "{extra}");
    }
}

#[test]
fn two_devices_each_give_one_eye() {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(camera_file(dir.path(), "")).unwrap();
    let text = text.replace("side-by-side", "two-devices").replace(
        &format!("width = {}", 2 * W),
        &format!("width = {W}\nright_device = \"memory-right\""),
    );
    let cfg = CaptureConfig::from_toml_str(&text, &dir.path().join("camera.toml")).unwrap();
    let mut a = Assembler::new(&cfg, &ideal_rig(), cfg.pose);
    // Two single-eye W x H YUYV frames: every other row of a side-by-side frame (a row of
    // 2W pixels is the bytes of two W-pixel rows), different content per eye.
    let eye = |k: u8| {
        let f = yuyv_frame(k);
        f.chunks_exact(4 * W as usize)
            .step_by(2)
            .flatten()
            .copied()
            .collect::<Vec<u8>>()
    };
    let (fl, fr) = (eye(1), eye(2));
    let mut out = vec![0u8; a.payload_len()];
    let frames = Frames::Two(
        RawFrame {
            data: fl.clone(),
            ..RawFrame::default()
        },
        RawFrame {
            data: fr.clone(),
            ..RawFrame::default()
        },
    );
    a.assemble(&frames, &mut out).unwrap();
    let (l, r) = out.split_at(out.len() / 2);
    assert_eq!(l, &decoded(&fl, W as usize, 0)[..]);
    assert_eq!(r, &decoded(&fr, W as usize, 0)[..]);
    // A short frame of either eye is an error, not a half image.
    let bad = Frames::Two(
        RawFrame {
            data: fl,
            ..RawFrame::default()
        },
        RawFrame {
            data: vec![0; 10],
            ..RawFrame::default()
        },
    );
    assert!(a.assemble(&bad, &mut out).is_err());
}

/// A side-by-side 1280x480 MJPEG camera file with the fixture rig (its lens and rotation move
/// rows, so each band reads other rows than its own).
fn mjpeg_camera(dir: &std::path::Path, extra: &str) -> CaptureConfig {
    let fixtures = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/rectify");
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
format = "MJPG"
width = 1280
height = 480
fps = 30
{extra}
[capture.calibration]
format = "ros"
files = [{:?}, {:?}]
"#,
            fixtures.join("ros_left.yaml"),
            fixtures.join("ros_right.yaml")
        ),
    )
    .unwrap();
    CaptureConfig::load(&p).unwrap()
}

#[test]
fn mjpeg_rectified_in_the_frame_equals_eyes_copied_out() {
    // texture that differs per row, column and eye, so a band from the wrong rows shows
    let (w, h) = (1280usize, 480usize);
    let rgb: Vec<u8> = (0..w * h)
        .flat_map(|i| {
            let (x, y) = (i % w, i / w);
            [
                (x * 7 + y) as u8,
                (y * 3 + x / 640 * 90) as u8,
                ((x ^ y) * 5) as u8,
            ]
        })
        .collect();
    let mut jpeg = Vec::new();
    jpeg_encoder::Encoder::new(&mut jpeg, 90)
        .encode(&rgb, w as u16, h as u16, jpeg_encoder::ColorType::Rgb)
        .unwrap();
    let frame = |data: Vec<u8>| {
        Frames::One(RawFrame {
            data,
            ..RawFrame::default()
        })
    };
    let dir = tempfile::tempdir().unwrap();
    for extra in [
        "threads = 1",
        "threads = 2",
        "threads = 1\nswap_eyes = true",
        "threads = 2\nswap_eyes = true",
        "threads = 1\nencoding = \"mono8\"",
        "threads = 2\nencoding = \"mono8\"",
    ] {
        let cfg = mjpeg_camera(dir.path(), extra);
        let rig = camera::assemble::load_rig(&cfg).unwrap();
        let mut copying = Assembler::new(&cfg, &rig, cfg.pose);
        copying.copy_eyes_out();
        let mut a = Assembler::new(&cfg, &rig, cfg.pose);
        let (mut want, mut got) = (vec![1u8; a.payload_len()], vec![2u8; a.payload_len()]);
        copying.assemble(&frame(jpeg.clone()), &mut want).unwrap();
        for _ in 0..3 {
            got.fill(3);
            a.assemble(&frame(jpeg.clone()), &mut got).unwrap();
            assert!(got == want, "{extra}");
        }
        // truncated or corrupt: an error, on either thread count, and the next frame is whole
        assert!(
            a.assemble(&frame(jpeg[..jpeg.len() / 3].to_vec()), &mut got)
                .is_err()
        );
        let mut bad = jpeg.clone();
        bad[2..60].fill(0x5A);
        assert!(a.assemble(&frame(bad), &mut got).is_err(), "{extra}");
        let mut cut = jpeg[..jpeg.len() / 2].to_vec();
        cut.extend_from_slice(&[0xFF, 0xD9]);
        let (mut c1, mut c2) = (got.clone(), got.clone());
        let r1 = copying.assemble(&frame(cut.clone()), &mut c1).map(|()| c1);
        let r2 = a.assemble(&frame(cut), &mut c2).map(|()| c2);
        assert_eq!(
            r1, r2,
            "{extra}: a scan cut short, as the decoder has it either way"
        );
        a.assemble(&frame(jpeg.clone()), &mut got).unwrap();
        assert!(got == want, "{extra}");
    }
}
