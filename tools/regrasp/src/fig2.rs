//! The paper's Fig. 2 for one frame as a PNG of four panels: (a) the camera image, (b) the
//! isolated cloud C^G over the dimmed image (coloured by height above the table), (c) the crop
//! I^R, (d) Canny edges of the crop in grey with the good grasp points in black, the selected
//! pair circled and the two hand frames R_Rini, R_Lini (x red, y green, z blue) projected with
//! the calibration. Without a pair, the status is written on the panels it empties. On request
//! panel (c) shows the classifier's P over R instead (red above the good-point level, orange
//! above the alternatives' level, blue to cyan below, the crop dimmed outside R): where the
//! good region ends, and why a pair is as narrow as it is.

use anyhow::{Context as _, Result};
use glam::{Mat3, Vec3};
use image::{Rgb, RgbImage};
use perception::{Perceiver, Perception};
use plotters::prelude::*;
use recording::StereoPair;
use shared_types::{ImageEncoding, Pose, StereoCalibration};
use std::path::Path;

/// Everything a figure needs of one frame.
pub struct Frame<'a> {
    pub width: usize,
    pub height: usize,
    /// The left image, RGB.
    pub image: Vec<u8>,
    pub calibration: StereoCalibration,
    /// `torso <- camera`.
    pub camera_to_torso: Pose,
    pub perception: &'a Perception,
    /// C^G pixels and points (torso), as the perceiver holds them.
    pub object_pixels: &'a [u32],
    pub object_points: &'a [Vec3],
    /// Height above the table of a torso point.
    pub table: perception::Plane,
    pub scratch: &'a perception::pixels::PixelScratch,
    /// Panel (c) shows the classifier's P over R instead of the plain crop.
    pub probabilities: bool,
    /// The good-point level and the alternatives' level of P, for that panel's colours.
    pub levels: (f32, f32),
}

impl<'a> Frame<'a> {
    /// The frame perception just ran on.
    pub fn of(
        pair: &StereoPair,
        perception: &'a Perception,
        perceiver: &'a Perceiver,
        camera_to_torso: shared_types::Pose,
    ) -> Self {
        let image = match pair.encoding {
            ImageEncoding::Rgb8 => pair.left.clone(),
            ImageEncoding::Mono8 => pair.left.iter().flat_map(|&g| [g, g, g]).collect(),
        };
        let o = perceiver.object();
        Frame {
            width: pair.width as usize,
            height: pair.height as usize,
            image,
            calibration: pair.calibration,
            camera_to_torso,
            perception,
            object_pixels: &o.pixels,
            object_points: &o.points,
            table: o.table,
            scratch: perceiver.pixel_scratch(),
            probabilities: false,
            levels: {
                let p = &perceiver.settings().pixels;
                (p.min_probability, p.alternative_min_probability)
            },
        }
    }

    /// The same figure with panel (c) showing P over R.
    pub fn with_probabilities(self, on: bool) -> Self {
        Frame {
            probabilities: on,
            ..self
        }
    }
}

const TITLE_H: u32 = 30;
const GAP: u32 = 8;

/// A pixel of the image dimmed, as a backdrop for what is drawn over it.
fn dim(Rgb([r, g, b]): Rgb<u8>) -> Rgb<u8> {
    let d = |v: u8| (v as u16 * 3 / 10 + 40) as u8;
    Rgb([d(r), d(g), d(b)])
}

/// Height above the table mapped to blue (0) .. red (`top`).
fn ramp(t: f32) -> Rgb<u8> {
    let t = t.clamp(0.0, 1.0);
    let r = (255.0 * (1.5 * t).min(1.0)) as u8;
    let g = (255.0 * (1.0 - (2.0 * t - 1.0).abs())) as u8;
    let b = (255.0 * (1.5 * (1.0 - t)).min(1.0)) as u8;
    Rgb([r, g, b])
}

fn put(img: &mut RgbImage, x: i64, y: i64, c: Rgb<u8>, clip: (u32, u32, u32, u32)) {
    let (x0, y0, w, h) = clip;
    if x >= x0 as i64 && y >= y0 as i64 && x < (x0 + w) as i64 && y < (y0 + h) as i64 {
        img.put_pixel(x as u32, y as u32, c);
    }
}

fn line(
    img: &mut RgbImage,
    a: (f32, f32),
    b: (f32, f32),
    c: Rgb<u8>,
    thick: i64,
    clip: (u32, u32, u32, u32),
) {
    let n = ((b.0 - a.0).abs().max((b.1 - a.1).abs()).ceil() as usize).clamp(1, 10_000);
    for i in 0..=n {
        let t = i as f32 / n as f32;
        let (x, y) = (a.0 + t * (b.0 - a.0), a.1 + t * (b.1 - a.1));
        for dy in -thick / 2..=thick / 2 {
            for dx in -thick / 2..=thick / 2 {
                put(img, x.round() as i64 + dx, y.round() as i64 + dy, c, clip);
            }
        }
    }
}

fn circle(img: &mut RgbImage, c: (f32, f32), r: f32, col: Rgb<u8>, clip: (u32, u32, u32, u32)) {
    let n = (r * 8.0).max(16.0) as usize;
    for i in 0..n {
        let (a0, a1) = (
            i as f32 / n as f32 * std::f32::consts::TAU,
            (i + 1) as f32 / n as f32 * std::f32::consts::TAU,
        );
        line(
            img,
            (c.0 + r * a0.cos(), c.1 + r * a0.sin()),
            (c.0 + r * a1.cos(), c.1 + r * a1.sin()),
            col,
            2,
            clip,
        );
    }
}

/// Pixel of a torso point, `None` behind the camera.
fn project(f: &Frame<'_>, p: Vec3) -> Option<(f32, f32)> {
    let pose = synth::camera::pose_to_iso(&f.camera_to_torso);
    let q = pose.inverse() * nalgebra::Point3::new(p.x as f64, p.y as f64, p.z as f64);
    if q.z <= 1e-6 {
        return None;
    }
    let c = &f.calibration;
    Some((
        (c.fx * q.x / q.z + c.cx_left) as f32,
        (c.fy * q.y / q.z + c.cy) as f32,
    ))
}

/// The four panels and their titles.
pub fn render(f: &Frame<'_>) -> Result<RgbImage> {
    let (w, h) = (f.width as u32, f.height as u32);
    let (cw, ch) = (2 * w + GAP, 2 * (h + TITLE_H) + GAP);
    let mut img = RgbImage::from_pixel(cw, ch, Rgb([255, 255, 255]));
    let origin = |k: u32| ((k % 2) * (w + GAP), (k / 2) * (h + TITLE_H + GAP) + TITLE_H);
    let px = |x: u32, y: u32| {
        let k = 3 * (y as usize * f.width + x as usize);
        Rgb([f.image[k], f.image[k + 1], f.image[k + 2]])
    };
    // (a) the camera image.
    let (ox, oy) = origin(0);
    for y in 0..h {
        for x in 0..w {
            img.put_pixel(ox + x, oy + y, px(x, y));
        }
    }
    // (b) C^G over the dimmed image, coloured by height above the table.
    let (ox, oy) = origin(1);
    for y in 0..h {
        for x in 0..w {
            img.put_pixel(ox + x, oy + y, dim(px(x, y)));
        }
    }
    let heights: Vec<f32> = f.object_points.iter().map(|&p| f.table.height(p)).collect();
    let top = heights
        .iter()
        .copied()
        .filter(|v| v.is_finite())
        .fold(0.01f32, f32::max);
    for (&k, &z) in f.object_pixels.iter().zip(&heights) {
        let (x, y) = (k % w, k / w);
        if y < h {
            img.put_pixel(ox + x, oy + y, ramp(z / top));
        }
    }
    // (c) and (d): the crop, scaled to fit the panel.
    let selection = f.perception.selection.as_ref();
    let crop = selection
        .map(|s| s.rect)
        .filter(|r| r.width > 0 && r.height > 0);
    let mut notes = [None, None];
    if let Some(r) = crop {
        let s = (w as f32 / r.width as f32).min(h as f32 / r.height as f32);
        let (pw, ph) = ((r.width as f32 * s) as u32, (r.height as f32 * s) as u32);
        let edges_ok = f.scratch.edges.len() == (r.width * r.height) as usize;
        // P at each crop pixel of R (NaN elsewhere), for the probability panel
        let mut p_at = Vec::new();
        if f.probabilities {
            p_at.resize((r.width * r.height) as usize, f32::NAN);
            for (&i, &p) in f.scratch.region.iter().zip(&f.scratch.probabilities) {
                if let Some(v) = p_at.get_mut(i as usize) {
                    *v = p;
                }
            }
        }
        for (k, (ox, oy)) in [origin(2), origin(3)].into_iter().enumerate() {
            for y in 0..ph {
                for x in 0..pw {
                    let (sx, sy) = (
                        ((x as f32 / s) as u32).min(r.width - 1),
                        ((y as f32 / s) as u32).min(r.height - 1),
                    );
                    let c = if k == 0 && f.probabilities {
                        let p = p_at[(sy * r.width + sx) as usize];
                        let (good, fallback) = f.levels;
                        if p > good {
                            Rgb([230, 0, 0])
                        } else if p > fallback {
                            Rgb([255, 170, 0])
                        } else if p.is_finite() {
                            // blue (0) to cyan (the fallback level)
                            let t = (p / fallback.max(1e-3)).clamp(0.0, 1.0);
                            Rgb([0, (200.0 * t) as u8, 255])
                        } else {
                            dim(px(r.x + sx, r.y + sy))
                        }
                    } else if k == 0 {
                        px(r.x + sx, r.y + sy)
                    } else if edges_ok && f.scratch.edges[(sy * r.width + sx) as usize] != 0 {
                        Rgb([150, 150, 150])
                    } else {
                        Rgb([255, 255, 255])
                    };
                    img.put_pixel(ox + x, oy + y, c);
                }
            }
        }
        let (ox, oy) = origin(3);
        let clip = (ox, oy, pw, ph);
        let to_panel = |p: (f32, f32)| {
            (
                ox as f32 + (p.0 - r.x as f32 + 0.5) * s,
                oy as f32 + (p.1 - r.y as f32 + 0.5) * s,
            )
        };
        let dot = (s * 0.5).clamp(1.0, 3.0) as i64;
        for c in &f.scratch.candidates {
            let q = to_panel((c.pixel[0] as f32, c.pixel[1] as f32));
            line(&mut img, q, q, Rgb([0, 0, 0]), dot, clip);
        }
        if let Some(g) = &f.perception.grasps {
            let len = 0.05; // axis length (m)
            for (cand, rot, col) in [
                (&g.right, &g.right_rotation, Rgb([220, 0, 220])),
                (&g.left, &g.left_rotation, Rgb([0, 170, 220])),
            ] {
                let q = to_panel((cand.pixel[0] as f32, cand.pixel[1] as f32));
                circle(&mut img, q, 10.0, col, clip);
                let m = Mat3::from_quat(rot.rotation);
                if let Some(o) = project(f, cand.point) {
                    for (axis, ac) in [
                        (m.x_axis, Rgb([230, 0, 0])),
                        (m.y_axis, Rgb([0, 180, 0])),
                        (m.z_axis, Rgb([0, 0, 230])),
                    ] {
                        if let Some(e) = project(f, cand.point + len * axis) {
                            line(&mut img, to_panel(o), to_panel(e), ac, 3, clip);
                        }
                    }
                }
            }
        } else {
            notes[1] = Some(status_text(f.perception));
        }
    } else {
        notes = [
            Some(status_text(f.perception)),
            Some(status_text(f.perception)),
        ];
    }
    // Titles (and the status where there is no pair), drawn with plotters' text.
    let sp = &selection.map(|s| s.space);
    let titles = [
        format!("(a) camera image, {}x{}", w, h),
        format!(
            "(b) isolated cloud C^G, {} points (colour: height)",
            f.object_points.len()
        ),
        match crop {
            Some(r) if f.probabilities => format!(
                "(c) P over R: red > {}, orange > {}, blue-cyan below; {}x{}",
                f.levels.0, f.levels.1, r.width, r.height
            ),
            Some(r) => format!("(c) crop I^R, {}x{}", r.width, r.height),
            None => "(c) crop I^R".to_string(),
        },
        match (sp, &f.perception.grasps) {
            (Some(s), Some(_)) => format!(
                "(d) edges, R {} px, {} good points, pair + R_Rini/R_Lini",
                s.region, s.good
            ),
            (Some(s), None) => format!("(d) edges, R {} px, {} good points", s.region, s.good),
            _ => "(d) edges and grasp points".to_string(),
        },
    ];
    let mut buf = img.into_raw();
    {
        let root = BitMapBackend::with_buffer(&mut buf, (cw, ch)).into_drawing_area();
        // Titles shrink with small images so they stay within their panel.
        let size = (w as f64 / 36.0).clamp(10.0, 18.0);
        let font = ("sans-serif", size).into_font().color(&BLACK);
        let red = ("sans-serif", size + 2.0).into_font().color(&RED);
        let draw = || -> Result<(), Box<dyn std::error::Error>> {
            for (k, t) in titles.iter().enumerate() {
                let (ox, oy) = origin(k as u32);
                root.draw(&Text::new(
                    t.clone(),
                    (ox as i32 + 4, oy as i32 - TITLE_H as i32 + 6),
                    font.clone(),
                ))?;
            }
            for (k, n) in notes.iter().enumerate() {
                if let Some(n) = n {
                    let (ox, oy) = origin(2 + k as u32);
                    for (j, l) in n.lines().enumerate() {
                        root.draw(&Text::new(
                            l.to_string(),
                            (ox as i32 + 10, oy as i32 + 20 + 26 * j as i32),
                            red.clone(),
                        ))?;
                    }
                }
            }
            root.present()?;
            Ok(())
        };
        if let Err(e) = draw() {
            eprintln!("warning: figure titles not drawn (no usable font?): {e}");
        }
    }
    RgbImage::from_raw(cw, ch, buf).context("figure buffer")
}

fn status_text(p: &Perception) -> String {
    let mut s = format!("no pair: status {}", p.status.name());
    if let Some(r) = &p.reason {
        // Long reasons wrapped at about 60 characters.
        let mut line = String::new();
        for word in r.split_whitespace() {
            if line.len() + word.len() > 60 {
                s.push('\n');
                s.push_str(&line);
                line.clear();
            }
            if !line.is_empty() {
                line.push(' ');
            }
            line.push_str(word);
        }
        if !line.is_empty() {
            s.push('\n');
            s.push_str(&line);
        }
    }
    s
}

/// Renders `f` and writes it to `path` (PNG).
pub fn write(path: &Path, f: &Frame<'_>) -> Result<()> {
    let img = render(f)?;
    img.save_with_format(path, image::ImageFormat::Png)
        .with_context(|| format!("writing {}", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use perception::crop::Rect;
    use perception::pixels::{PixelFailure, PixelScratch, PixelSelection};

    #[test]
    fn the_probability_panel_colours_r_by_the_two_levels() {
        let (w, h) = (40usize, 30usize);
        // a 10x10 crop at (5, 5); R: three pixels of it, one per band of P
        let rect = Rect {
            x: 5,
            y: 5,
            width: 10,
            height: 10,
        };
        let mut scratch = PixelScratch::default();
        scratch.region = vec![0, 1, 2];
        scratch.probabilities = vec![0.95, 0.8, 0.1];
        let perception = Perception {
            selection: Some(PixelSelection {
                rect,
                space: Default::default(),
                pair: Err(PixelFailure::EmptyObject),
                alternatives: Vec::new(),
            }),
            ..Perception::default()
        };
        let frame = Frame {
            width: w,
            height: h,
            image: vec![200; w * h * 3],
            calibration: StereoCalibration::default(),
            camera_to_torso: Pose::default(),
            perception: &perception,
            object_pixels: &[],
            object_points: &[],
            table: perception::Plane {
                normal: Vec3::Z,
                offset: 0.0,
            },
            scratch: &scratch,
            probabilities: true,
            levels: (0.9, 0.7),
        };
        let img = render(&frame).unwrap();
        // panel (c) starts below (a); the crop is scaled by 3 (30 / 10) to fit it
        let at = |crop_x: u32| *img.get_pixel(3 * crop_x + 1, h as u32 + 2 * TITLE_H + GAP + 1);
        assert_eq!(at(0), Rgb([230, 0, 0]), "above the good-point level");
        assert_eq!(at(1), Rgb([255, 170, 0]), "above the alternatives' level");
        let low = at(2);
        assert!(
            low[2] == 255 && low[0] == 0,
            "below both: blue to cyan, {low:?}"
        );
        // outside R: the crop, dimmed
        assert_eq!(at(3), Rgb([100, 100, 100]));
        // and without the option, panel (c) is the crop itself
        let plain = render(&Frame {
            probabilities: false,
            ..frame
        })
        .unwrap();
        assert_eq!(
            *plain.get_pixel(1, h as u32 + 2 * TITLE_H + GAP + 1),
            Rgb([200, 200, 200])
        );
    }
}
