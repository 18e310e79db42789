//! The bits of YAML both calibration formats share: loading (OpenCV's `%YAML` directive
//! stripped), numbers (YAML reals, integers, OpenCV's `.Nan` / `.Inf`) and `{rows, cols, data}`
//! matrices (ROS messages and OpenCV's `!!opencv-matrix` alike).

use super::CalibrationError;
use yaml_rust2::{Yaml, YamlLoader};

/// The top-level mapping of `text`.
pub(crate) fn load(text: &str, file: &str) -> Result<yaml_rust2::yaml::Hash, CalibrationError> {
    // cv::FileStorage writes `%YAML:1.0` (OpenCV 3/4) or `%YAML 1.2` (5): the first is not a
    // valid directive for yaml-rust2 and neither is needed.
    let body = match text.trim_start_matches('\u{feff}').split_once('\n') {
        Some((first, rest)) if first.trim_start().starts_with("%YAML") => rest,
        None if text.trim_start().starts_with("%YAML") => "",
        _ => text,
    };
    let docs = YamlLoader::load_from_str(body).map_err(|e| CalibrationError::Yaml {
        file: file.into(),
        message: e.to_string(),
    })?;
    match docs.into_iter().next() {
        Some(Yaml::Hash(h)) => Ok(h),
        Some(other) => Err(CalibrationError::Yaml {
            file: file.into(),
            message: format!("the top level is {}, not a mapping", kind(&other)),
        }),
        None => Err(CalibrationError::Yaml {
            file: file.into(),
            message: "empty document".into(),
        }),
    }
}

pub(crate) fn kind(y: &Yaml) -> &'static str {
    match y {
        Yaml::Real(_) => "a real",
        Yaml::Integer(_) => "an integer",
        Yaml::String(_) => "a string",
        Yaml::Boolean(_) => "a boolean",
        Yaml::Array(_) => "a sequence",
        Yaml::Hash(_) => "a mapping",
        Yaml::Alias(_) => "an alias",
        Yaml::Null => "null",
        Yaml::BadValue => "a bad value",
    }
}

/// A number: YAML real or integer; also the spellings OpenCV and Python write for non-finite
/// values (`.Nan`, `.Inf`, `-.Inf`, `nan`, `inf`), which [`check_finite`](super::check_finite)
/// then reports with their key and index.
pub(crate) fn number(y: &Yaml) -> Option<f64> {
    match y {
        Yaml::Integer(i) => Some(*i as f64),
        Yaml::Real(s) | Yaml::String(s) => {
            let t = s.trim();
            let l = t.to_ascii_lowercase();
            match l.as_str() {
                ".nan" | "nan" | "+.nan" | "-.nan" => Some(f64::NAN),
                ".inf" | "+.inf" | "inf" | "+inf" | "infinity" => Some(f64::INFINITY),
                "-.inf" | "-inf" | "-infinity" => Some(f64::NEG_INFINITY),
                _ if t.bytes().any(|b| b.is_ascii_digit()) => t.parse::<f64>().ok(),
                _ => None,
            }
        }
        _ => None,
    }
}

pub(crate) fn get<'a>(h: &'a yaml_rust2::yaml::Hash, key: &str) -> Option<&'a Yaml> {
    h.get(&Yaml::String(key.into()))
}

/// An unsigned integer (image sizes).
pub(crate) fn uint(y: &Yaml, file: &str, key: &str) -> Result<u32, CalibrationError> {
    let bad = |m: String| CalibrationError::BadValue {
        file: file.into(),
        key: key.into(),
        message: m,
    };
    let v = number(y).ok_or_else(|| bad(format!("expected a size, found {}", kind(y))))?;
    if v.is_finite() && v >= 0.0 && v.fract() == 0.0 && v <= u32::MAX as f64 {
        Ok(v as u32)
    } else {
        Err(bad(format!("{v} is not an image size")))
    }
}

/// A `{rows, cols, data}` matrix (a ROS message field or an `!!opencv-matrix`), or a plain
/// sequence of numbers; `data` row-major. Non-finite entries are kept (reported later with
/// their index). `key` is the mapping key, messages say `{key}.data`.
pub(crate) fn matrix(
    y: &Yaml,
    file: &str,
    key: &str,
) -> Result<(usize, usize, Vec<f64>), CalibrationError> {
    let bad = |k: String, m: String| CalibrationError::BadValue {
        file: file.into(),
        key: k,
        message: m,
    };
    let (rows, cols, data) = match y {
        Yaml::Hash(h) => {
            let data = get(h, "data").ok_or_else(|| CalibrationError::MissingKey {
                file: file.into(),
                key: format!("{key}.data"),
            })?;
            let dim = |name: &str| -> Result<Option<usize>, CalibrationError> {
                match get(h, name) {
                    None => Ok(None),
                    Some(v) => uint(v, file, &format!("{key}.{name}")).map(|u| Some(u as usize)),
                }
            };
            (dim("rows")?, dim("cols")?, data)
        }
        Yaml::Array(_) => (None, None, y),
        other => {
            return Err(bad(
                key.into(),
                format!("expected a matrix, found {}", kind(other)),
            ));
        }
    };
    let dkey = if matches!(y, Yaml::Hash(_)) {
        format!("{key}.data")
    } else {
        key.to_string()
    };
    let items = match data {
        Yaml::Array(a) => a,
        other => {
            return Err(bad(
                dkey,
                format!("expected a sequence, found {}", kind(other)),
            ));
        }
    };
    let mut v = Vec::with_capacity(items.len());
    for (i, it) in items.iter().enumerate() {
        match number(it) {
            Some(x) => v.push(x),
            None => {
                return Err(bad(
                    format!("{dkey}[{i}]"),
                    format!("expected a number, found {}", kind(it)),
                ));
            }
        }
    }
    let (rows, cols) = match (rows, cols) {
        (Some(r), Some(c)) => (r, c),
        (Some(r), None) => (r, v.len().checked_div(r).unwrap_or(0)),
        (None, Some(c)) => (v.len().checked_div(c).unwrap_or(0), c),
        (None, None) => (1, v.len()),
    };
    if rows.checked_mul(cols) != Some(v.len()) {
        return Err(bad(
            dkey,
            format!("{} numbers for a {rows}x{cols} matrix", v.len()),
        ));
    }
    Ok((rows, cols, v))
}

/// A matrix of exactly `R`x`C` (`key`'s data row-major).
pub(crate) fn fixed<const R: usize, const C: usize>(
    y: &Yaml,
    file: &str,
    key: &str,
) -> Result<[[f64; C]; R], CalibrationError> {
    let (rows, cols, v) = matrix(y, file, key)?;
    if rows * cols != R * C || !(rows == R && cols == C || rows == 1 || cols == 1) {
        return Err(CalibrationError::BadValue {
            file: file.into(),
            key: key.into(),
            message: format!("{rows}x{cols}; expected {R}x{C}"),
        });
    }
    let mut m = [[0.0; C]; R];
    for (i, x) in v.into_iter().enumerate() {
        m[i / C][i % C] = x;
    }
    Ok(m)
}

/// A vector (any 1xN / Nx1 matrix or sequence).
pub(crate) fn vector(y: &Yaml, file: &str, key: &str) -> Result<Vec<f64>, CalibrationError> {
    let (rows, cols, v) = matrix(y, file, key)?;
    if rows > 1 && cols > 1 {
        return Err(CalibrationError::BadValue {
            file: file.into(),
            key: key.into(),
            message: format!("{rows}x{cols}; expected a vector"),
        });
    }
    Ok(v)
}

/// The data key messages use for `key` (`{key}.data` for mappings).
pub(crate) fn data_key(y: &Yaml, key: &str) -> String {
    if matches!(y, Yaml::Hash(_)) {
        format!("{key}.data")
    } else {
        key.to_string()
    }
}
