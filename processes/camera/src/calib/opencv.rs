//! OpenCV `cv::FileStorage` YAML: `!!opencv-matrix` mappings (rows, cols, dt, data), one file
//! with everything or several (the `intrinsics.yml` + `extrinsics.yml` of OpenCV's
//! `stereo_calib` sample), keys merged over the files.

use super::yaml::{data_key, fixed, load, uint, vector};
use super::{
    CalibrationError, EyeCalibration, Origin, StereoRig, check_distortion_len, check_finite,
};
use yaml_rust2::Yaml;

/// Key -> (file, value), later files overriding earlier ones.
struct Merged {
    entries: Vec<(String, String, Yaml)>,
    files: Vec<String>,
}

impl Merged {
    fn find(&self, names: &[&str]) -> Option<(&str, &str, &Yaml)> {
        // the last file that has any of the names wins
        self.entries
            .iter()
            .rev()
            .find(|(k, _, _)| names.contains(&k.as_str()))
            .map(|(k, f, v)| (k.as_str(), f.as_str(), v))
    }

    fn need(&self, names: &[&str]) -> Result<(&str, &str, &Yaml), CalibrationError> {
        self.find(names)
            .ok_or_else(|| CalibrationError::MissingKey {
                file: self.files.join(" + "),
                key: names.join("/"),
            })
    }
}

pub(crate) fn parse(texts: &[(&str, &str)]) -> Result<StereoRig, CalibrationError> {
    let mut m = Merged {
        entries: Vec::new(),
        files: texts.iter().map(|(_, f)| f.to_string()).collect(),
    };
    if texts.is_empty() {
        return Err(CalibrationError::MissingKey {
            file: "(no OpenCV files given)".into(),
            key: "M1".into(),
        });
    }
    for (text, file) in texts {
        for (k, v) in load(text, file)? {
            if let Some(k) = k.as_str() {
                m.entries.push((k.to_string(), file.to_string(), v));
            }
        }
    }
    let size = size(&m)?;
    Ok(StereoRig {
        left: eye(&m, '1', &size)?,
        right: eye(&m, '2', &size)?,
    })
}

/// The image size and its key, (0, 0) when no file gives it.
fn size(m: &Merged) -> Result<(u32, u32, String), CalibrationError> {
    if let (Some((_, fw, w)), Some((_, fh, h))) =
        (m.find(&["image_width"]), m.find(&["image_height"]))
    {
        return Ok((
            uint(w, fw, "image_width")?,
            uint(h, fh, "image_height")?,
            "image_width/image_height".into(),
        ));
    }
    if let Some((key, file, y)) = m.find(&["imageSize", "image_size", "size"]) {
        let v = vector(y, file, key)?;
        let ok = |x: f64| x.is_finite() && x >= 0.0 && x.fract() == 0.0 && x <= u32::MAX as f64;
        if v.len() != 2 || !ok(v[0]) || !ok(v[1]) {
            return Err(CalibrationError::BadValue {
                file: file.into(),
                key: key.into(),
                message: format!("{v:?} is not [width, height]"),
            });
        }
        return Ok((v[0] as u32, v[1] as u32, key.into()));
    }
    Ok((0, 0, "image_width/image_height".into()))
}

fn refs(a: &[String]) -> Vec<&str> {
    a.iter().map(String::as_str).collect()
}

fn eye(m: &Merged, i: char, size: &(u32, u32, String)) -> Result<EyeCalibration, CalibrationError> {
    let n = |base: &str| format!("{base}{i}");
    let (kn, dn, rn, pn) = (
        [n("M"), n("K"), n("cameraMatrix")],
        [n("D"), n("distCoeffs")],
        [n("R")],
        [n("P")],
    );
    let (kk, kf, ky) = m.need(&refs(&kn))?;
    let (dk, df, dy) = m.need(&refs(&dn))?;
    let (rk, rf, ry) = m.need(&refs(&rn))?;
    let (pk, pf, py) = m.need(&refs(&pn))?;
    let keys = [
        data_key(ky, kk),
        data_key(dy, dk),
        data_key(ry, rk),
        data_key(py, pk),
    ];
    let k = fixed::<3, 3>(ky, kf, kk)?;
    check_finite(kf, &keys[0], k.iter().flatten().copied())?;
    let distortion = vector(dy, df, dk)?;
    check_distortion_len(df, &keys[1], distortion.len())?;
    check_finite(df, &keys[1], distortion.iter().copied())?;
    let r = fixed::<3, 3>(ry, rf, rk)?;
    check_finite(rf, &keys[2], r.iter().flatten().copied())?;
    let p = fixed::<3, 4>(py, pf, pk)?;
    check_finite(pf, &keys[3], p.iter().flatten().copied())?;
    // one label for messages found later: the file of P when all keys are in one file
    let file = if [kf, df, rf].iter().all(|f| *f == pf) {
        pf.to_string()
    } else {
        format!("{kf} + {pf}")
    };
    Ok(EyeCalibration {
        width: size.0,
        height: size.1,
        k,
        distortion,
        r,
        p,
        origin: Origin {
            file: Some(file),
            keys,
            size_key: size.2.clone(),
        },
    })
}
