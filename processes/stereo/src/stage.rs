//! The stereo stage as a pure function of a frame: a StereoFrame's meta and bytes in, an
//! organised point cloud out (camera or torso frame), reusing its buffers across frames.

use crate::cloud::{RigidTransform, StereoIntrinsics, disparity_to_cloud_in};
use crate::matcher::{SgmMatcher, SgmParams};
use anyhow::{Context as _, Result};
use serde::Deserialize;
use shared_types::StereoFrameMeta;

/// Frame of the published points.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CloudFrame {
    Camera,
    #[default]
    Torso,
}

/// `[process.settings]` of the stereo process.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StereoSettings {
    /// Disparities searched: `min_disparity .. min_disparity + num_disparities` (pixels).
    #[serde(default = "default_disparities")]
    pub num_disparities: usize,
    /// Smallest disparity searched: points farther than `fx · baseline / min_disparity` are
    /// not matched, and the matcher's work shrinks with the range (0 = search from infinity).
    #[serde(default)]
    pub min_disparity: usize,
    #[serde(default)]
    pub frame: CloudFrame,
    /// Worker threads of the matcher.
    #[serde(default = "default_threads")]
    pub threads: usize,
    #[serde(default)]
    pub sgm: SgmParams,
}

fn default_disparities() -> usize {
    64
}
fn default_threads() -> usize {
    2
}

impl Default for StereoSettings {
    fn default() -> Self {
        StereoSettings {
            num_disparities: 64,
            min_disparity: 0,
            frame: CloudFrame::Torso,
            threads: 2,
            sgm: SgmParams::default(),
        }
    }
}

pub struct StereoStage {
    settings: StereoSettings,
    matcher: Option<SgmMatcher>,
    disparity: Vec<f32>,
    /// With `min_disparity` > 0: the pair cropped so the matcher searches from 0, and its
    /// disparities before the shift back
    shifted: Shifted,
    pool: rayon::ThreadPool,
}

#[derive(Default)]
struct Shifted {
    left: Vec<u8>,
    right: Vec<u8>,
    disparity: Vec<f32>,
}

impl Shifted {
    /// Left columns `dmin..w` and right columns `0..w − dmin` of a `w`-wide image with `c`
    /// bytes per pixel: left pixel x then matches right x − d − dmin at cropped disparity d.
    fn crop(&mut self, left: &[u8], right: &[u8], w: usize, c: usize, dmin: usize) {
        let wc = w - dmin;
        self.left.clear();
        self.right.clear();
        for (l, r) in left.chunks_exact(w * c).zip(right.chunks_exact(w * c)) {
            self.left.extend_from_slice(&l[dmin * c..]);
            self.right.extend_from_slice(&r[..wc * c]);
        }
    }

    /// The cropped disparities as full-width ones: shifted by `dmin`, NaN in the first `dmin`
    /// columns (no match can be that far left).
    fn expand(&self, w: usize, dmin: usize, out: &mut [f32]) {
        let wc = w - dmin;
        for (o, d) in out.chunks_exact_mut(w).zip(self.disparity.chunks_exact(wc)) {
            o[..dmin].fill(f32::NAN);
            for (o, d) in o[dmin..].iter_mut().zip(d) {
                *o = d + dmin as f32;
            }
        }
    }
}

impl StereoStage {
    pub fn new(settings: StereoSettings) -> Result<Self> {
        settings.sgm.validate().context("settings.sgm")?;
        anyhow::ensure!(
            settings.threads >= 1,
            "settings.threads: expected at least 1, got {}",
            settings.threads
        );
        anyhow::ensure!(
            (1..=crate::matcher::MAX_DISPARITIES).contains(&settings.num_disparities),
            "settings.num_disparities: expected 1..={}, got {}",
            crate::matcher::MAX_DISPARITIES,
            settings.num_disparities
        );
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(settings.threads)
            .build()
            .context("stereo thread pool")?;
        Ok(StereoStage {
            settings,
            matcher: None,
            disparity: Vec::new(),
            shifted: Shifted::default(),
            pool,
        })
    }

    pub fn frame(&self) -> CloudFrame {
        self.settings.frame
    }

    /// The last disparity map (pixels, NaN = invalid).
    pub fn disparity(&self) -> &[f32] {
        &self.disparity
    }

    /// Matches the pair in `data` (left image, then right) and writes one point per left pixel
    /// into `out` (NaN where there is no depth). Returns the number of valid points.
    pub fn run(
        &mut self,
        meta: &StereoFrameMeta,
        data: &[u8],
        out: &mut [[f32; 3]],
    ) -> Result<usize> {
        let enc = meta
            .encoding()
            .with_context(|| format!("unknown image encoding {}", meta.encoding))?;
        let (w, h) = (meta.width as usize, meta.height as usize);
        anyhow::ensure!(w > 0 && h > 0, "empty frame {w}x{h}");
        anyhow::ensure!(
            data.len() == meta.payload_len(),
            "frame of {w}x{h} {} carries {} bytes, expected {}",
            enc.ros_name(),
            data.len(),
            meta.payload_len()
        );
        anyhow::ensure!(
            out.len() == w * h,
            "cloud has {} points, expected {}",
            out.len(),
            w * h
        );
        meta.calibration.validate().map_err(anyhow::Error::msg)?;
        anyhow::ensure!(
            meta.camera_to_torso.is_finite(),
            "camera_to_torso has a non-finite value"
        );
        let dmin = self.settings.min_disparity;
        anyhow::ensure!(
            dmin + self.settings.num_disparities < w,
            "disparities {dmin}..{} do not fit a {w}-pixel-wide image",
            dmin + self.settings.num_disparities
        );
        let wc = w - dmin;
        if self
            .matcher
            .as_ref()
            .is_none_or(|m| m.width() != wc || m.height() != h)
        {
            self.matcher = Some(SgmMatcher::new(
                wc,
                h,
                self.settings.num_disparities,
                self.settings.sgm.clone(),
            )?);
            self.disparity = vec![f32::NAN; w * h];
            self.shifted.disparity = vec![f32::NAN; wc * h];
        }
        let matcher = self.matcher.as_mut().expect("set above");
        let n = meta.image_len();
        let (left, right) = data.split_at(n);
        if dmin == 0 {
            let disparity = &mut self.disparity;
            self.pool
                .install(|| matcher.compute(left, right, disparity))?;
        } else {
            let shifted = &mut self.shifted;
            shifted.crop(left, right, w, enc.channels(), dmin);
            let (l, r, d) = (&shifted.left, &shifted.right, &mut shifted.disparity);
            self.pool.install(|| matcher.compute(l, r, d))?;
            shifted.expand(w, dmin, &mut self.disparity);
        }
        let c = &meta.calibration;
        let k = StereoIntrinsics {
            fx: c.fx,
            fy: c.fy,
            cx: c.cx_left,
            cy: c.cy,
            baseline_m: c.baseline_m,
            doffs: c.doffs(),
        };
        let t = match self.settings.frame {
            CloudFrame::Camera => RigidTransform::IDENTITY,
            CloudFrame::Torso => {
                let r = &meta.camera_to_torso.rotation;
                RigidTransform::new(
                    [[r[0], r[1], r[2]], [r[3], r[4], r[5]], [r[6], r[7], r[8]]],
                    meta.camera_to_torso.translation,
                )?
            }
        };
        Ok(disparity_to_cloud_in(&self.disparity, w, h, &k, &t, out)?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use shared_types::{ImageEncoding, StereoCalibration};

    fn meta(w: usize, h: usize, encoding: ImageEncoding) -> StereoFrameMeta {
        StereoFrameMeta {
            width: w as u32,
            height: h as u32,
            encoding: encoding as u32,
            calibration: StereoCalibration {
                fx: 500.0,
                fy: 500.0,
                cx_left: w as f64 / 2.0,
                cx_right: w as f64 / 2.0,
                cy: h as f64 / 2.0,
                baseline_m: 0.12,
            },
            camera_to_torso: shared_types::Pose::IDENTITY,
            ..Default::default()
        }
    }

    /// Disparities of `pair` with the stage searching `dmin..dmin + n`.
    fn stage_disparity(pair: &crate::synth::SynthPair, dmin: usize, n: usize) -> Vec<f32> {
        let (w, h) = (pair.width, pair.height);
        let mut stage = StereoStage::new(StereoSettings {
            num_disparities: n,
            min_disparity: dmin,
            frame: CloudFrame::Camera,
            threads: 1,
            ..Default::default()
        })
        .unwrap();
        let data = [pair.left.as_slice(), pair.right.as_slice()].concat();
        let mut cloud = vec![[0f32; 3]; w * h];
        stage
            .run(&meta(w, h, ImageEncoding::Mono8), &data, &mut cloud)
            .unwrap();
        // the cloud agrees with the disparity: z = fx · b / d
        let (x, y) = (w / 2, h / 2);
        let d = stage.disparity()[y * w + x];
        assert!((cloud[y * w + x][2] - 60.0 / d).abs() < 1e-3, "{d}");
        stage.disparity().to_vec()
    }

    #[test]
    fn a_shifted_search_range_finds_the_same_disparities() {
        // background at 40 px, a square at 52 px: both inside 32..64
        let (w, h) = (240, 160);
        let pair = crate::synth::random_dot_pair(w, h, 40, 52, (80, 160, 50, 110), 7);
        let full = stage_disparity(&pair, 0, 64);
        let shifted = stage_disparity(&pair, 32, 32);
        let mut compared = 0;
        for y in 0..h {
            for x in 0..w {
                let (a, b) = (full[y * w + x], shifted[y * w + x]);
                if x < 32 {
                    assert!(b.is_nan(), "column {x} cannot match below disparity 32");
                } else if a.is_finite() && b.is_finite() && x >= 64 {
                    compared += 1;
                    assert!((a - b).abs() <= 1.0, "({x}, {y}): {a} vs {b}");
                }
            }
        }
        assert!(
            compared > (w - 64) * h * 8 / 10,
            "{compared} pixels compared"
        );
        // and the matches are right: the square's centre is at 52 px
        let c = shifted[80 * w + 120];
        assert!((c - 52.0).abs() < 0.5, "{c}");
    }

    #[test]
    fn a_range_wider_than_the_image_is_an_error() {
        let pair = crate::synth::random_dot_pair(64, 32, 10, 20, (20, 40, 10, 20), 1);
        let mut stage = StereoStage::new(StereoSettings {
            num_disparities: 32,
            min_disparity: 40,
            threads: 1,
            ..Default::default()
        })
        .unwrap();
        let data = [pair.left.as_slice(), pair.right.as_slice()].concat();
        let mut cloud = vec![[0f32; 3]; 64 * 32];
        let err = stage
            .run(&meta(64, 32, ImageEncoding::Mono8), &data, &mut cloud)
            .unwrap_err();
        assert!(err.to_string().contains("40..72"), "{err}");
    }
}
