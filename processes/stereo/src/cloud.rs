//! Disparity → organised point cloud (one point per pixel, row-major, NaN = no point).
//!
//! Camera frame: left optical centre, x right, y down, z forward, metres.
//! `Z = fx·B / (d + doffs)`, `X = (x − cx)·Z / fx`, `Y = (y − cy)·Z / fy`.

use thiserror::Error;

/// Errors of cloud construction and transforms.
#[derive(Debug, Error)]
pub enum CloudError {
    #[error("disparity has {got} values, expected {expected} for {width}x{height}")]
    DisparitySize {
        got: usize,
        expected: usize,
        width: usize,
        height: usize,
    },
    #[error("output cloud has {got} points, expected {expected}")]
    OutputSize { got: usize, expected: usize },
    #[error("invalid intrinsics: {0}")]
    Intrinsics(&'static str),
    #[error("not a rigid transform: {0}")]
    NotRigid(String),
}

/// What a rectified pair needs to turn disparities into depth.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct StereoIntrinsics {
    /// Focal lengths (pixels).
    pub fx: f64,
    pub fy: f64,
    /// Principal point of the left camera (pixels).
    pub cx: f64,
    pub cy: f64,
    /// Baseline (metres).
    pub baseline_m: f64,
    /// Disparity offset `cx_right − cx_left` (pixels); 0 for a pair rectified to one principal point.
    pub doffs: f64,
}

impl StereoIntrinsics {
    fn validate(&self) -> Result<(), CloudError> {
        let all = [
            self.fx,
            self.fy,
            self.cx,
            self.cy,
            self.baseline_m,
            self.doffs,
        ];
        if all.iter().any(|v| !v.is_finite()) {
            return Err(CloudError::Intrinsics("values must be finite"));
        }
        if self.fx <= 0.0 || self.fy <= 0.0 {
            return Err(CloudError::Intrinsics("focal lengths must be > 0"));
        }
        if self.baseline_m <= 0.0 {
            return Err(CloudError::Intrinsics("baseline must be > 0 m"));
        }
        Ok(())
    }

    /// Depth (m) of a disparity (px); NaN when invalid or at / behind infinity.
    #[inline]
    pub fn depth(&self, disparity: f32) -> f64 {
        let den = disparity as f64 + self.doffs;
        if disparity.is_finite() && den > 0.0 {
            self.fx * self.baseline_m / den
        } else {
            f64::NAN
        }
    }
}

/// A rigid transform `p' = R p + t` (f64), e.g. camera → torso.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RigidTransform {
    pub rotation: [[f64; 3]; 3],
    pub translation: [f64; 3],
}

impl RigidTransform {
    /// The identity.
    pub const IDENTITY: RigidTransform = RigidTransform {
        rotation: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
        translation: [0.0; 3],
    };

    /// From `(R, t)`; checks that `R` is a rotation (orthonormal, det +1, tolerance 1e-6).
    pub fn new(rotation: [[f64; 3]; 3], translation: [f64; 3]) -> Result<Self, CloudError> {
        let r = rotation;
        if r.iter()
            .flatten()
            .chain(&translation)
            .any(|v| !v.is_finite())
        {
            return Err(CloudError::NotRigid("non-finite entries".into()));
        }
        for i in 0..3 {
            for j in 0..3 {
                let dot: f64 = (0..3).map(|k| r[k][i] * r[k][j]).sum();
                let want = if i == j { 1.0 } else { 0.0 };
                if (dot - want).abs() > 1e-6 {
                    return Err(CloudError::NotRigid(format!(
                        "RᵀR[{i}][{j}] = {dot}, expected {want}"
                    )));
                }
            }
        }
        let det = r[0][0] * (r[1][1] * r[2][2] - r[1][2] * r[2][1])
            - r[0][1] * (r[1][0] * r[2][2] - r[1][2] * r[2][0])
            + r[0][2] * (r[1][0] * r[2][1] - r[1][1] * r[2][0]);
        if (det - 1.0).abs() > 1e-6 {
            return Err(CloudError::NotRigid(format!("det R = {det}, expected 1")));
        }
        Ok(Self {
            rotation,
            translation,
        })
    }

    /// From a row-major 3x4 matrix `[R | t]`.
    pub fn from_matrix3x4(m: &[[f64; 4]; 3]) -> Result<Self, CloudError> {
        let r = [
            [m[0][0], m[0][1], m[0][2]],
            [m[1][0], m[1][1], m[1][2]],
            [m[2][0], m[2][1], m[2][2]],
        ];
        Self::new(r, [m[0][3], m[1][3], m[2][3]])
    }

    /// From a row-major homogeneous 4x4 matrix (last row must be `0 0 0 1`).
    pub fn from_matrix4(m: &[[f64; 4]; 4]) -> Result<Self, CloudError> {
        if m[3] != [0.0, 0.0, 0.0, 1.0] {
            return Err(CloudError::NotRigid(format!(
                "last row is {:?}, expected [0, 0, 0, 1]",
                m[3]
            )));
        }
        Self::from_matrix3x4(&[m[0], m[1], m[2]])
    }

    /// Apply to a point.
    #[inline]
    pub fn apply(&self, p: [f64; 3]) -> [f64; 3] {
        let r = &self.rotation;
        let t = &self.translation;
        [
            r[0][0] * p[0] + r[0][1] * p[1] + r[0][2] * p[2] + t[0],
            r[1][0] * p[0] + r[1][1] * p[1] + r[1][2] * p[2] + t[1],
            r[2][0] * p[0] + r[2][1] * p[1] + r[2][2] * p[2] + t[2],
        ]
    }
}

const NAN3: [f32; 3] = [f32::NAN; 3];

/// Organised cloud in the camera frame from a left disparity map. Returns the number of
/// valid points; invalid pixels (NaN disparity, `d + doffs <= 0`) become `[NaN; 3]`.
pub fn disparity_to_cloud(
    disp: &[f32],
    width: usize,
    height: usize,
    k: &StereoIntrinsics,
    out: &mut [[f32; 3]],
) -> Result<usize, CloudError> {
    disparity_to_cloud_in(disp, width, height, k, &RigidTransform::IDENTITY, out)
}

/// Organised cloud in another frame: each camera-frame point `p` becomes `T p`
/// (e.g. `T` = camera → torso). Returns the number of valid points.
pub fn disparity_to_cloud_in(
    disp: &[f32],
    width: usize,
    height: usize,
    k: &StereoIntrinsics,
    camera_to_frame: &RigidTransform,
    out: &mut [[f32; 3]],
) -> Result<usize, CloudError> {
    k.validate()?;
    let n = width * height;
    if disp.len() != n {
        return Err(CloudError::DisparitySize {
            got: disp.len(),
            expected: n,
            width,
            height,
        });
    }
    if out.len() != n {
        return Err(CloudError::OutputSize {
            got: out.len(),
            expected: n,
        });
    }
    let mut valid = 0;
    for y in 0..height {
        let yn = (y as f64 - k.cy) / k.fy;
        for x in 0..width {
            let i = y * width + x;
            let z = k.depth(disp[i]);
            out[i] = if z.is_finite() {
                valid += 1;
                let p = [(x as f64 - k.cx) / k.fx * z, yn * z, z];
                let q = camera_to_frame.apply(p);
                [q[0] as f32, q[1] as f32, q[2] as f32]
            } else {
                NAN3
            };
        }
    }
    Ok(valid)
}

/// Transform an organised cloud point by point (`dst = T src`); NaN points stay NaN.
pub fn transform_cloud(
    src: &[[f32; 3]],
    t: &RigidTransform,
    dst: &mut [[f32; 3]],
) -> Result<(), CloudError> {
    if src.len() != dst.len() {
        return Err(CloudError::OutputSize {
            got: dst.len(),
            expected: src.len(),
        });
    }
    for (d, s) in dst.iter_mut().zip(src) {
        *d = if s.iter().all(|v| v.is_finite()) {
            let q = t.apply([s[0] as f64, s[1] as f64, s[2] as f64]);
            [q[0] as f32, q[1] as f32, q[2] as f32]
        } else {
            NAN3
        };
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn k() -> StereoIntrinsics {
        // Middlebury 2014 Teddy (quarter resolution)
        StereoIntrinsics {
            fx: 1500.0,
            fy: 1500.0,
            cx: 199.0,
            cy: 187.0,
            baseline_m: 0.080,
            doffs: 52.0,
        }
    }

    #[test]
    fn cloud_follows_middlebury_formula() {
        let (w, h) = (4, 3);
        let mut d = vec![48.0f32; w * h];
        d[5] = f32::NAN;
        d[6] = -60.0; // d + doffs < 0
        let mut out = vec![[0f32; 3]; w * h];
        let n = disparity_to_cloud(&d, w, h, &k(), &mut out).unwrap();
        assert_eq!(n, w * h - 2);
        let z = 1500.0 * 0.080 / 100.0; // 1.2 m
        let p = out[2 * w + 3];
        assert!((p[2] as f64 - z).abs() < 1e-6);
        assert!((p[0] as f64 - (3.0 - 199.0) * z / 1500.0).abs() < 1e-6);
        assert!((p[1] as f64 - (2.0 - 187.0) * z / 1500.0).abs() < 1e-6);
        assert!(out[5].iter().all(|v| v.is_nan()) && out[6].iter().all(|v| v.is_nan()));
        assert!(matches!(
            disparity_to_cloud(&d[1..], w, h, &k(), &mut out),
            Err(CloudError::DisparitySize { .. })
        ));
    }

    #[test]
    fn torso_frame_applies_rigid_transform() {
        // torso: x forward (= camera z), y left (= -camera x), z up (= -camera y), camera 1.5 m up
        let m = [
            [0.0, 0.0, 1.0, 0.1],
            [-1.0, 0.0, 0.0, 0.0],
            [0.0, -1.0, 0.0, 1.5],
            [0.0, 0.0, 0.0, 1.0],
        ];
        let t = RigidTransform::from_matrix4(&m).unwrap();
        let (w, h) = (3, 2);
        let d = vec![48.0f32, f32::NAN, 20.0, 30.0, 40.0, 50.0];
        let mut cam = vec![[0f32; 3]; w * h];
        let mut torso = vec![[0f32; 3]; w * h];
        disparity_to_cloud(&d, w, h, &k(), &mut cam).unwrap();
        disparity_to_cloud_in(&d, w, h, &k(), &t, &mut torso).unwrap();
        for (c, q) in cam.iter().zip(&torso) {
            if c[0].is_nan() {
                assert!(q[0].is_nan());
                continue;
            }
            assert!((q[0] - (c[2] + 0.1)).abs() < 1e-5);
            assert!((q[1] + c[0]).abs() < 1e-5);
            assert!((q[2] - (1.5 - c[1])).abs() < 1e-5);
        }
        let mut again = vec![[0f32; 3]; w * h];
        transform_cloud(&cam, &t, &mut again).unwrap();
        assert!(
            again
                .iter()
                .zip(&torso)
                .all(|(a, b)| a[0].is_nan() && b[0].is_nan() || (a[0] - b[0]).abs() < 1e-5)
        );
        let mut shear = m;
        shear[0][1] = 0.5;
        assert!(RigidTransform::from_matrix4(&shear).is_err());
        let mut proj = m;
        proj[3][2] = 1.0;
        assert!(RigidTransform::from_matrix4(&proj).is_err());
    }
}
