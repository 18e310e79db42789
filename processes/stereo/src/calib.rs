//! Middlebury `calib.txt`: `cam0=[f 0 cx0; 0 f cy; 0 0 1]`, `cam1=[...]`, `doffs`, `baseline` (mm),
//! `width`, `height`, `ndisp`, optionally `vmin`/`vmax`. Stored in SI: the baseline in metres.

use std::path::Path;
use thiserror::Error;

/// Errors of calibration parsing.
#[derive(Debug, Error)]
pub enum CalibError {
    #[error("{path}: {reason}")]
    Io {
        path: String,
        reason: std::io::Error,
    },
    #[error("calib: missing key `{0}`")]
    Missing(&'static str),
    #[error("calib: key `{key}`: cannot parse {value:?}: {reason}")]
    Parse {
        key: String,
        value: String,
        reason: String,
    },
    #[error("calib: pair is not rectified: {what} differs (cam0 {cam0}, cam1 {cam1})")]
    NotRectified {
        what: &'static str,
        cam0: f64,
        cam1: f64,
    },
    #[error("calib: `{key}` = {value} is out of range: {reason}")]
    Range {
        key: &'static str,
        value: f64,
        reason: &'static str,
    },
}

/// A rectified stereo calibration in the Middlebury 2014 form.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Calib {
    /// Left camera matrix (pixels), row-major.
    pub cam0: [[f64; 3]; 3],
    /// Right camera matrix (pixels), row-major.
    pub cam1: [[f64; 3]; 3],
    /// `cx1 - cx0` in pixels: disparity offset so that `Z = f B / (d + doffs)`.
    pub doffs: f64,
    /// Baseline in metres.
    pub baseline_m: f64,
    pub width: usize,
    pub height: usize,
    /// Disparity search range given by the dataset (`0..ndisp`).
    pub ndisp: usize,
    pub vmin: Option<f64>,
    pub vmax: Option<f64>,
}

fn parse_matrix(key: &str, v: &str) -> Result<[[f64; 3]; 3], CalibError> {
    let err = |reason: &str| CalibError::Parse {
        key: key.into(),
        value: v.into(),
        reason: reason.into(),
    };
    let inner = v
        .trim()
        .strip_prefix('[')
        .and_then(|s| s.strip_suffix(']'))
        .ok_or_else(|| err("expected [a b c; d e f; g h i]"))?;
    let rows: Vec<&str> = inner.split(';').collect();
    if rows.len() != 3 {
        return Err(err("expected 3 rows separated by ';'"));
    }
    let mut m = [[0.0f64; 3]; 3];
    for (r, row) in rows.iter().enumerate() {
        let vals: Vec<&str> = row.split_whitespace().collect();
        if vals.len() != 3 {
            return Err(err("expected 3 values per row"));
        }
        for (c, t) in vals.iter().enumerate() {
            m[r][c] = t.parse().map_err(|_| err("not a number"))?;
            if !m[r][c].is_finite() {
                return Err(err("not finite"));
            }
        }
    }
    Ok(m)
}

impl Calib {
    /// Parse the text of a `calib.txt`.
    pub fn parse(text: &str) -> Result<Calib, CalibError> {
        let mut kv = std::collections::HashMap::new();
        for line in text.lines() {
            if let Some((k, v)) = line.split_once('=') {
                kv.insert(k.trim().to_ascii_lowercase(), v.trim().to_string());
            }
        }
        let get = |k: &'static str| kv.get(k).ok_or(CalibError::Missing(k));
        let num = |k: &'static str| -> Result<f64, CalibError> {
            let v = get(k)?;
            let x: f64 = v.parse().map_err(|_| CalibError::Parse {
                key: k.into(),
                value: v.clone(),
                reason: "not a number".into(),
            })?;
            if !x.is_finite() {
                return Err(CalibError::Range {
                    key: k,
                    value: x,
                    reason: "must be finite",
                });
            }
            Ok(x)
        };
        let int = |k: &'static str| -> Result<usize, CalibError> {
            let x = num(k)?;
            if x < 1.0 || x.fract() != 0.0 || x > 1e6 {
                return Err(CalibError::Range {
                    key: k,
                    value: x,
                    reason: "must be a positive integer",
                });
            }
            Ok(x as usize)
        };
        let cam0 = parse_matrix("cam0", get("cam0")?)?;
        let cam1 = parse_matrix("cam1", get("cam1")?)?;
        let baseline_mm = num("baseline")?;
        if baseline_mm <= 0.0 {
            return Err(CalibError::Range {
                key: "baseline",
                value: baseline_mm,
                reason: "must be > 0 mm",
            });
        }
        let calib = Calib {
            cam0,
            cam1,
            doffs: num("doffs")?,
            baseline_m: baseline_mm * 1e-3,
            width: int("width")?,
            height: int("height")?,
            ndisp: int("ndisp")?,
            vmin: num("vmin").ok(),
            vmax: num("vmax").ok(),
        };
        if calib.cam0[0][0] <= 0.0 {
            return Err(CalibError::Range {
                key: "cam0",
                value: calib.cam0[0][0],
                reason: "focal length must be > 0",
            });
        }
        let same = |a: f64, b: f64| (a - b).abs() <= 1e-6 * a.abs().max(1.0);
        if !same(calib.cam0[1][2], calib.cam1[1][2]) {
            return Err(CalibError::NotRectified {
                what: "cy",
                cam0: calib.cam0[1][2],
                cam1: calib.cam1[1][2],
            });
        }
        if !same(calib.cam0[1][1], calib.cam1[1][1]) {
            return Err(CalibError::NotRectified {
                what: "fy",
                cam0: calib.cam0[1][1],
                cam1: calib.cam1[1][1],
            });
        }
        if !same(calib.cam0[0][0], calib.cam1[0][0]) {
            return Err(CalibError::NotRectified {
                what: "fx",
                cam0: calib.cam0[0][0],
                cam1: calib.cam1[0][0],
            });
        }
        Ok(calib)
    }

    /// Read and parse a `calib.txt` file.
    pub fn load(path: &Path) -> Result<Calib, CalibError> {
        let text = std::fs::read_to_string(path).map_err(|reason| CalibError::Io {
            path: path.display().to_string(),
            reason,
        })?;
        Calib::parse(&text)
    }

    /// Focal length in pixels (left camera).
    pub fn focal_px(&self) -> f64 {
        self.cam0[0][0]
    }

    /// Intrinsics for [`crate::cloud`].
    pub fn intrinsics(&self) -> crate::cloud::StereoIntrinsics {
        crate::cloud::StereoIntrinsics {
            fx: self.cam0[0][0],
            fy: self.cam0[1][1],
            cx: self.cam0[0][2],
            cy: self.cam0[1][2],
            baseline_m: self.baseline_m,
            doffs: self.doffs,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const ADIRONDACK: &str = "cam0=[ 1038.018 0 322.037 ; 0 1038.018 243.393 ; 0 0 1 ] \n\
cam1=[ 1038.018 0 375.308 ; 0 1038.018 243.393 ; 0 0 1 ]\n doffs= 53.271 \nbaseline= 176.252\n width= 718\nheight= 496\n ndisp= 73\n isint=0\n vmin= 8 \nvmax= 65\n dyavg= 0.184\n";

    #[test]
    fn parses_middlebury_calib_in_si() {
        let c = Calib::parse(ADIRONDACK).unwrap();
        assert_eq!(c.focal_px(), 1038.018);
        assert_eq!(c.cam1[0][2], 375.308);
        assert!((c.baseline_m - 0.176252).abs() < 1e-12);
        assert_eq!((c.width, c.height, c.ndisp), (718, 496, 73));
        assert_eq!(c.doffs, 53.271);
        assert_eq!(c.vmax, Some(65.0));
        let k = c.intrinsics();
        assert_eq!((k.cx, k.cy), (322.037, 243.393));
    }

    #[test]
    fn rejects_unrectified_missing_and_malformed() {
        let bad_cy = ADIRONDACK.replace(
            "0 1038.018 243.393 ; 0 0 1 ]\n doffs",
            "0 1038.018 250.0 ; 0 0 1 ]\n doffs",
        );
        assert!(matches!(
            Calib::parse(&bad_cy),
            Err(CalibError::NotRectified { what: "cy", .. })
        ));
        let no_base = ADIRONDACK.replace("baseline= 176.252", "");
        assert!(matches!(
            Calib::parse(&no_base),
            Err(CalibError::Missing("baseline"))
        ));
        let bad_mat = ADIRONDACK.replace("[ 1038.018 0 322.037 ;", "[ 1038.018 0 ;");
        assert!(matches!(
            Calib::parse(&bad_mat),
            Err(CalibError::Parse { .. })
        ));
        let neg = ADIRONDACK.replace("baseline= 176.252", "baseline= -3");
        assert!(matches!(Calib::parse(&neg), Err(CalibError::Range { .. })));
        assert!(matches!(
            Calib::parse(&ADIRONDACK.replace("ndisp= 73", "ndisp= 7.5")),
            Err(CalibError::Range { .. })
        ));
    }
}
