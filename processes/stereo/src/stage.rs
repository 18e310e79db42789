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
    #[serde(default = "default_disparities")]
    pub num_disparities: usize,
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
    pool: rayon::ThreadPool,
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
        anyhow::ensure!(
            self.settings.num_disparities < w,
            "{} disparities do not fit a {w}-pixel-wide image",
            self.settings.num_disparities
        );
        if self
            .matcher
            .as_ref()
            .is_none_or(|m| m.width() != w || m.height() != h)
        {
            self.matcher = Some(SgmMatcher::new(
                w,
                h,
                self.settings.num_disparities,
                self.settings.sgm.clone(),
            )?);
            self.disparity = vec![f32::NAN; w * h];
        }
        let matcher = self.matcher.as_mut().expect("set above");
        let n = meta.image_len();
        let (left, right) = data.split_at(n);
        let disparity = &mut self.disparity;
        self.pool
            .install(|| matcher.compute(left, right, disparity))?;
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
