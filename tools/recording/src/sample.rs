//! The bundled sample recording: a small procedural scene (a textured can on a textured table,
//! seen by a 640x480 stereo camera on the torso) ray-cast for both eyes, so a fresh checkout has
//! real stereo frames to replay without any downloaded data. Deterministic.

use crate::Result;
use crate::mcap_write::{Compression, RecordingWriter};
use crate::pair::StereoPair;
use shared_types::{ImageEncoding, Pose, StereoCalibration};
use std::path::Path;

/// What the sample contains.
#[derive(Debug, Clone, Copy)]
pub struct SampleSpec {
    pub width: u32,
    pub height: u32,
    pub frames: u32,
    pub fps: f64,
}

impl Default for SampleSpec {
    fn default() -> Self {
        SampleSpec {
            width: 640,
            height: 480,
            frames: 30,
            fps: 15.0,
        }
    }
}

/// Camera pitch below the horizontal, radians.
const PITCH: f64 = 0.6;
const CAMERA_POS: [f64; 3] = [0.10, -0.05, 1.35];
const TABLE_Z: f64 = 0.75;
const CAN_RADIUS: f64 = 0.051;
const CAN_HEIGHT: f64 = 0.14;

/// The camera of the sample: ~66° horizontal field of view, 0.12 m baseline.
pub fn calibration(width: u32, height: u32) -> StereoCalibration {
    let fx = width as f64 / 2.0 / (33f64.to_radians()).tan();
    let cx = (width as f64 - 1.0) / 2.0;
    StereoCalibration {
        fx,
        fy: fx,
        cx_left: cx,
        cx_right: cx,
        cy: (height as f64 - 1.0) / 2.0,
        baseline_m: 0.12,
    }
}

/// `torso <- camera` of the sample camera (x right, y down, z forward; torso x forward, z up).
pub fn camera_to_torso() -> Pose {
    let (s, c) = PITCH.sin_cos();
    Pose {
        rotation: [0.0, -s, c, -1.0, 0.0, 0.0, 0.0, -c, -s],
        translation: CAMERA_POS,
    }
}

fn hash(x: i64, y: i64, z: i64) -> f64 {
    let mut h = (x.wrapping_mul(0x9E37_79B9_7F4A_7C15u64 as i64))
        ^ (y.wrapping_mul(0xC2B2_AE3D_27D4_EB4F_u64 as i64))
        ^ (z.wrapping_mul(0x1656_67B1_9E37_79F9));
    h ^= h >> 29;
    h = h.wrapping_mul(0xBF58_476D_1CE4_E5B9_u64 as i64);
    h ^= h >> 32;
    (h as u64 >> 11) as f64 / (1u64 << 53) as f64
}

/// Smooth value noise in [0, 1] at a world point, cell size `scale` metres.
fn noise(p: [f64; 3], scale: f64) -> f64 {
    let q = [p[0] / scale, p[1] / scale, p[2] / scale];
    let i = q.map(|v| v.floor());
    let f = [q[0] - i[0], q[1] - i[1], q[2] - i[2]].map(|t| t * t * (3.0 - 2.0 * t));
    let (x, y, z) = (i[0] as i64, i[1] as i64, i[2] as i64);
    let mut acc = 0.0;
    for dz in 0..2 {
        for dy in 0..2 {
            for dx in 0..2 {
                let w = (if dx == 1 { f[0] } else { 1.0 - f[0] })
                    * (if dy == 1 { f[1] } else { 1.0 - f[1] })
                    * (if dz == 1 { f[2] } else { 1.0 - f[2] });
                acc += w * hash(x + dx, y + dy, z + dz);
            }
        }
    }
    acc
}

/// Nearest hit of a ray with the table plane and the can; returns (distance, point, normal, is_can).
fn trace(o: [f64; 3], d: [f64; 3], can: [f64; 2]) -> Option<(f64, [f64; 3], [f64; 3], bool)> {
    let mut best: Option<(f64, [f64; 3], [f64; 3], bool)> = None;
    let mut consider = |t: f64, n: [f64; 3], is_can: bool| {
        if t > 1e-6 && best.is_none_or(|b| t < b.0) {
            best = Some((
                t,
                [o[0] + t * d[0], o[1] + t * d[1], o[2] + t * d[2]],
                n,
                is_can,
            ));
        }
    };
    // Table top z = TABLE_Z, a 1.2 m x 1.6 m slab in front of the torso.
    if d[2].abs() > 1e-12 {
        let t = (TABLE_Z - o[2]) / d[2];
        let p = [o[0] + t * d[0], o[1] + t * d[1]];
        if (0.2..1.4).contains(&p[0]) && (-0.8..0.8).contains(&p[1]) {
            consider(t, [0.0, 0.0, 1.0], false);
        }
    }
    // Can side: (x - cx)^2 + (y - cy)^2 = r^2, TABLE_Z <= z <= TABLE_Z + h.
    let (ox, oy) = (o[0] - can[0], o[1] - can[1]);
    let a = d[0] * d[0] + d[1] * d[1];
    let b = 2.0 * (ox * d[0] + oy * d[1]);
    let c = ox * ox + oy * oy - CAN_RADIUS * CAN_RADIUS;
    let disc = b * b - 4.0 * a * c;
    if a > 1e-12 && disc >= 0.0 {
        let t = (-b - disc.sqrt()) / (2.0 * a);
        let z = o[2] + t * d[2];
        if (TABLE_Z..TABLE_Z + CAN_HEIGHT).contains(&z) {
            let px = ox + t * d[0];
            let py = oy + t * d[1];
            consider(t, [px / CAN_RADIUS, py / CAN_RADIUS, 0.0], true);
        }
    }
    // Can lid.
    if d[2].abs() > 1e-12 {
        let t = (TABLE_Z + CAN_HEIGHT - o[2]) / d[2];
        let (px, py) = (ox + t * d[0], oy + t * d[1]);
        if px * px + py * py <= CAN_RADIUS * CAN_RADIUS {
            consider(t, [0.0, 0.0, 1.0], true);
        }
    }
    best
}

/// Renders one eye. `eye_offset` is the eye's x offset in the camera frame (0 left, baseline right).
fn render_eye(
    spec: &SampleSpec,
    calib: &StereoCalibration,
    eye_offset: f64,
    can: [f64; 2],
    out: &mut Vec<u8>,
) {
    let pose = camera_to_torso();
    let r = pose.rotation;
    let o = pose.apply([eye_offset, 0.0, 0.0]);
    let cx = if eye_offset == 0.0 {
        calib.cx_left
    } else {
        calib.cx_right
    };
    let light = {
        let l: [f64; 3] = [0.3, 0.4, 1.0];
        let n = (l[0] * l[0] + l[1] * l[1] + l[2] * l[2]).sqrt();
        [l[0] / n, l[1] / n, l[2] / n]
    };
    out.clear();
    out.reserve(spec.width as usize * spec.height as usize * 3);
    for v in 0..spec.height {
        for u in 0..spec.width {
            let dc = [
                (u as f64 - cx) / calib.fx,
                (v as f64 - calib.cy) / calib.fy,
                1.0,
            ];
            let d = [
                r[0] * dc[0] + r[1] * dc[1] + r[2] * dc[2],
                r[3] * dc[0] + r[4] * dc[1] + r[5] * dc[2],
                r[6] * dc[0] + r[7] * dc[1] + r[8] * dc[2],
            ];
            let rgb = match trace(o, d, can) {
                Some((_, p, n, is_can)) => {
                    let shade = 0.35
                        + 0.65 * (n[0] * light[0] + n[1] * light[1] + n[2] * light[2]).max(0.0);
                    let tex =
                        0.55 * noise(p, 0.004) + 0.30 * noise(p, 0.012) + 0.15 * noise(p, 0.05);
                    let base = if is_can {
                        [0.85, 0.25, 0.15]
                    } else {
                        [0.55, 0.45, 0.35]
                    };
                    base.map(|b| (255.0 * (shade * (0.35 + 0.9 * tex) * b).clamp(0.0, 1.0)) as u8)
                }
                None => {
                    let t = 0.5 * noise([d[0] * 3.0, d[1] * 3.0, d[2] * 3.0], 0.02);
                    [
                        (60.0 + 80.0 * t) as u8,
                        (70.0 + 80.0 * t) as u8,
                        (90.0 + 80.0 * t) as u8,
                    ]
                }
            };
            out.extend_from_slice(&rgb);
        }
    }
}

/// Renders frame `i` of the sample into `pair`: the can slides slowly across the table.
pub fn render(spec: &SampleSpec, i: u32, pair: &mut StereoPair) {
    let calib = calibration(spec.width, spec.height);
    let phase = i as f64 / spec.frames.max(1) as f64;
    let can = [
        0.62 + 0.05 * (phase * std::f64::consts::TAU).sin(),
        -0.18 + 0.12 * phase,
    ];
    render_eye(spec, &calib, 0.0, can, &mut pair.left);
    render_eye(spec, &calib, calib.baseline_m, can, &mut pair.right);
    pair.index = i as u64;
    pair.time_ns = (i as f64 * 1e9 / spec.fps) as u64;
    pair.width = spec.width;
    pair.height = spec.height;
    pair.encoding = ImageEncoding::Rgb8;
    pair.calibration = calib;
    pair.camera_to_torso = Some(camera_to_torso());
}

/// Writes the sample recording to `path`, calling `progress` after each frame.
pub fn write(path: &Path, spec: &SampleSpec, mut progress: impl FnMut(u32)) -> Result<()> {
    let mut w = RecordingWriter::create(path, Compression::Lz4)?;
    let mut pair = StereoPair::default();
    for i in 0..spec.frames {
        render(spec, i, &mut pair);
        w.write_stereo(
            "stereo_frame",
            i,
            pair.time_ns,
            pair.width,
            pair.height,
            pair.encoding,
            &pair.left,
            &pair.right,
            &pair.calibration,
            &camera_to_torso(),
        )?;
        progress(i + 1);
    }
    w.finish()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_can_shifts_between_the_eyes() {
        // Both eyes see the can; the right eye sees it further left (positive disparity).
        let spec = SampleSpec {
            width: 160,
            height: 120,
            frames: 1,
            fps: 10.0,
        };
        let mut p = StereoPair::default();
        render(&spec, 0, &mut p);
        assert!(p.check().is_ok());
        let red_cols = |img: &[u8]| -> Vec<usize> {
            (0..spec.width as usize)
                .filter(|&u| {
                    (0..spec.height as usize).any(|v| {
                        let i = (v * spec.width as usize + u) * 3;
                        img[i] as u32 > 2 * img[i + 1] as u32 + 20
                    })
                })
                .collect()
        };
        let (l, r) = (red_cols(&p.left), red_cols(&p.right));
        assert!(!l.is_empty() && !r.is_empty(), "the can is in view");
        assert!(
            r[0] < l[0],
            "right-eye image of the can is shifted left: {} vs {}",
            r[0],
            l[0]
        );
        // Deterministic.
        let mut q = StereoPair::default();
        render(&spec, 0, &mut q);
        assert_eq!(p.checksum(), q.checksum());
    }
}
