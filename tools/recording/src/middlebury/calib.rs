//! Middlebury `calib.txt`: `cam0=[f 0 cx0; 0 f cy; 0 0 1]`, `cam1=[...]`, `doffs`, `baseline` (mm),
//! `width`, `height`, `ndisp`, optionally `vmin`/`vmax` (and keys not needed here: `isint`,
//! `dyavg`, `dymax`). One `key=value` per line; empty lines and `#` comments are skipped. Stored
//! in SI: the baseline in metres.

use shared_types::StereoCalibration;
use std::path::Path;
use thiserror::Error;

/// Errors of reading or parsing a `calib.txt`; each names the file, and the key or line.
#[derive(Debug, Error)]
pub enum CalibError {
    #[error("{path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
    #[error("{path}: line {line}: expected `key=value`, got `{text}`")]
    Syntax {
        path: String,
        line: usize,
        text: String,
    },
    #[error("{path}: missing key `{key}`")]
    Missing { path: String, key: &'static str },
    #[error("{path}: line {line}: key `{key}`: cannot parse {value:?}: {reason}")]
    Parse {
        path: String,
        line: usize,
        key: String,
        value: String,
        reason: String,
    },
    #[error("{path}: pair is not rectified: {what} differs (cam0 {cam0}, cam1 {cam1})")]
    NotRectified {
        path: String,
        what: &'static str,
        cam0: f64,
        cam1: f64,
    },
    #[error("{path}: `{key}` = {value} is out of range: {reason}")]
    Range {
        path: String,
        key: &'static str,
        value: f64,
        reason: String,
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

/// One `key=value` of the file with its 1-based line number.
struct Entry {
    line: usize,
    value: String,
}

fn parse_matrix(path: &str, key: &str, e: &Entry) -> Result<[[f64; 3]; 3], CalibError> {
    let err = |reason: &str| CalibError::Parse {
        path: path.into(),
        line: e.line,
        key: key.into(),
        value: e.value.clone(),
        reason: reason.into(),
    };
    let inner = e
        .value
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
    /// Parse the text of a `calib.txt`; `path` names the file in errors.
    pub fn parse(text: &str, path: &Path) -> Result<Calib, CalibError> {
        let path = path.display().to_string();
        let mut kv = std::collections::HashMap::new();
        for (no, line) in text.lines().enumerate() {
            let t = line.trim();
            if t.is_empty() || t.starts_with('#') {
                continue;
            }
            let Some((k, v)) = t.split_once('=') else {
                return Err(CalibError::Syntax {
                    path,
                    line: no + 1,
                    text: t.to_string(),
                });
            };
            kv.insert(
                k.trim().to_ascii_lowercase(),
                Entry {
                    line: no + 1,
                    value: v.trim().to_string(),
                },
            );
        }
        let get = |k: &'static str| {
            kv.get(k).ok_or_else(|| CalibError::Missing {
                path: path.clone(),
                key: k,
            })
        };
        let num = |k: &'static str| -> Result<f64, CalibError> {
            let e = get(k)?;
            let x: f64 = e.value.parse().map_err(|_| CalibError::Parse {
                path: path.clone(),
                line: e.line,
                key: k.into(),
                value: e.value.clone(),
                reason: "not a number".into(),
            })?;
            if !x.is_finite() {
                return Err(CalibError::Range {
                    path: path.clone(),
                    key: k,
                    value: x,
                    reason: "must be finite".into(),
                });
            }
            Ok(x)
        };
        let int = |k: &'static str| -> Result<usize, CalibError> {
            let x = num(k)?;
            if x < 1.0 || x.fract() != 0.0 || x > 1e6 {
                return Err(CalibError::Range {
                    path: path.clone(),
                    key: k,
                    value: x,
                    reason: "must be a positive integer".into(),
                });
            }
            Ok(x as usize)
        };
        let range = |key, value, reason: String| CalibError::Range {
            path: path.clone(),
            key,
            value,
            reason,
        };
        let cam0 = parse_matrix(&path, "cam0", get("cam0")?)?;
        let cam1 = parse_matrix(&path, "cam1", get("cam1")?)?;
        let baseline_mm = num("baseline")?;
        if baseline_mm <= 0.0 {
            return Err(range("baseline", baseline_mm, "must be > 0 mm".into()));
        }
        let calib = Calib {
            cam0,
            cam1,
            doffs: num("doffs")?,
            baseline_m: baseline_mm * 1e-3,
            width: int("width")?,
            height: int("height")?,
            ndisp: int("ndisp")?,
            vmin: kv.contains_key("vmin").then(|| num("vmin")).transpose()?,
            vmax: kv.contains_key("vmax").then(|| num("vmax")).transpose()?,
        };
        if calib.cam0[0][0] <= 0.0 {
            return Err(range(
                "cam0",
                calib.cam0[0][0],
                "focal length must be > 0".into(),
            ));
        }
        let same = |a: f64, b: f64| (a - b).abs() <= 1e-6 * a.abs().max(1.0);
        for (what, r, c) in [("cy", 1, 2), ("fy", 1, 1), ("fx", 0, 0)] {
            if !same(calib.cam0[r][c], calib.cam1[r][c]) {
                return Err(CalibError::NotRectified {
                    path,
                    what,
                    cam0: calib.cam0[r][c],
                    cam1: calib.cam1[r][c],
                });
            }
        }
        let cx_diff = calib.cam1[0][2] - calib.cam0[0][2];
        if (calib.doffs - cx_diff).abs() > 1e-3 {
            return Err(range(
                "doffs",
                calib.doffs,
                format!("disagrees with cx1 - cx0 = {cx_diff}"),
            ));
        }
        Ok(calib)
    }

    /// Read and parse a `calib.txt` file.
    pub fn load(path: &Path) -> Result<Calib, CalibError> {
        let text = std::fs::read_to_string(path).map_err(|source| CalibError::Io {
            path: path.display().to_string(),
            source,
        })?;
        Calib::parse(&text, path)
    }

    /// Focal length in pixels (left camera).
    pub fn focal_px(&self) -> f64 {
        self.cam0[0][0]
    }

    /// The calibration in the form the pipeline carries on the wire.
    pub fn calibration(&self) -> StereoCalibration {
        StereoCalibration {
            fx: self.cam0[0][0],
            fy: self.cam0[1][1],
            cx_left: self.cam0[0][2],
            cx_right: self.cam1[0][2],
            cy: self.cam0[1][2],
            baseline_m: self.baseline_m,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const ADIRONDACK: &str = "cam0=[ 1038.018 0 322.037 ; 0 1038.018 243.393 ; 0 0 1 ] \n\
cam1=[ 1038.018 0 375.308 ; 0 1038.018 243.393 ; 0 0 1 ]\n doffs= 53.271 \nbaseline= 176.252\n width= 718\nheight= 496\n ndisp= 73\n isint=0\n vmin= 8 \nvmax= 65\n dyavg= 0.184\n";

    const TEDDY: &str = "cam0=[1500 0 199; 0 1500 187; 0 0 1]\ncam1=[1500 0 251; 0 1500 187; 0 0 1]\ndoffs=52\nbaseline=80\nwidth=450\nheight=375\nndisp=64\n";

    fn parse(text: &str) -> Result<Calib, CalibError> {
        Calib::parse(text, Path::new("calib.txt"))
    }

    #[test]
    fn parses_middlebury_calib_in_si() {
        let c = parse(ADIRONDACK).unwrap();
        assert_eq!(c.focal_px(), 1038.018);
        assert_eq!(c.cam1[0][2], 375.308);
        assert!((c.baseline_m - 0.176252).abs() < 1e-12);
        assert_eq!((c.width, c.height, c.ndisp), (718, 496, 73));
        assert_eq!(c.doffs, 53.271);
        assert_eq!(c.vmax, Some(65.0));
        let k = c.calibration();
        assert_eq!((k.cx_left, k.cy), (322.037, 243.393));
    }

    #[test]
    fn parses_middlebury() {
        let c = parse(TEDDY).unwrap().calibration();
        assert_eq!(c.fx, 1500.0);
        assert_eq!(c.doffs(), 52.0);
        assert!((c.baseline_m - 0.08).abs() < 1e-12);
        let c = parse(TEDDY).unwrap();
        assert_eq!((c.width, c.height, c.ndisp), (450, 375, 64));
    }

    #[test]
    fn rejects_unrectified_missing_and_malformed() {
        let bad_cy = ADIRONDACK.replace(
            "0 1038.018 243.393 ; 0 0 1 ]\n doffs",
            "0 1038.018 250.0 ; 0 0 1 ]\n doffs",
        );
        assert!(matches!(
            parse(&bad_cy),
            Err(CalibError::NotRectified { what: "cy", .. })
        ));
        let no_base = ADIRONDACK.replace("baseline= 176.252", "");
        assert!(matches!(
            parse(&no_base),
            Err(CalibError::Missing {
                key: "baseline",
                ..
            })
        ));
        let bad_mat = ADIRONDACK.replace("[ 1038.018 0 322.037 ;", "[ 1038.018 0 ;");
        assert!(matches!(
            parse(&bad_mat),
            Err(CalibError::Parse { line: 1, .. })
        ));
        let neg = ADIRONDACK.replace("baseline= 176.252", "baseline= -3");
        assert!(matches!(parse(&neg), Err(CalibError::Range { .. })));
        assert!(matches!(
            parse(&ADIRONDACK.replace("ndisp= 73", "ndisp= 7.5")),
            Err(CalibError::Range { key: "ndisp", .. })
        ));
        let e = parse(&TEDDY.replace("doffs=52", "doffs=50"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("doffs") && e.contains("cx1 - cx0"), "{e}");
        let e = parse(&TEDDY.replace("ndisp=64", "ndisp 64"))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("calib.txt: line 7") && e.contains("key=value"),
            "{e}"
        );
    }

    #[test]
    fn rejects_unrectified_and_missing() {
        let e = Calib::parse(
            &TEDDY
                .replace("1500 188", "x")
                .replace("0 1500 187; 0 0 1]\ndoffs", "0 1500 190; 0 0 1]\ndoffs"),
            Path::new("c.txt"),
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("not rectified") && e.contains("c.txt"), "{e}");
        let e = Calib::parse("cam0=[1 0 0; 0 1 0; 0 0 1]\n", Path::new("c.txt"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("cam1"), "{e}");
        let e = Calib::parse(
            &TEDDY.replace("baseline=80", "baseline=eighty"),
            Path::new("c.txt"),
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("baseline") && e.contains("line 4"), "{e}");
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
            let c = Calib::load(&e.path().join("calib.txt")).unwrap();
            assert!(c.calibration().fx > 0.0 && c.ndisp > 0);
            c.calibration().validate().unwrap();
            n += 1;
        }
        assert!(n >= 6);
    }
}
