//! Stereo calibration files (ROS camera_info pairs, OpenCV stereo files).
//!
//! Labs already have their rigs calibrated, either with ROS `camera_calibration` (two
//! `camera_info` YAML files, [`StereoRig::from_ros_files`]) or with OpenCV (`stereoCalibrate` +
//! `stereoRectify` written with `cv::FileStorage`: one file with everything or the
//! `intrinsics.yml` + `extrinsics.yml` pair of OpenCV's `stereo_calib` sample,
//! [`StereoRig::from_opencv_files`]). Both give a [`StereoRig`]: per eye the camera matrix K,
//! the plumb-bob distortion, the rectification rotation R and the rectified projection P, the
//! four inputs of OpenCV's `initUndistortRectifyMap` (see [`crate::rectify`]).
//!
//! Units: the translation between the cameras (OpenCV's `T`, ROS's `P2[0][3] = -fx * Tx`) must
//! be in metres. [`StereoRig::validate`] rejects a baseline outside (0.01, 2) m, which is how a
//! calibration made with the checkerboard square size in millimetres shows up.
//!
//! Loading never panics: a malformed file, a missing key, a wrong shape or a non-finite number
//! is a [`CalibrationError`] naming the file (or the eye, for text without a path), the key
//! and, for numbers, the index.

mod opencv;
mod ros;
mod yaml;

use shared_types::StereoCalibration;
use std::path::{Path, PathBuf};

/// One camera of a stereo rig, as `initUndistortRectifyMap` takes it.
#[derive(Debug, Clone)]
pub struct EyeCalibration {
    /// Image width the calibration was made for (0 when the file does not say).
    pub width: u32,
    /// Image height the calibration was made for (0 when the file does not say).
    pub height: u32,
    /// Camera matrix K (row-major).
    pub k: [[f64; 3]; 3],
    /// Plumb-bob distortion `k1 k2 p1 p2 [k3]`, or the rational model's k1 k2 p1 p2 k3 k4 k5 k6
    /// (4, 5 or 8 coefficients, as OpenCV accepts them).
    pub distortion: Vec<f64>,
    /// Rectification rotation R (rectified camera <- camera).
    pub r: [[f64; 3]; 3],
    /// Rectified projection P (the new camera matrix in its left 3x3; `P[0][3] = -fx * Tx`).
    pub p: [[f64; 4]; 3],
    /// Where the numbers came from, for error messages (not compared by `==`).
    pub origin: Origin,
}

impl PartialEq for EyeCalibration {
    /// Equal numbers (the [`Origin`] is not compared).
    fn eq(&self, o: &Self) -> bool {
        self.width == o.width
            && self.height == o.height
            && self.k == o.k
            && self.distortion == o.distortion
            && self.r == o.r
            && self.p == o.p
    }
}

/// Where an [`EyeCalibration`] was read from: the file (if any) and the keys each field came
/// from, so that errors found later (by [`StereoRig::validate`]) name them as the file does.
#[derive(Debug, Clone, PartialEq)]
pub struct Origin {
    /// The file (path as given), or a label such as `left camera_info` for text without a path.
    pub file: Option<String>,
    /// The keys of K, the distortion, R and P, e.g. `camera_matrix.data` or `M1.data`.
    pub keys: [String; 4],
    /// The key(s) of the image size, e.g. `image_width/image_height`.
    pub size_key: String,
}

impl Default for Origin {
    fn default() -> Self {
        Origin {
            file: None,
            keys: ["k".into(), "distortion".into(), "r".into(), "p".into()],
            size_key: "width/height".into(),
        }
    }
}

/// Left and right eye of a stereo rig (left first: the rectified disparity is left minus right
/// column).
#[derive(Debug, Clone, PartialEq)]
pub struct StereoRig {
    /// The left camera.
    pub left: EyeCalibration,
    /// The right camera.
    pub right: EyeCalibration,
}

/// A calibration that cannot be loaded or used. Messages start with the file (or the eye when
/// there is no file) and name the key, e.g. `calib/left.yaml: camera_matrix.data[4] is NaN`.
#[derive(Debug, thiserror::Error)]
pub enum CalibrationError {
    /// The file cannot be read.
    #[error("{file}: cannot read: {source}")]
    Io {
        /// The file.
        file: String,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The text is not YAML (or not a mapping at the top).
    #[error("{file}: not a calibration YAML file: {message}")]
    Yaml {
        /// The file.
        file: String,
        /// What the parser said.
        message: String,
    },
    /// A required key is absent.
    #[error("{file}: missing key `{key}`")]
    MissingKey {
        /// The file.
        file: String,
        /// The key (alternatives separated by `/`).
        key: String,
    },
    /// A value of the wrong type or shape.
    #[error("{file}: {key}: {message}")]
    BadValue {
        /// The file.
        file: String,
        /// The key.
        key: String,
        /// What is wrong with it.
        message: String,
    },
    /// A number that is NaN or infinite.
    #[error("{file}: {key}[{index}] is {value}")]
    NotFinite {
        /// The file (or eye).
        file: String,
        /// The key.
        key: String,
        /// Index in the key's data (row-major).
        index: usize,
        /// The value (NaN or ±inf).
        value: f64,
    },
    /// A distortion model other than plumb_bob / rational_polynomial.
    #[error("{file}: distortion_model `{model}` is not supported (plumb_bob, rational_polynomial)")]
    UnsupportedModel {
        /// The file.
        file: String,
        /// The model named in the file.
        model: String,
    },
    /// A distortion vector that is not 4, 5 or 8 long.
    #[error(
        "{file}: {key} has {len} coefficients; expected 4, 5 or 8 (k1 k2 p1 p2 [k3 [k4 k5 k6]])"
    )]
    DistortionLength {
        /// The file (or eye).
        file: String,
        /// The key.
        key: String,
        /// Its length.
        len: usize,
    },
    /// K or the left 3x3 of P cannot be inverted.
    #[error("{file}: {key} is singular (determinant {det:e})")]
    Singular {
        /// The file (or eye).
        file: String,
        /// The key.
        key: String,
        /// Its (left 3x3) determinant.
        det: f64,
    },
    /// R is not a rotation.
    #[error("{file}: {key} is not a rotation: {detail}")]
    NotRotation {
        /// The file (or eye).
        file: String,
        /// The key.
        key: String,
        /// Orthonormality error or determinant.
        detail: String,
    },
    /// The rectified projections do not put the two images on the same rows.
    #[error(
        "{left} / {right}: projections are not row-aligned ({detail}); expected a horizontal rig rectified with stereoRectify"
    )]
    NotRowAligned {
        /// The left file (or eye).
        left: String,
        /// The right file (or eye).
        right: String,
        /// Which entries differ.
        detail: String,
    },
    /// A baseline that is not a plausible distance in metres.
    #[error("{file}: baseline {baseline} (-{key}[3] / {key}[0]) is not in (0.01, 2) m{hint}")]
    Baseline {
        /// The right file (or eye).
        file: String,
        /// The key of the right projection.
        key: String,
        /// The baseline in the calibration's units.
        baseline: f64,
        /// A guess at the cause.
        hint: &'static str,
    },
    /// The calibration was made for another image size.
    #[error(
        "{file}: calibrated for {calib_width}x{calib_height} ({key}) but frames are {frame_width}x{frame_height}"
    )]
    SizeMismatch {
        /// The file (or eye).
        file: String,
        /// The key of the size.
        key: String,
        /// Size in the calibration.
        calib_width: u32,
        /// Size in the calibration.
        calib_height: u32,
        /// Size of the frames.
        frame_width: u32,
        /// Size of the frames.
        frame_height: u32,
    },
    /// The rectified intrinsics fail [`StereoCalibration::validate`].
    #[error("{file}: rectified {source}")]
    Rectified {
        /// The right file (or eye).
        file: String,
        /// The check that failed.
        source: shared_types::CalibrationError,
    },
}

/// Which eye, for messages.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Eye {
    Left,
    Right,
}

impl Eye {
    pub(crate) fn name(self) -> &'static str {
        match self {
            Eye::Left => "left",
            Eye::Right => "right",
        }
    }
}

impl EyeCalibration {
    /// The file (or `left eye` / `right eye`) for messages.
    fn label(&self, eye: Eye) -> String {
        self.origin
            .file
            .clone()
            .unwrap_or_else(|| format!("{} eye", eye.name()))
    }

    /// Per-eye checks of [`StereoRig::validate`] (all but the pairing and the frame size).
    fn validate(&self, eye: Eye) -> Result<(), CalibrationError> {
        let file = self.label(eye);
        let [kk, dk, rk, pk] = &self.origin.keys;
        check_distortion_len(&file, dk, self.distortion.len())?;
        check_finite(&file, kk, self.k.iter().flatten().copied())?;
        check_finite(&file, dk, self.distortion.iter().copied())?;
        check_finite(&file, rk, self.r.iter().flatten().copied())?;
        check_finite(&file, pk, self.p.iter().flatten().copied())?;
        let det_k = det3(&self.k);
        if det_k.abs() <= 1e-9 * frob(&self.k).powi(3) || det_k == 0.0 {
            return Err(CalibrationError::Singular {
                file,
                key: kk.clone(),
                det: det_k,
            });
        }
        let p3 = left3(&self.p);
        let det_p = det3(&p3);
        if det_p.abs() <= 1e-9 * frob(&p3).powi(3) || det_p == 0.0 {
            return Err(CalibrationError::Singular {
                file,
                key: pk.clone(),
                det: det_p,
            });
        }
        let mut ortho = 0.0f64;
        for i in 0..3 {
            for j in 0..3 {
                let dot: f64 = (0..3).map(|c| self.r[i][c] * self.r[j][c]).sum();
                let want = if i == j { 1.0 } else { 0.0 };
                ortho = ortho.max((dot - want).abs());
            }
        }
        let det_r = det3(&self.r);
        if ortho > 1e-3 || (det_r - 1.0).abs() > 1e-3 {
            return Err(CalibrationError::NotRotation {
                file,
                key: rk.clone(),
                detail: format!("max |R Rt - I| = {ortho:.2e}, det = {det_r:.6}"),
            });
        }
        Ok(())
    }
}

pub(crate) fn check_distortion_len(
    file: &str,
    key: &str,
    len: usize,
) -> Result<(), CalibrationError> {
    if matches!(len, 4 | 5 | 8) {
        Ok(())
    } else {
        Err(CalibrationError::DistortionLength {
            file: file.into(),
            key: key.into(),
            len,
        })
    }
}

pub(crate) fn check_finite(
    file: &str,
    key: &str,
    values: impl IntoIterator<Item = f64>,
) -> Result<(), CalibrationError> {
    match values.into_iter().enumerate().find(|(_, v)| !v.is_finite()) {
        None => Ok(()),
        Some((index, value)) => Err(CalibrationError::NotFinite {
            file: file.into(),
            key: key.into(),
            index,
            value,
        }),
    }
}

fn det3(m: &[[f64; 3]; 3]) -> f64 {
    m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
        - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
        + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
}

fn frob(m: &[[f64; 3]; 3]) -> f64 {
    m.iter().flatten().map(|v| v * v).sum::<f64>().sqrt()
}

fn left3(p: &[[f64; 4]; 3]) -> [[f64; 3]; 3] {
    [
        [p[0][0], p[0][1], p[0][2]],
        [p[1][0], p[1][1], p[1][2]],
        [p[2][0], p[2][1], p[2][2]],
    ]
}

impl StereoRig {
    /// A ROS `camera_info` YAML pair, as `camera_calibration` / `camera_info_manager` write them
    /// (`image_width`, `image_height`, `camera_matrix`, `distortion_model`,
    /// `distortion_coefficients`, `rectification_matrix`, `projection_matrix`).
    pub fn from_ros_files(left: &Path, right: &Path) -> Result<StereoRig, CalibrationError> {
        let lt = read(left)?;
        let rt = read(right)?;
        Ok(StereoRig {
            left: ros::parse(&lt, &left.display().to_string())?,
            right: ros::parse(&rt, &right.display().to_string())?,
        })
    }

    /// [`StereoRig::from_ros_files`] from the texts (errors name `left camera_info` /
    /// `right camera_info`).
    pub fn from_ros_str(left: &str, right: &str) -> Result<StereoRig, CalibrationError> {
        Ok(StereoRig {
            left: ros::parse(left, "left camera_info")?,
            right: ros::parse(right, "right camera_info")?,
        })
    }

    /// OpenCV `FileStorage` YAML: one file with everything, or several (e.g. `intrinsics.yml`
    /// with M1 D1 M2 D2 and `extrinsics.yml` with R T R1 R2 P1 P2 Q, as OpenCV's
    /// `stereo_calib` sample writes them), keys merged over the files (a later file wins).
    ///
    /// Keys: the camera matrices `M1` / `K1` / `cameraMatrix1` (and `…2`), distortions `D1` /
    /// `distCoeffs1`, rectification `R1`, `R2`, projections `P1`, `P2`; the image size from
    /// `image_width` + `image_height`, or `imageSize` / `image_size` / `size` (`[w, h]`), else
    /// 0 (unknown). `T` must have been in metres.
    pub fn from_opencv_files(paths: &[PathBuf]) -> Result<StereoRig, CalibrationError> {
        let mut texts = Vec::with_capacity(paths.len());
        for p in paths {
            texts.push((read(p)?, p.display().to_string()));
        }
        let refs: Vec<(&str, &str)> = texts
            .iter()
            .map(|(t, n)| (t.as_str(), n.as_str()))
            .collect();
        opencv::parse(&refs)
    }

    /// [`StereoRig::from_opencv_files`] from the texts (errors name `OpenCV YAML #i`).
    pub fn from_opencv_str(texts: &[&str]) -> Result<StereoRig, CalibrationError> {
        let names: Vec<String> = (0..texts.len())
            .map(|i| format!("OpenCV YAML #{i}"))
            .collect();
        let refs: Vec<(&str, &str)> = texts
            .iter()
            .zip(&names)
            .map(|(t, n)| (*t, n.as_str()))
            .collect();
        opencv::parse(&refs)
    }

    /// Everything a rectifier relies on: every number finite, K and the left 3x3 of P not
    /// singular, R a rotation (orthonormal, det +1, tolerance 1e-3), distortion 4, 5 or 8 long,
    /// the two projections row-aligned (same fy and cy, no vertical offset: a vertical rig or
    /// an unrectified P is an error), the baseline in (0.01, 2) m, the rectified intrinsics
    /// valid, and each eye's image size equal to the frame size when the file gives one.
    pub fn validate(&self, frame_width: u32, frame_height: u32) -> Result<(), CalibrationError> {
        self.left.validate(Eye::Left)?;
        self.right.validate(Eye::Right)?;
        let (l, r) = (&self.left.p, &self.right.p);
        let (lf, rf) = (self.left.label(Eye::Left), self.right.label(Eye::Right));
        let tol = |a: f64, b: f64| (a - b).abs() <= 1e-6 * a.abs().max(b.abs()).max(1.0);
        let mut bad = Vec::new();
        if !tol(l[0][0], r[0][0]) {
            bad.push(format!("fx {} vs {}", l[0][0], r[0][0]));
        }
        if !tol(l[1][1], r[1][1]) {
            bad.push(format!("fy {} vs {}", l[1][1], r[1][1]));
        }
        if !tol(l[1][2], r[1][2]) {
            bad.push(format!("cy {} vs {}", l[1][2], r[1][2]));
        }
        if r[1][3].abs() > 1e-6 * r[0][3].abs() + 1e-9 || l[1][3].abs() > 1e-9 {
            bad.push(format!("vertical offset P[1][3] {} / {}", l[1][3], r[1][3]));
        }
        if l[0][3].abs() > 1e-9 * r[0][3].abs() + 1e-9 {
            bad.push(format!(
                "left P[0][3] is {} (expected 0: left and right swapped?)",
                l[0][3]
            ));
        }
        if !bad.is_empty() {
            return Err(CalibrationError::NotRowAligned {
                left: lf,
                right: rf,
                detail: bad.join(", "),
            });
        }
        let rect = self.rectified();
        let b = rect.baseline_m;
        if !(b > 0.01 && b < 2.0) {
            let hint = if b >= 2.0 {
                "; the file is probably in mm (T in millimetres): calibrate with the square size in metres"
            } else if b < 0.0 {
                "; left and right swapped?"
            } else {
                ""
            };
            return Err(CalibrationError::Baseline {
                file: rf,
                key: self.right.origin.keys[3].clone(),
                baseline: b,
                hint,
            });
        }
        rect.validate()
            .map_err(|source| CalibrationError::Rectified {
                file: rf.clone(),
                source,
            })?;
        for (eye, e) in [(Eye::Left, &self.left), (Eye::Right, &self.right)] {
            let known = e.width != 0 || e.height != 0;
            if known && (e.width != frame_width || e.height != frame_height) {
                return Err(CalibrationError::SizeMismatch {
                    file: e.label(eye),
                    key: e.origin.size_key.clone(),
                    calib_width: e.width,
                    calib_height: e.height,
                    frame_width,
                    frame_height,
                });
            }
        }
        Ok(())
    }

    /// The rectified intrinsics the pair publishes: `fx = P1[0][0]`, `fy = P1[1][1]`,
    /// `cx_left = P1[0][2]`, `cx_right = P2[0][2]`, `cy = P1[1][2]`,
    /// `baseline_m = -P2[0][3] / P2[0][0]` (in the calibration's units, metres when `T` was).
    pub fn rectified(&self) -> StereoCalibration {
        let (l, r) = (&self.left.p, &self.right.p);
        StereoCalibration {
            fx: l[0][0],
            fy: l[1][1],
            cx_left: l[0][2],
            cx_right: r[0][2],
            cy: l[1][2],
            baseline_m: -r[0][3] / r[0][0],
        }
    }
}

fn read(path: &Path) -> Result<String, CalibrationError> {
    std::fs::read_to_string(path).map_err(|source| CalibrationError::Io {
        file: path.display().to_string(),
        source,
    })
}
