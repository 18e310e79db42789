//! ROS `sensor_msgs/CameraInfo` YAML, as `camera_calibration` and `camera_info_manager` write
//! it (one file per eye).

use super::yaml::{data_key, fixed, get, load, uint, vector};
use super::{CalibrationError, EyeCalibration, Origin, check_distortion_len, check_finite};

pub(crate) fn parse(text: &str, file: &str) -> Result<EyeCalibration, CalibrationError> {
    let h = load(text, file)?;
    let need = |key: &str| {
        get(&h, key).ok_or_else(|| CalibrationError::MissingKey {
            file: file.into(),
            key: key.into(),
        })
    };
    let width = uint(need("image_width")?, file, "image_width")?;
    let height = uint(need("image_height")?, file, "image_height")?;
    let (ky, dy, ry, py) = (
        need("camera_matrix")?,
        need("distortion_coefficients")?,
        need("rectification_matrix")?,
        need("projection_matrix")?,
    );
    let keys = [
        data_key(ky, "camera_matrix"),
        data_key(dy, "distortion_coefficients"),
        data_key(ry, "rectification_matrix"),
        data_key(py, "projection_matrix"),
    ];
    // camera_info_manager omits the model for an all-zero plumb bob in old files
    match get(&h, "distortion_model") {
        None => {}
        Some(m) => match m.as_str() {
            Some("plumb_bob" | "rational_polynomial") => {}
            Some(other) => {
                return Err(CalibrationError::UnsupportedModel {
                    file: file.into(),
                    model: other.into(),
                });
            }
            None => {
                return Err(CalibrationError::BadValue {
                    file: file.into(),
                    key: "distortion_model".into(),
                    message: format!("expected a name, found {}", super::yaml::kind(m)),
                });
            }
        },
    }
    let k = fixed::<3, 3>(ky, file, "camera_matrix")?;
    check_finite(file, &keys[0], k.iter().flatten().copied())?;
    let distortion = vector(dy, file, "distortion_coefficients")?;
    check_distortion_len(file, &keys[1], distortion.len())?;
    check_finite(file, &keys[1], distortion.iter().copied())?;
    let r = fixed::<3, 3>(ry, file, "rectification_matrix")?;
    check_finite(file, &keys[2], r.iter().flatten().copied())?;
    let p = fixed::<3, 4>(py, file, "projection_matrix")?;
    check_finite(file, &keys[3], p.iter().flatten().copied())?;
    Ok(EyeCalibration {
        width,
        height,
        k,
        distortion,
        r,
        p,
        origin: Origin {
            file: Some(file.into()),
            keys,
            size_key: "image_width/image_height".into(),
        },
    })
}
