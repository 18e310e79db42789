//! Evaluation scenes: load a Middlebury scene directory in any of the supported layouts, with
//! its left ground truth and the mask of the pixels that are scored.
//!
//! Layouts:
//! * 2014 (MiddEval3): `im0.png`, `im1.png`, `calib.txt`, `disp0GT.pfm` (inf = unknown),
//!   `mask0nocc.png` (255 = non-occluded; without it every known pixel is scored).
//! * 2001 Tsukuba: `imL.png`, `imR.png`, `truedisp.pgm` (disparity × 16, 0 = unknown),
//!   `nonocc.png` (non-zero = scored).
//! * 2001 Venus-style: `imL.png`, `imR.png`, `disp2.pgm` (× 8) and `disp6.pgm` (right view).
//! * 2003: `imL.png`, `imR.png`, `disp2.png` (× 4, 0 = unknown) and `disp6.png` (right view).
//!
//! The last two ship no occlusion mask; a left pixel is non-occluded when the right ground truth
//! at `x − d` agrees with `d` within 1 pixel.

use super::imgio::{self, Image8, ImageError};
use recording::middlebury::{Calib, CalibError, PfmError, pfm};
use serde::Serialize;
use std::path::{Path, PathBuf};
use thiserror::Error;

/// Errors of scene loading and scoring.
#[derive(Debug, Error)]
pub enum EvalError {
    #[error(
        "{0}: no known scene layout (expected im0.png+disp0GT.pfm, or imL.png/imR.png with truedisp.pgm, disp2.pgm or disp2.png)"
    )]
    UnknownLayout(String),
    #[error(transparent)]
    Image(#[from] ImageError),
    #[error(transparent)]
    Pfm(#[from] PfmError),
    #[error(transparent)]
    Calib(#[from] CalibError),
    #[error("{scene}: {what} is {got_w}x{got_h}, expected {width}x{height}")]
    Size {
        scene: String,
        what: &'static str,
        got_w: usize,
        got_h: usize,
        width: usize,
        height: usize,
    },
    #[error(
        "left image is {left_width}x{left_height} but right image is {right_width}x{right_height}; a rectified pair must have the same size"
    )]
    PairSize {
        left_width: usize,
        left_height: usize,
        right_width: usize,
        right_height: usize,
    },
    #[error("score: disparity has {got} values, ground truth {expected}")]
    ScoreSize { got: usize, expected: usize },
    /// The matcher refused the scene (size, disparity range or parameters).
    #[error("scene {scene}")]
    Matcher {
        scene: String,
        #[source]
        source: ::stereo::StereoError,
    },
    #[error(transparent)]
    Stereo(#[from] ::stereo::StereoError),
}

/// The scene layouts [`Scene::load`] understands.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Layout {
    Middlebury2014,
    Middlebury2001Truedisp,
    Middlebury2001Disp,
    Middlebury2003,
    /// Rendered by the scene generator (`regrasp synth`), exact ground truth.
    Generated,
}

/// A loaded scene: the pair, the left ground truth and the mask of scored pixels.
#[derive(Debug, Clone)]
pub struct Scene {
    pub name: String,
    pub dir: PathBuf,
    pub layout: Layout,
    pub width: usize,
    pub height: usize,
    /// Left and right images as stored (RGB or gray).
    pub left: Image8,
    pub right: Image8,
    /// Left ground-truth disparity (pixels), NaN = unknown.
    pub gt: Vec<f32>,
    /// Pixels that are scored: non-occluded with known ground truth.
    pub mask: Vec<bool>,
    /// Disparity range to search: the dataset's `ndisp` (2014) or one more than the largest
    /// ground-truth disparity, rounded up to a multiple of 16.
    pub ndisp: usize,
    pub calib: Option<Calib>,
}

/// `n` rounded up to a multiple of 16 (at least 16): the matcher's disparity granularity.
pub fn round16(n: usize) -> usize {
    n.div_ceil(16).max(1) * 16
}

fn first_existing(dir: &Path, names: &[&str]) -> Option<PathBuf> {
    names.iter().map(|n| dir.join(n)).find(|p| p.is_file())
}

fn scaled_gt(img: &Image8, scale: f32) -> Vec<f32> {
    img.data
        .iter()
        .map(|&v| if v == 0 { f32::NAN } else { v as f32 / scale })
        .collect()
}

/// Non-occlusion from left and right ground truth: `|dR(x - dL) - dL| <= 1`.
fn nonocc_from_lr(gl: &[f32], gr: &[f32], w: usize, h: usize) -> Vec<bool> {
    let mut m = vec![false; w * h];
    for y in 0..h {
        for x in 0..w {
            let d = gl[y * w + x];
            if !d.is_finite() {
                continue;
            }
            let xr = (x as f32 - d).round();
            if xr < 0.0 {
                continue;
            }
            let dr = gr[y * w + xr as usize];
            m[y * w + x] = dr.is_finite() && (dr - d).abs() <= 1.0;
        }
    }
    m
}

impl Scene {
    /// Load a scene directory in any supported layout.
    pub fn load(dir: &Path) -> Result<Scene, EvalError> {
        let name = dir
            .file_name()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| dir.display().to_string());
        let scene_err = |what, img_w: usize, img_h: usize, w: usize, h: usize| EvalError::Size {
            scene: name.clone(),
            what,
            got_w: img_w,
            got_h: img_h,
            width: w,
            height: h,
        };
        let (layout, left, right, gt, mask, ndisp, calib);
        if dir.join("im0.png").is_file() && dir.join("disp0GT.pfm").is_file() {
            layout = Layout::Middlebury2014;
            left = imgio::load_rgb(&dir.join("im0.png"))?;
            right = imgio::load_rgb(&dir.join("im1.png"))?;
            let g = pfm::read(&dir.join("disp0GT.pfm"))?;
            if (g.width, g.height) != (left.width, left.height) {
                return Err(scene_err(
                    "disp0GT.pfm",
                    g.width,
                    g.height,
                    left.width,
                    left.height,
                ));
            }
            gt = g.data;
            let m = match first_existing(dir, &["mask0nocc.png"]) {
                Some(p) => {
                    let m = imgio::load_raw_u8(&p)?;
                    if (m.width, m.height) != (left.width, left.height) {
                        return Err(scene_err(
                            "mask0nocc.png",
                            m.width,
                            m.height,
                            left.width,
                            left.height,
                        ));
                    }
                    m.data.iter().map(|&v| v == 255).collect()
                }
                None => vec![true; left.width * left.height],
            };
            mask = m;
            let c = match first_existing(dir, &["calib.txt"]) {
                Some(p) => Some(Calib::load(&p)?),
                None => None,
            };
            let max_gt = gt
                .iter()
                .filter(|v| v.is_finite())
                .fold(0f32, |a, &b| a.max(b));
            ndisp = round16(c.as_ref().map_or(max_gt as usize + 1, |c| c.ndisp));
            calib = c;
        } else {
            let l = first_existing(dir, &["imL.png", "im2.png", "im2.ppm"])
                .ok_or_else(|| EvalError::UnknownLayout(dir.display().to_string()))?;
            let r = first_existing(dir, &["imR.png", "im6.png", "im6.ppm"])
                .ok_or_else(|| EvalError::UnknownLayout(dir.display().to_string()))?;
            left = imgio::load_rgb(&l)?;
            right = imgio::load_rgb(&r)?;
            let (w, h) = (left.width, left.height);
            let load_gt =
                |file: &str, scale: f32, what: &'static str| -> Result<Vec<f32>, EvalError> {
                    let img = imgio::load_raw_u8(&dir.join(file))?;
                    if (img.width, img.height) != (w, h) {
                        return Err(scene_err(what, img.width, img.height, w, h));
                    }
                    Ok(scaled_gt(&img, scale))
                };
            if dir.join("truedisp.pgm").is_file() {
                layout = Layout::Middlebury2001Truedisp;
                gt = load_gt("truedisp.pgm", 16.0, "truedisp.pgm")?;
                mask = match first_existing(dir, &["nonocc.png"]) {
                    Some(p) => {
                        let m = imgio::load_raw_u8(&p)?;
                        if (m.width, m.height) != (w, h) {
                            return Err(scene_err("nonocc.png", m.width, m.height, w, h));
                        }
                        m.data.iter().map(|&v| v != 0).collect()
                    }
                    None => vec![true; w * h],
                };
            } else if dir.join("disp2.pgm").is_file() {
                layout = Layout::Middlebury2001Disp;
                gt = load_gt("disp2.pgm", 8.0, "disp2.pgm")?;
                mask = match first_existing(dir, &["disp6.pgm"]) {
                    Some(_) => nonocc_from_lr(&gt, &load_gt("disp6.pgm", 8.0, "disp6.pgm")?, w, h),
                    None => vec![true; w * h],
                };
            } else if dir.join("disp2.png").is_file() {
                layout = Layout::Middlebury2003;
                gt = load_gt("disp2.png", 4.0, "disp2.png")?;
                mask = match first_existing(dir, &["disp6.png"]) {
                    Some(_) => nonocc_from_lr(&gt, &load_gt("disp6.png", 4.0, "disp6.png")?, w, h),
                    None => vec![true; w * h],
                };
            } else {
                return Err(EvalError::UnknownLayout(dir.display().to_string()));
            }
            let max_gt = gt
                .iter()
                .filter(|v| v.is_finite())
                .fold(0f32, |a, &b| a.max(b));
            ndisp = round16(max_gt.ceil() as usize + 1);
            calib = None;
        }
        if (right.width, right.height) != (left.width, left.height) {
            return Err(EvalError::PairSize {
                left_width: left.width,
                left_height: left.height,
                right_width: right.width,
                right_height: right.height,
            });
        }
        let mask = mask
            .iter()
            .zip(&gt)
            .map(|(&m, g)| m && g.is_finite())
            .collect();
        Ok(Scene {
            name,
            dir: dir.to_path_buf(),
            layout,
            width: left.width,
            height: left.height,
            left,
            right,
            gt,
            mask,
            ndisp,
            calib,
        })
    }

    /// Crop the scene to `[x0, x0+w) x [y0, y0+h)` (same window in both views, so disparities
    /// are unchanged). `None` if the window does not fit.
    pub fn crop(&self, x0: usize, y0: usize, w: usize, h: usize) -> Option<Scene> {
        let left = self.left.crop(x0, y0, w, h)?;
        let right = self.right.crop(x0, y0, w, h)?;
        let pick = |v: &dyn Fn(usize) -> bool| -> Vec<bool> {
            (0..w * h)
                .map(|i| v((y0 + i / w) * self.width + x0 + i % w))
                .collect()
        };
        let gt: Vec<f32> = (0..w * h)
            .map(|i| self.gt[(y0 + i / w) * self.width + x0 + i % w])
            .collect();
        let mask = pick(&|j| self.mask[j]);
        Some(Scene {
            name: format!("{}-crop{}x{}", self.name, w, h),
            dir: self.dir.clone(),
            layout: self.layout,
            width: w,
            height: h,
            left,
            right,
            gt,
            mask,
            ndisp: self.ndisp,
            calib: None,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nonocc_from_lr_marks_disagreement() {
        // right GT says the surface at x-d has another disparity -> occluded
        let gl = [f32::NAN, 1.0, 1.0, 1.0];
        let gr = [1.0, 5.0, 1.0, 1.0];
        let m = nonocc_from_lr(&gl, &gr, 4, 1);
        assert_eq!(m, vec![false, true, false, true]);
    }
}
