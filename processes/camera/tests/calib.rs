//! Calibration loading: the fixtures OpenCV wrote (`tests/fixtures/make_rectify_fixture.py`) in
//! both formats, and the named errors for broken files.

use camera::calib::{CalibrationError, StereoRig};
use std::path::{Path, PathBuf};

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/rectify")
        .join(name)
}

fn text(name: &str) -> String {
    std::fs::read_to_string(fixture(name)).expect("fixture")
}

fn ros() -> StereoRig {
    StereoRig::from_ros_files(&fixture("ros_left.yaml"), &fixture("ros_right.yaml")).expect("ros")
}

fn expected() -> serde_json::Value {
    serde_json::from_str(&text("expected.json")).expect("expected.json")
}

#[test]
fn ros_pair_loads_and_validates() {
    let rig = ros();
    assert_eq!((rig.left.width, rig.left.height), (640, 480));
    assert_eq!(rig.left.k[0][0], 520.0);
    assert_eq!(rig.left.k[1][2], 242.3);
    assert_eq!(
        rig.left.distortion,
        vec![-0.281, 0.081, 0.0009, -0.0006, -0.0102]
    );
    assert_eq!(rig.right.k[0][2], 317.2);
    rig.validate(640, 480).expect("valid");
}

#[test]
fn opencv_single_file_and_pair_give_the_ros_rig() {
    let ros = ros();
    let one = StereoRig::from_opencv_files(&[fixture("stereo_opencv.yml")]).expect("one file");
    assert_eq!(one, ros, "stereo_opencv.yml vs the ROS pair");
    one.validate(640, 480).expect("valid");
    let pair =
        StereoRig::from_opencv_files(&[fixture("intrinsics.yml"), fixture("extrinsics.yml")])
            .expect("pair");
    // the stereo_calib pair has no image size
    assert_eq!((pair.left.width, pair.left.height), (0, 0));
    assert_eq!(pair.left.k, ros.left.k);
    assert_eq!(pair.right.p, ros.right.p);
    assert_eq!(pair.left.r, ros.left.r);
    assert_eq!(pair.right.distortion, ros.right.distortion);
    pair.validate(640, 480).expect("valid (size unknown)");
    pair.validate(1280, 720).expect("size unknown: any frame");
    // the same from text
    let t = [text("intrinsics.yml"), text("extrinsics.yml")];
    let s = StereoRig::from_opencv_str(&[&t[0], &t[1]]).expect("str");
    assert_eq!(s, pair);
}

#[test]
fn rectified_matches_python() {
    let e = expected();
    let r = &e["rectified"];
    for rig in [
        ros(),
        StereoRig::from_opencv_files(&[fixture("stereo_opencv.yml")]).expect("opencv"),
    ] {
        let c = rig.rectified();
        for (name, v) in [
            ("fx", c.fx),
            ("fy", c.fy),
            ("cx_left", c.cx_left),
            ("cx_right", c.cx_right),
            ("cy", c.cy),
            ("baseline_m", c.baseline_m),
        ] {
            let want = r[name].as_f64().expect(name);
            assert!(
                (v - want).abs() <= 1e-12 * want.abs(),
                "{name}: {v} vs {want}"
            );
        }
        c.validate().expect("valid StereoCalibration");
    }
}

fn replace_in(t: &str, from: &str, to: &str) -> String {
    assert!(t.contains(from), "fixture has no {from:?}");
    t.replacen(from, to, 1)
}

#[test]
fn nan_names_file_key_and_index() {
    let dir = tempfile::tempdir().expect("tmp");
    let left = dir.path().join("left.yaml");
    std::fs::write(&left, replace_in(&text("ros_left.yaml"), "518.0", ".nan")).expect("write");
    let e = StereoRig::from_ros_files(&left, &fixture("ros_right.yaml")).unwrap_err();
    let msg = e.to_string();
    assert!(
        matches!(e, CalibrationError::NotFinite { index: 4, .. }),
        "{e:?}"
    );
    assert_eq!(
        msg,
        format!("{}: camera_matrix.data[4] is NaN", left.display())
    );

    // OpenCV's spelling in a FileStorage file
    let t = replace_in(&text("stereo_opencv.yml"), "523.5", ".Inf");
    let e = StereoRig::from_opencv_str(&[&t]).unwrap_err();
    assert_eq!(e.to_string(), "OpenCV YAML #0: K2.data[0] is inf");
}

#[test]
fn singular_k() {
    let t = replace_in(&text("ros_left.yaml"), "518.0", "0.0");
    let rig = StereoRig::from_ros_str(&t, &text("ros_right.yaml")).expect("parses");
    let e = rig.validate(640, 480).unwrap_err();
    assert!(matches!(e, CalibrationError::Singular { .. }), "{e:?}");
    assert!(
        e.to_string()
            .starts_with("left camera_info: camera_matrix.data is singular"),
        "{e}"
    );
}

#[test]
fn missing_key() {
    let t = text("ros_right.yaml");
    let cut: String = t
        .lines()
        .filter(|l| !l.starts_with("image_height"))
        .map(|l| format!("{l}\n"))
        .collect();
    let e = StereoRig::from_ros_str(&text("ros_left.yaml"), &cut).unwrap_err();
    assert_eq!(
        e.to_string(),
        "right camera_info: missing key `image_height`"
    );
    // the pair without extrinsics
    let e = StereoRig::from_opencv_files(&[fixture("intrinsics.yml")]).unwrap_err();
    assert!(
        matches!(&e, CalibrationError::MissingKey { key, .. } if key == "R1"),
        "{e:?}"
    );
    assert!(
        e.to_string().contains("intrinsics.yml: missing key `R1`"),
        "{e}"
    );
}

#[test]
fn mm_baseline_is_rejected() {
    // P2[0][3] = -fx * Tx with Tx in mm: 1000 times the metre value
    let t = text("ros_right.yaml");
    let p_line = t
        .lines()
        .rev()
        .find(|l| l.contains("data:"))
        .expect("P data");
    let vals: Vec<f64> = p_line
        .trim()
        .trim_start_matches("data: [")
        .trim_end_matches(']')
        .split(',')
        .map(|v| v.trim().parse().expect("number"))
        .collect();
    let mut mm = vals.clone();
    mm[3] *= 1000.0;
    let list: Vec<String> = mm.iter().map(|v| format!("{v:?}")).collect();
    let t = t.replace(p_line, &format!("  data: [{}]", list.join(", ")));
    let rig = StereoRig::from_ros_str(&text("ros_left.yaml"), &t).expect("parses");
    let e = rig.validate(640, 480).unwrap_err();
    assert!(matches!(e, CalibrationError::Baseline { .. }), "{e:?}");
    let msg = e.to_string();
    assert!(
        msg.starts_with("right camera_info: baseline 120.3"),
        "{msg}"
    );
    assert!(msg.contains("probably in mm"), "{msg}");
}

#[test]
fn size_mismatch_names_both_sizes() {
    let e = ros().validate(1280, 720).unwrap_err();
    assert!(matches!(e, CalibrationError::SizeMismatch { .. }), "{e:?}");
    let msg = e.to_string();
    assert!(msg.contains("640x480") && msg.contains("1280x720"), "{msg}");
    assert!(msg.contains("ros_left.yaml"), "{msg}");
}

#[test]
fn other_errors_are_named() {
    let l = text("ros_left.yaml");
    let r = text("ros_right.yaml");
    let e = StereoRig::from_ros_str(&replace_in(&l, "plumb_bob", "equidistant"), &r).unwrap_err();
    assert_eq!(
        e.to_string(),
        "left camera_info: distortion_model `equidistant` is not supported (plumb_bob, rational_polynomial)"
    );
    let e = StereoRig::from_ros_str(&replace_in(&l, "cols: 5", "cols: 3"), &r).unwrap_err();
    assert!(
        e.to_string().contains("distortion_coefficients.data"),
        "{e}"
    );
    let e = StereoRig::from_ros_str(&l, "{ not: [yaml").unwrap_err();
    assert!(matches!(e, CalibrationError::Yaml { .. }), "{e:?}");
    let e = StereoRig::from_ros_str(&l, "- 1\n- 2\n").unwrap_err();
    assert!(matches!(e, CalibrationError::Yaml { .. }), "{e:?}");
    // right and left swapped: negative baseline
    let e = StereoRig::from_ros_str(&r, &l)
        .expect("parses")
        .validate(640, 480)
        .unwrap_err();
    assert!(e.to_string().contains("swapped"), "{e}");
    // R scaled: not a rotation
    let mut rig = ros();
    rig.right.r[0][0] *= 1.01;
    let e = rig.validate(640, 480).unwrap_err();
    assert!(matches!(e, CalibrationError::NotRotation { .. }), "{e:?}");
    // vertical rig
    let mut rig = ros();
    rig.right.p[1][3] = rig.right.p[0][3];
    rig.right.p[0][3] = 0.0;
    let e = rig.validate(640, 480).unwrap_err();
    assert!(matches!(e, CalibrationError::NotRowAligned { .. }), "{e:?}");
    // unrectified P (different cy)
    let mut rig = ros();
    rig.right.p[1][2] += 3.0;
    assert!(matches!(
        rig.validate(640, 480),
        Err(CalibrationError::NotRowAligned { .. })
    ));
    // NaN set in code: named by eye and field
    let mut rig = ros();
    rig.left.origin = Default::default();
    rig.left.p[1][1] = f64::NAN;
    assert_eq!(
        rig.validate(640, 480).unwrap_err().to_string(),
        "left eye: p[5] is NaN"
    );
    let e =
        StereoRig::from_ros_files(Path::new("/nonexistent/l.yaml"), Path::new("r")).unwrap_err();
    assert!(
        e.to_string()
            .starts_with("/nonexistent/l.yaml: cannot read"),
        "{e}"
    );
}

#[test]
fn never_panics_on_garbage() {
    let l = text("ros_left.yaml");
    let o = text("stereo_opencv.yml");
    // every prefix of the files, and a few mangled ones
    for t in [&l, &o] {
        for n in (0..t.len()).step_by(7) {
            if !t.is_char_boundary(n) {
                continue;
            }
            let _ = StereoRig::from_ros_str(&t[..n], &t[..n]).map(|r| r.validate(640, 480));
            let _ = StereoRig::from_opencv_str(&[&t[..n]]).map(|r| r.validate(640, 480));
        }
    }
    for junk in [
        "",
        "%YAML:1.0",
        "%YAML:1.0\n---\nM1: 3\n",
        "a: *x",
        "image_width: -1",
        "\u{feff}",
    ] {
        let _ = StereoRig::from_ros_str(junk, junk);
        let _ = StereoRig::from_opencv_str(&[junk]);
    }
}

#[test]
fn opencv_3_header_and_alternative_names() {
    // OpenCV 3/4 write `%YAML:1.0`; cameraMatrix1 / distCoeffs1 and imageSize as [w, h]
    let o = text("stereo_opencv.yml")
        .replacen("%YAML 1.2", "%YAML:1.0", 1)
        .replace("K1:", "cameraMatrix1:")
        .replace("D1:", "distCoeffs1:")
        .replace(
            "image_width: 640\nimage_height: 480\n",
            "imageSize: [ 640, 480 ]\n",
        );
    assert!(o.starts_with("%YAML:1.0"));
    let rig = StereoRig::from_opencv_str(&[&o]).expect("parses");
    assert_eq!(rig, ros());
    assert_eq!(rig.left.origin.keys[0], "cameraMatrix1.data");
}
