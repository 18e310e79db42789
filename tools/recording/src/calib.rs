//! Calibration files: Middlebury's `calib.txt` and regrasp's `calibration.toml`.

use crate::{RecordingError, Result, io_err};
use serde::Deserialize;
use shared_types::{Pose, StereoCalibration};
use std::path::Path;

/// A Middlebury `calib.txt`: `cam0=[f 0 cx0; 0 f cy; 0 0 1]`, `cam1=[...]`, `doffs`,
/// `baseline` (mm), `width`, `height`, `ndisp`.
#[derive(Debug, Clone, PartialEq)]
pub struct MiddleburyCalib {
    pub calibration: StereoCalibration,
    pub width: Option<u32>,
    pub height: Option<u32>,
    pub ndisp: Option<u32>,
}

fn parse_matrix(v: &str) -> Option<[f64; 9]> {
    let inner = v.trim().strip_prefix('[')?.strip_suffix(']')?;
    let nums: Vec<f64> = inner
        .split(|c: char| c == ';' || c.is_whitespace())
        .filter(|s| !s.is_empty())
        .map(|s| s.parse().ok())
        .collect::<Option<_>>()?;
    nums.try_into().ok()
}

/// Parses Middlebury calib text; `path` names the file in errors.
pub fn parse_middlebury(text: &str, path: &Path) -> Result<MiddleburyCalib> {
    let bad = |m: String| RecordingError::Calibration {
        path: path.display().to_string(),
        message: m,
    };
    let mut cam0 = None;
    let mut cam1 = None;
    let mut baseline_mm = None;
    let mut doffs = None;
    let (mut width, mut height, mut ndisp) = (None, None, None);
    for (no, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let Some((k, v)) = line.split_once('=') else {
            return Err(bad(format!(
                "line {}: expected `key=value`, got `{line}`",
                no + 1
            )));
        };
        let (k, v) = (k.trim(), v.trim());
        let num = |v: &str| {
            v.parse::<f64>()
                .map_err(|_| bad(format!("line {}: `{k}` is not a number: `{v}`", no + 1)))
        };
        match k {
            "cam0" => {
                cam0 = Some(
                    parse_matrix(v)
                        .ok_or_else(|| bad(format!("line {}: cam0 is not a 3x3 matrix", no + 1)))?,
                )
            }
            "cam1" => {
                cam1 = Some(
                    parse_matrix(v)
                        .ok_or_else(|| bad(format!("line {}: cam1 is not a 3x3 matrix", no + 1)))?,
                )
            }
            "baseline" => baseline_mm = Some(num(v)?),
            "doffs" => doffs = Some(num(v)?),
            "width" => width = Some(num(v)? as u32),
            "height" => height = Some(num(v)? as u32),
            "ndisp" => ndisp = Some(num(v)? as u32),
            _ => {} // isint, vmin, vmax, dyavg, dymax: not needed here
        }
    }
    let cam0 = cam0.ok_or_else(|| bad("missing `cam0`".into()))?;
    let cam1 = cam1.ok_or_else(|| bad("missing `cam1`".into()))?;
    let baseline_mm = baseline_mm.ok_or_else(|| bad("missing `baseline`".into()))?;
    if (cam0[5] - cam1[5]).abs() > 1e-6 {
        return Err(bad(format!(
            "not rectified: cy of cam0 ({}) differs from cam1 ({})",
            cam0[5], cam1[5]
        )));
    }
    let calibration = StereoCalibration {
        fx: cam0[0],
        fy: cam0[4],
        cx_left: cam0[2],
        cx_right: cam1[2],
        cy: cam0[5],
        baseline_m: baseline_mm / 1000.0,
    };
    if let Some(d) = doffs
        && (d - calibration.doffs()).abs() > 1e-3
    {
        return Err(bad(format!(
            "doffs {d} disagrees with cx1 - cx0 = {}",
            calibration.doffs()
        )));
    }
    calibration.validate().map_err(|e| bad(e.to_string()))?;
    Ok(MiddleburyCalib {
        calibration,
        width,
        height,
        ndisp,
    })
}

/// Reads a Middlebury `calib.txt`.
pub fn read_middlebury(path: &Path) -> Result<MiddleburyCalib> {
    let text = std::fs::read_to_string(path).map_err(|e| io_err(path, e))?;
    parse_middlebury(&text, path)
}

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

/// Reads `calibration.toml`.
pub fn read_toml(path: &Path) -> Result<(StereoCalibration, Pose)> {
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
    let pose = c.camera_to_torso.map_or(Pose::IDENTITY, |p| Pose {
        rotation: p.rotation,
        translation: p.translation,
    });
    if !pose.is_finite() {
        return Err(bad("camera_to_torso has a non-finite value".into()));
    }
    Ok((calibration, pose))
}

#[cfg(test)]
mod tests {
    use super::*;

    const TEDDY: &str = "cam0=[1500 0 199; 0 1500 187; 0 0 1]\ncam1=[1500 0 251; 0 1500 187; 0 0 1]\ndoffs=52\nbaseline=80\nwidth=450\nheight=375\nndisp=64\n";

    #[test]
    fn parses_middlebury() {
        let c = parse_middlebury(TEDDY, Path::new("calib.txt")).unwrap();
        assert_eq!(c.calibration.fx, 1500.0);
        assert_eq!(c.calibration.doffs(), 52.0);
        assert!((c.calibration.baseline_m - 0.08).abs() < 1e-12);
        assert_eq!(
            (c.width, c.height, c.ndisp),
            (Some(450), Some(375), Some(64))
        );
    }

    #[test]
    fn rejects_unrectified_and_missing() {
        let e = parse_middlebury(
            &TEDDY
                .replace("1500 188", "x")
                .replace("0 1500 187; 0 0 1]\ndoffs", "0 1500 190; 0 0 1]\ndoffs"),
            Path::new("c.txt"),
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("not rectified"), "{e}");
        let e = parse_middlebury("cam0=[1 0 0; 0 1 0; 0 0 1]\n", Path::new("c.txt"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("cam1"), "{e}");
        let e = parse_middlebury(
            &TEDDY.replace("baseline=80", "baseline=eighty"),
            Path::new("c.txt"),
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("baseline"), "{e}");
    }

    #[test]
    fn reads_the_shared_middlebury_calibrations() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../../shared/data/stereo/middlebury2014_Q");
        let Ok(entries) = std::fs::read_dir(&dir) else {
            eprintln!(
                "skipping: {} not found (the shared data folder is absent)",
                dir.display()
            );
            return;
        };
        let mut n = 0;
        for e in entries.flatten() {
            let c = read_middlebury(&e.path().join("calib.txt")).unwrap();
            assert!(c.calibration.fx > 0.0 && c.ndisp.unwrap() > 0);
            n += 1;
        }
        assert!(n >= 6);
    }
}
