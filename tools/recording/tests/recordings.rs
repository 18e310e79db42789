//! Recordings round-trip, and every kind of bad file gives a clear error, never a panic.

use recording::mcap_write::{Compression, RecordingWriter};
use recording::sample::{self, SampleSpec};
use recording::{FrameSource, RecordingError, StereoPair};
use std::path::Path;

fn write_sample(path: &Path, frames: u32) -> Vec<u64> {
    let spec = SampleSpec {
        width: 96,
        height: 64,
        frames,
        fps: 20.0,
    };
    sample::write(path, &spec, |_| {}).unwrap();
    let mut p = StereoPair::default();
    (0..frames)
        .map(|i| {
            sample::render(&spec, i, &mut p);
            p.checksum()
        })
        .collect()
}

fn read_all(path: &Path) -> Result<Vec<StereoPair>, RecordingError> {
    let mut src = FrameSource::open(path, 10.0)?;
    let mut out = Vec::new();
    let mut p = StereoPair::default();
    while src.next_into(&mut p)? {
        p.check().unwrap();
        out.push(p.clone());
    }
    Ok(out)
}

#[test]
fn mcap_round_trip_keeps_content_timing_and_calibration() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("s.mcap");
    let sums = write_sample(&path, 5);
    let pairs = read_all(&path).unwrap();
    assert_eq!(pairs.len(), 5);
    for (i, p) in pairs.iter().enumerate() {
        assert_eq!(p.index, i as u64);
        assert_eq!(p.checksum(), sums[i]);
        assert_eq!(p.time_ns, (i as f64 * 1e9 / 20.0) as u64);
        assert_eq!(p.calibration, sample::calibration(96, 64));
        assert_eq!(p.camera_to_torso, Some(sample::camera_to_torso()));
    }
}

#[test]
fn truncated_recording_delivers_what_is_whole_then_errors() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("s.mcap");
    write_sample(&path, 6);
    let bytes = std::fs::read(&path).unwrap();
    let cut = dir.path().join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() * 2 / 3]).unwrap();
    let mut src = FrameSource::open(&cut, 10.0).unwrap();
    let mut p = StereoPair::default();
    let mut good = 0;
    let err = loop {
        match src.next_into(&mut p) {
            Ok(true) => good += 1,
            Ok(false) => panic!("a truncated file must not end cleanly"),
            Err(e) => break e,
        }
    };
    assert!(matches!(err, RecordingError::Corrupt { .. }), "{err}");
    assert!(err.to_string().contains("cut.mcap"), "{err}");
    assert!(good <= 6);
}

#[test]
fn garbage_and_empty_files_are_corrupt_not_panics() {
    let dir = tempfile::tempdir().unwrap();
    for (name, bytes) in [
        ("empty.mcap", vec![]),
        ("junk.mcap", b"this is not an mcap file at all".repeat(100)),
    ] {
        let path = dir.path().join(name);
        std::fs::write(&path, &bytes).unwrap();
        let e = read_all(&path).unwrap_err();
        assert!(e.to_string().contains(name), "{e}");
    }
    // Flipped bytes in the middle of the data section.
    let path = dir.path().join("s.mcap");
    write_sample(&path, 4);
    let mut bytes = std::fs::read(&path).unwrap();
    let n = bytes.len();
    for b in &mut bytes[n / 3..n / 3 + 64] {
        *b ^= 0x5a;
    }
    let flipped = dir.path().join("flipped.mcap");
    std::fs::write(&flipped, &bytes).unwrap();
    assert!(read_all(&flipped).is_err());
}

#[test]
fn recording_without_calibration_is_refused() {
    use recording::{cdr, schemas};
    let dir = tempfile::tempdir().unwrap();
    // Image channels only: no calibration metadata, no camera_info.
    let path = dir.path().join("nocal.mcap");
    let mut w = RecordingWriter::create(&path, Compression::None).unwrap();
    let img = vec![7u8; 4 * 4 * 3];
    for side in ["left", "right"] {
        let msg = cdr::write_image(
            &cdr::RosHeader {
                stamp_ns: 1,
                frame_id: "camera".into(),
            },
            4,
            4,
            "rgb8",
            3,
            &img,
        );
        w.write_cdr(
            &format!("/cam/{side}/image_raw"),
            schemas::IMAGE_NAME,
            &schemas::image(),
            0,
            1,
            &msg,
        )
        .unwrap();
    }
    w.finish().unwrap();
    let e = read_all(&path).unwrap_err();
    assert!(matches!(e, RecordingError::Calibration { .. }), "{e}");
    assert!(e.to_string().contains("missing calibration"), "{e}");
    // A file with no stereo channels at all says so.
    let path = dir.path().join("other.mcap");
    let mut w = RecordingWriter::create(&path, Compression::None).unwrap();
    w.write_json("/other", 1, &serde_json::json!({"a": 1}))
        .unwrap();
    w.finish().unwrap();
    let e = read_all(&path).unwrap_err();
    assert!(e.to_string().contains("no stereo pair"), "{e}");
}

#[test]
fn numbered_folder_with_calibration_toml() {
    let dir = tempfile::tempdir().unwrap();
    let spec = SampleSpec {
        width: 40,
        height: 30,
        frames: 3,
        fps: 10.0,
    };
    let mut p = StereoPair::default();
    for i in 0..3 {
        sample::render(&spec, i, &mut p);
        for (side, data) in [("left", &p.left), ("right", &p.right)] {
            image::RgbImage::from_raw(40, 30, data.clone())
                .unwrap()
                .save(dir.path().join(format!("{side}_{i:04}.png")))
                .unwrap();
        }
    }
    // Without calibration: a clear error.
    let e = FrameSource::open(dir.path(), 10.0)
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("missing calibration"), "{e}");
    std::fs::write(
        dir.path().join("calibration.toml"),
        "fx = 100.0\nfy = 100.0\ncx_left = 20.0\ncx_right = 20.0\ncy = 15.0\nbaseline_m = 0.12\n",
    )
    .unwrap();
    let pairs = read_all(dir.path()).unwrap();
    assert_eq!(pairs.len(), 3);
    assert_eq!(pairs[2].time_ns, 200_000_000);
    // No pose in the file: the pairs say so rather than claim the identity.
    assert!(pairs.iter().all(|p| p.camera_to_torso.is_none()));
    sample::render(&spec, 1, &mut p);
    assert_eq!(pairs[1].checksum(), p.checksum());
    // A typo in the calibration names the key.
    std::fs::write(
        dir.path().join("calibration.toml"),
        "fx = 100.0\nfy = 100.0\ncx_left = 20.0\ncx_rigth = 20.0\ncy = 15.0\nbaseline_m = 0.12\n",
    )
    .unwrap();
    let e = FrameSource::open(dir.path(), 10.0)
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("cx_rigth"), "{e}");
}

#[test]
fn middlebury_folders_from_shared_data() {
    let root =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/stereo/middlebury2014_Q");
    if !root.is_dir() {
        eprintln!(
            "skipping: {} not found (the shared data folder is absent)",
            root.display()
        );
        return;
    }
    let teddy = read_all(&root.join("Teddy")).unwrap();
    assert_eq!(teddy.len(), 1);
    assert_eq!((teddy[0].width, teddy[0].height), (450, 375));
    assert_eq!(teddy[0].calibration.doffs(), 52.0);
    assert_eq!(teddy[0].camera_to_torso, None);
    let all = read_all(&root).unwrap();
    assert!(
        all.len() >= 6,
        "a folder of scene folders plays every scene"
    );
    // The 2001 layout has no calib.txt: a missing-calibration error.
    let tsukuba = root.join("../middlebury2001/Tsukuba");
    let e = FrameSource::open(&tsukuba, 10.0).err().unwrap().to_string();
    assert!(
        e.contains("calibration") || e.contains("no stereo pairs"),
        "{e}"
    );
}
