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
