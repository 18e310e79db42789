//! The stereo camera (`config/camera.toml`): a rectified pair with Bumblebee2-like intrinsics,
//! its pose on the torso given as a position and a point it looks at (torso frame, z up), and
//! the sensor's noise and blur. Camera frame: left optical centre, x right, y down, z forward;
//! the right eye sits at x = baseline. Pixel centres are at integer coordinates.

use crate::error::{Result, SynthError, invalid, io_err};
use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};
use shared_types::{Pose, StereoCalibration};
use std::path::Path;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraPoseSpec {
    /// Left optical centre in the torso frame (m).
    pub position: [f64; 3],
    /// A point on the optical axis in the torso frame (m); the image's up is the torso's +z.
    pub look_at: [f64; 3],
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SensorSpec {
    /// Standard deviation of additive Gaussian noise (grey levels of 0..255), per channel.
    pub noise_sigma: f64,
    /// Standard deviation of a Gaussian optical blur (pixels); 0 = sharp.
    pub blur_sigma: f64,
}

impl Default for SensorSpec {
    fn default() -> Self {
        SensorSpec {
            noise_sigma: 1.5,
            blur_sigma: 0.0,
        }
    }
}

/// `config/camera.toml` as written.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraFile {
    pub width: u32,
    pub height: u32,
    pub fx: f64,
    pub fy: f64,
    pub cx_left: f64,
    pub cx_right: f64,
    pub cy: f64,
    pub baseline_m: f64,
    pub pose: CameraPoseSpec,
    #[serde(default)]
    pub sensor: SensorSpec,
    /// The live camera's device, format and calibration files, read by the `camera` process
    /// (`camera::config::CaptureConfig`); the renderer ignores it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub capture: Option<toml::Value>,
}

/// A validated stereo camera.
#[derive(Debug, Clone, PartialEq)]
pub struct StereoCamera {
    pub width: u32,
    pub height: u32,
    pub calibration: StereoCalibration,
    pub pose_spec: CameraPoseSpec,
    /// `torso <- camera` (left eye).
    pub camera_to_torso: Isometry3<f64>,
    pub sensor: SensorSpec,
}

/// Rotation `torso <- camera` of a camera at `position` looking at `target` with the image's up
/// along torso +z. `None` when the view direction is vertical or zero.
pub fn look_at(position: [f64; 3], target: [f64; 3]) -> Option<Rotation3<f64>> {
    let p = Pose::look_at(position, target)?;
    Some(Rotation3::from_matrix_unchecked(Matrix3::from_row_slice(
        &p.rotation,
    )))
}

impl StereoCamera {
    /// The camera of `config/camera.toml` (a test checks that the file equals this).
    pub fn default_bumblebee() -> StereoCamera {
        // 66° horizontal field of view on 640 pixels.
        let fx = 320.0 / 33f64.to_radians().tan();
        let file = CameraFile {
            width: 640,
            height: 480,
            fx,
            fy: fx,
            cx_left: 319.5,
            cx_right: 319.5,
            cy: 239.5,
            baseline_m: 0.12,
            pose: CameraPoseSpec {
                position: [0.2, -0.15, 1.3],
                look_at: [0.85, -0.45, 0.55],
            },
            sensor: SensorSpec::default(),
            capture: None,
        };
        // The built-in values are valid by construction.
        Self::from_file(file, Path::new("<built-in camera>"))
            .unwrap_or_else(|e| unreachable!("{e}"))
    }

    pub fn load(path: &Path) -> Result<StereoCamera> {
        let text = std::fs::read_to_string(path).map_err(|e| io_err(path, e))?;
        Self::from_toml_str(&text, path)
    }

    pub fn from_toml_str(text: &str, path: &Path) -> Result<StereoCamera> {
        let f: CameraFile = toml::from_str(text).map_err(|e| SynthError::Parse {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        Self::from_file(f, path)
    }

    pub fn from_file(f: CameraFile, path: &Path) -> Result<StereoCamera> {
        if f.width < 16 || f.height < 16 {
            return Err(invalid(
                path,
                "width",
                format!("image must be at least 16x16, got {}x{}", f.width, f.height),
            ));
        }
        let calibration = StereoCalibration {
            fx: f.fx,
            fy: f.fy,
            cx_left: f.cx_left,
            cx_right: f.cx_right,
            cy: f.cy,
            baseline_m: f.baseline_m,
        };
        for (k, v, positive) in [
            ("fx", f.fx, true),
            ("fy", f.fy, true),
            ("cx_left", f.cx_left, false),
            ("cx_right", f.cx_right, false),
            ("cy", f.cy, false),
            ("baseline_m", f.baseline_m, true),
        ] {
            if !v.is_finite() || (positive && v <= 0.0) {
                let need = if positive {
                    "a finite value > 0"
                } else {
                    "finite"
                };
                return Err(invalid(path, k, format!("must be {need}, got {v}")));
            }
        }
        calibration
            .validate()
            .map_err(|e| invalid(path, e.field, e.to_string()))?;
        for (k, v) in [
            ("pose.position", f.pose.position),
            ("pose.look_at", f.pose.look_at),
        ] {
            if !v.iter().all(|x| x.is_finite()) {
                return Err(invalid(path, k, "must be finite"));
            }
        }
        let rot = look_at(f.pose.position, f.pose.look_at).ok_or_else(|| {
            invalid(
                path,
                "pose.look_at",
                "must differ from pose.position and not be straight above or below it",
            )
        })?;
        for (k, v) in [
            ("sensor.noise_sigma", f.sensor.noise_sigma),
            ("sensor.blur_sigma", f.sensor.blur_sigma),
        ] {
            if !(v.is_finite() && (0.0..=50.0).contains(&v)) {
                return Err(invalid(path, k, format!("must be in 0..=50, got {v}")));
            }
        }
        Ok(StereoCamera {
            width: f.width,
            height: f.height,
            calibration,
            camera_to_torso: Isometry3::from_parts(
                Translation3::from(Vector3::from(f.pose.position)),
                UnitQuaternion::from_rotation_matrix(&rot),
            ),
            pose_spec: f.pose,
            sensor: f.sensor,
        })
    }

    /// The same camera at a resolution scaled by `s` (tests use small images).
    pub fn scaled(&self, s: f64) -> StereoCamera {
        let mut c = self.clone();
        c.width = ((self.width as f64 * s).round() as u32).max(16);
        c.height = ((self.height as f64 * s).round() as u32).max(16);
        let sx = c.width as f64 / self.width as f64;
        let sy = c.height as f64 / self.height as f64;
        let k = &mut c.calibration;
        k.fx *= sx;
        k.fy *= sy;
        k.cx_left = (k.cx_left + 0.5) * sx - 0.5;
        k.cx_right = (k.cx_right + 0.5) * sx - 0.5;
        k.cy = (k.cy + 0.5) * sy - 0.5;
        c
    }

    /// The camera mirrored in the torso's x–z plane (for left-to-right scenes).
    pub fn mirrored(&self) -> StereoCamera {
        let m = |p: [f64; 3]| [p[0], -p[1], p[2]];
        let pose_spec = CameraPoseSpec {
            position: m(self.pose_spec.position),
            look_at: m(self.pose_spec.look_at),
        };
        let rot = look_at(pose_spec.position, pose_spec.look_at)
            .unwrap_or_else(|| self.camera_to_torso.rotation.to_rotation_matrix());
        let mut c = self.clone();
        c.camera_to_torso = Isometry3::from_parts(
            Translation3::from(Vector3::from(pose_spec.position)),
            UnitQuaternion::from_rotation_matrix(&rot),
        );
        c.pose_spec = pose_spec;
        c
    }

    /// `torso <- camera` as the wire type (row-major rotation).
    pub fn pose(&self) -> Pose {
        iso_to_pose(&self.camera_to_torso)
    }

    /// Viewing ray (camera frame, z = 1) of left-image pixel (u, v).
    pub fn ray(&self, u: f64, v: f64) -> Vector3<f64> {
        let c = &self.calibration;
        Vector3::new((u - c.cx_left) / c.fx, (v - c.cy) / c.fy, 1.0)
    }

    /// Left-image pixel of a camera-frame point in front of the camera.
    pub fn project(&self, p: &Point3<f64>) -> Option<[f64; 2]> {
        let c = &self.calibration;
        (p.z > 1e-6).then(|| [c.fx * p.x / p.z + c.cx_left, c.fy * p.y / p.z + c.cy])
    }

    /// Fraction of a 32x24 grid of left-image rays that hit the top of `table`.
    pub fn table_coverage(&self, table: &robot::config::TableConfig) -> f64 {
        if !table.enabled {
            return 0.0;
        }
        let top = table.center[2] + table.half_extents[2];
        let o = self.camera_to_torso.translation.vector;
        let (s, c) = table.yaw.sin_cos();
        let (mut hit, mut n) = (0, 0);
        for j in 0..24 {
            for i in 0..32 {
                n += 1;
                let u = (i as f64 + 0.5) / 32.0 * self.width as f64 - 0.5;
                let v = (j as f64 + 0.5) / 24.0 * self.height as f64 - 0.5;
                let d = self.camera_to_torso.rotation * self.ray(u, v);
                if d.z.abs() < 1e-12 {
                    continue;
                }
                let t = (top - o.z) / d.z;
                if t <= 0.0 {
                    continue;
                }
                let p = o + t * d;
                let (dx, dy) = (p.x - table.center[0], p.y - table.center[1]);
                let (lx, ly) = (c * dx + s * dy, -s * dx + c * dy);
                if lx.abs() <= table.half_extents[0] && ly.abs() <= table.half_extents[1] {
                    hit += 1;
                }
            }
        }
        hit as f64 / n as f64
    }

    /// Errors unless at least 10 % of the image sees the table top; `path` names the camera file.
    pub fn check_sees_table(&self, table: &robot::config::TableConfig, path: &Path) -> Result<()> {
        let f = self.table_coverage(table);
        if f < 0.1 {
            return Err(invalid(
                path,
                "pose.look_at",
                format!(
                    "the camera sees no table: {:.0} % of the image shows the table top (need >= 10 %); camera at {:?} looking at {:?}, table top at z = {} m",
                    100.0 * f,
                    self.pose_spec.position,
                    self.pose_spec.look_at,
                    table.center[2] + table.half_extents[2]
                ),
            ));
        }
        Ok(())
    }
}

pub fn iso_to_pose(iso: &Isometry3<f64>) -> Pose {
    let r = iso.rotation.to_rotation_matrix();
    let m = r.matrix();
    Pose {
        rotation: std::array::from_fn(|i| m[(i / 3, i % 3)]),
        translation: iso.translation.vector.into(),
    }
}

pub fn pose_to_iso(p: &Pose) -> Isometry3<f64> {
    let m = Matrix3::from_row_slice(&p.rotation);
    Isometry3::from_parts(
        Translation3::from(Vector3::from(p.translation)),
        UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix(&m)),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn config_file() -> std::path::PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/camera.toml")
    }

    #[test]
    fn the_config_file_equals_the_built_in_camera() {
        let c = StereoCamera::load(&config_file()).unwrap();
        let d = StereoCamera::default_bumblebee();
        assert_eq!((c.width, c.height), (640, 480));
        assert!((c.calibration.fx - d.calibration.fx).abs() < 1e-3);
        assert_eq!(c.pose_spec, d.pose_spec);
        let hfov = 2.0 * (320.0 / c.calibration.fx).atan();
        assert!((hfov.to_degrees() - 66.0).abs() < 0.01);
        c.check_sees_table(&robot::RobotConfig::default_herb().table, &config_file())
            .unwrap();
    }

    #[test]
    fn look_at_axes_follow_the_convention() {
        // Looking along torso +x: image right is torso -y, image down is torso -z.
        let r = look_at([0.0; 3], [1.0, 0.0, 0.0]).unwrap();
        assert!((r * Vector3::x() - Vector3::new(0.0, -1.0, 0.0)).norm() < 1e-12);
        assert!((r * Vector3::y() - Vector3::new(0.0, 0.0, -1.0)).norm() < 1e-12);
        let c = StereoCamera::default_bumblebee();
        let target = c.camera_to_torso.inverse() * Point3::from(c.pose_spec.look_at);
        let px = c.project(&target).unwrap();
        assert!(
            (px[0] - 319.5).abs() < 1e-6 && (px[1] - 239.5).abs() < 1e-6,
            "{px:?}"
        );
        let back = pose_to_iso(&c.pose());
        assert!((back.translation.vector - c.camera_to_torso.translation.vector).norm() < 1e-12);
        assert!(back.rotation.angle_to(&c.camera_to_torso.rotation) < 1e-9);
    }

    #[test]
    fn a_camera_that_sees_no_table_is_an_error() {
        let text = std::fs::read_to_string(config_file()).unwrap().replace(
            "look_at = [0.85, -0.45, 0.55]",
            "look_at = [-1.0, -0.45, 2.0]",
        );
        let c = StereoCamera::from_toml_str(&text, Path::new("config/camera.toml")).unwrap();
        let e = c
            .check_sees_table(
                &robot::RobotConfig::default_herb().table,
                Path::new("config/camera.toml"),
            )
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("config/camera.toml")
                && e.contains("pose.look_at")
                && e.contains("sees no table"),
            "{e}"
        );
    }

    #[test]
    fn bad_camera_values_name_the_field() {
        let text = std::fs::read_to_string(config_file()).unwrap();
        let e = StereoCamera::from_toml_str(
            &text.replace("baseline_m = 0.12", "baseline_m = -0.12"),
            Path::new("c.toml"),
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("baseline_m"), "{e}");
        let e = StereoCamera::from_toml_str(
            &text.replace("width = 640", "width = 640\nzoom = 2"),
            Path::new("c.toml"),
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("zoom"), "{e}");
    }
}

/// serde for [`Pose`] fields (`#[serde(with = "crate::camera::pose_serde")]`): `{ rotation:
/// [9 row-major], translation: [3] }`.
pub mod pose_serde {
    use serde::{Deserialize, Deserializer, Serialize, Serializer};
    use shared_types::Pose;

    #[derive(Serialize, Deserialize)]
    #[serde(deny_unknown_fields)]
    struct P {
        rotation: [f64; 9],
        translation: [f64; 3],
    }

    pub fn serialize<S: Serializer>(p: &Pose, s: S) -> Result<S::Ok, S::Error> {
        P {
            rotation: p.rotation,
            translation: p.translation,
        }
        .serialize(s)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Pose, D::Error> {
        let p = P::deserialize(d)?;
        Ok(Pose {
            rotation: p.rotation,
            translation: p.translation,
        })
    }
}
