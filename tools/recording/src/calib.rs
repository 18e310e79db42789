//! regrasp's `calibration.toml` (Middlebury's `calib.txt` is read by [`crate::middlebury::calib`]).

use crate::{RecordingError, Result, io_err};
use serde::Deserialize;
use shared_types::{Pose, StereoCalibration};
use std::path::Path;

/// `calibration.toml`: the calibration of a folder of numbered pairs.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct CalibrationToml {
    fx: f64,
    fy: f64,
    cx_left: f64,
    cx_right: f64,
    cy: f64,
    baseline_m: f64,
    /// `torso <- camera`: row-major rotation and translation (m).
    #[serde(default)]
    camera_to_torso: Option<PoseToml>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct PoseToml {
    rotation: [f64; 9],
    translation: [f64; 3],
}

/// Reads `calibration.toml`; the pose is `None` when the file has no `camera_to_torso`.
pub fn read_toml(path: &Path) -> Result<(StereoCalibration, Option<Pose>)> {
    let text = std::fs::read_to_string(path).map_err(|e| io_err(path, e))?;
    let bad = |m: String| RecordingError::Calibration {
        path: path.display().to_string(),
        message: m,
    };
    let c: CalibrationToml = toml::from_str(&text).map_err(|e| bad(e.to_string()))?;
    let calibration = StereoCalibration {
        fx: c.fx,
        fy: c.fy,
        cx_left: c.cx_left,
        cx_right: c.cx_right,
        cy: c.cy,
        baseline_m: c.baseline_m,
    };
    calibration.validate().map_err(|e| bad(e.to_string()))?;
    let pose = c.camera_to_torso.map(|p| Pose {
        rotation: p.rotation,
        translation: p.translation,
    });
    if pose.is_some_and(|p| !p.is_finite()) {
        return Err(bad("camera_to_torso has a non-finite value".into()));
    }
    Ok((calibration, pose))
}
