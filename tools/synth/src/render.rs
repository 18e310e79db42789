//! The stereo renderer: both eyes rasterised ([`crate::raster`]) and shaded (Lambert + ambient
//! under one directional light, procedural textures), sensor blur and noise, and the left
//! image's ground truth per pixel: disparity, depth, instance (which surface), grasp label,
//! surface normal and whether the point is visible in the right image.
//!
//! Lambertian shading is view-independent, so both eyes see the same radiance for a surface
//! point: only the sensor noise differs, as with a real rectified pair.

use crate::camera::StereoCamera;
use crate::mesh::Mesh;
use crate::objects::ObjectModel;
use crate::raster::{self, CamTri, Eye, VisBuffer, dot};
use crate::texture::{Material, fast_log2};
use nalgebra::{Isometry3, Point3, Vector3};
use rayon::prelude::*;

/// Instance ids of the ground-truth instance image.
pub mod instance {
    /// No surface (sky).
    pub const NONE: u8 = 0;
    pub const FLOOR: u8 = 1;
    pub const TABLE: u8 = 2;
    /// The object to regrasp.
    pub const OBJECT: u8 = 3;
    /// Clutter item `k` has id `CLUTTER + k`.
    pub const CLUTTER: u8 = 4;
}

/// Grey level of pixels that see no surface.
const SKY: [u8; 3] = [120, 128, 140];

/// One mesh placed in the scene.
#[derive(Debug, Clone, Copy)]
pub struct Instance<'a> {
    pub mesh: &'a Mesh,
    pub materials: &'a [Material],
    /// `torso <- mesh`.
    pub pose: Isometry3<f64>,
    pub id: u8,
}

/// What to render.
#[derive(Debug, Clone)]
pub struct RenderInput<'a> {
    pub instances: Vec<Instance<'a>>,
    /// The object whose grasp regions label instance [`instance::OBJECT`].
    pub target: Option<&'a ObjectModel>,
    /// Table top height in the torso frame (m), for the grasp-label height rule.
    pub table_top_z: f64,
}

#[derive(Debug, Clone, PartialEq)]
pub struct RenderOptions {
    /// Direction towards the light, torso frame.
    pub light_dir: [f64; 3],
    pub ambient: f32,
    pub diffuse: f32,
    /// Sensor noise (grey levels) and blur (px); from the camera's `[sensor]` by default.
    pub noise_sigma: f32,
    pub blur_sigma: f32,
    /// Seed of the sensor noise of this frame.
    pub noise_seed: u64,
    /// Grasp labels only on points at least this high above the table top (m).
    pub min_grasp_height: f64,
}

impl RenderOptions {
    pub fn for_camera(camera: &StereoCamera) -> RenderOptions {
        RenderOptions {
            light_dir: [0.3, -0.4, 1.0],
            ambient: 0.35,
            diffuse: 0.65,
            noise_sigma: camera.sensor.noise_sigma as f32,
            blur_sigma: camera.sensor.blur_sigma as f32,
            noise_seed: 1,
            min_grasp_height: 0.05,
        }
    }
}

/// Ground truth of the left image, row-major, one value per pixel.
#[derive(Debug, Clone, PartialEq)]
pub struct GroundTruth {
    pub width: usize,
    pub height: usize,
    /// Left disparity (px), `inf` where no surface.
    pub disparity: Vec<f32>,
    /// Depth along the optical axis (m), `inf` where no surface.
    pub depth: Vec<f32>,
    /// Which surface ([`instance`]).
    pub instance: Vec<u8>,
    /// 1 + index of the grasp region of the object containing the point, if the point is at
    /// least `min_grasp_height` above the table; 0 otherwise.
    pub grasp: Vec<u8>,
    /// Unit surface normal facing the camera (camera frame); zero where no surface.
    pub normal: Vec<[f32; 3]>,
    /// 1 where the surface point is also visible in the right image (not occluded, in view).
    pub visible_right: Vec<u8>,
}

impl GroundTruth {
    /// Object mask: the pixels of the object to regrasp.
    pub fn object_mask(&self) -> Vec<bool> {
        self.instance
            .iter()
            .map(|&i| i == instance::OBJECT)
            .collect()
    }
}

/// A rendered pair (RGB8, row-major) with the left image's ground truth.
#[derive(Debug, Clone)]
pub struct RenderedPair {
    pub width: usize,
    pub height: usize,
    pub left: Vec<u8>,
    pub right: Vec<u8>,
    pub gt: GroundTruth,
    /// `torso <- camera` (left eye).
    pub camera_to_torso: Isometry3<f64>,
    /// `camera <- object` of the instance [`instance::OBJECT`], if any.
    pub object_to_camera: Option<Isometry3<f64>>,
}

/// Reusable buffers; one per thread that renders.
#[derive(Debug, Default)]
pub struct Renderer {
    tris: Vec<CamTri>,
    vis_l: Option<VisBuffer>,
    vis_r: Option<VisBuffer>,
}

fn f3(v: Vector3<f64>) -> [f32; 3] {
    [v.x as f32, v.y as f32, v.z as f32]
}

/// Per-eye shading constants.
struct Shading<'m> {
    materials: Vec<&'m Material>,
    light: [f32; 3],
    ambient: f32,
    diffuse: f32,
    /// 1 / fx: metres per pixel at unit depth.
    inv_fx: f32,
}

/// What a pixel's ray hits: depth and the barycentric weights of corners 1 and 2.
struct Hit {
    z: f32,
    b1: f32,
    b2: f32,
}

/// Unit interpolated normal at a hit, turned to face the viewer along `d`.
#[inline]
fn hit_normal(tri: &CamTri, b1: f32, b2: f32, d: [f32; 3]) -> [f32; 3] {
    let b0 = 1.0 - b1 - b2;
    let mut n: [f32; 3] =
        std::array::from_fn(|k| b0 * tri.n[0][k] + b1 * tri.n[1][k] + b2 * tri.n[2][k]);
    if dot(n, n) < 1e-12 {
        n = tri.plane;
    }
    let inv = 1.0 / dot(n, n).sqrt().max(1e-20);
    // Face the viewer (meshes are not required to be consistently wound).
    let sign = if dot(n, d) > 0.0 { -inv } else { inv };
    n.map(|v| v * sign)
}

/// Shades one image row from its visibility ids: runs of pixels on the same triangle share
/// the triangle's constants (plane, dual vectors, texture, shading), so the per-pixel work is
/// a division and a few multiply-adds plus the texture lookup. `on_hit(x, tri, hit, d)` gets
/// each surface pixel (the left eye records its ground truth there).
// The row kernel takes its inputs explicitly (like the stereo crate's kernels).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn shade_row(
    tris: &[CamTri],
    sh: &Shading,
    eye: usize,
    e: &Eye,
    y: usize,
    ids: &[u32],
    rgb: &mut [u8],
    mut on_hit: impl FnMut(usize, &CamTri, &Hit, [f32; 3]),
) {
    let o = [e.x, 0.0, 0.0];
    let dy = (y as f32 - e.cy) / e.fy;
    let inv_fx = 1.0 / e.fx;
    let w = ids.len();
    let mut x = 0;
    while x < w {
        let id = ids[x];
        let mut end = x + 1;
        while end < w && ids[end] == id {
            end += 1;
        }
        if id == raster::NONE {
            for px in rgb[3 * x..3 * end].chunks_exact_mut(3) {
                px.copy_from_slice(&SKY);
            }
            x = end;
            continue;
        }
        let tri = &tris[id as usize];
        let mat = sh.materials[tri.material as usize];
        let pl = tri.plane;
        let num = tri.plane_d - pl[0] * o[0];
        let nd0 = pl[1] * dy + pl[2];
        let (g1, g2) = (tri.g1, tri.g2);
        let (uv, shade, lod0) = (tri.uv, tri.shade, tri.lod[eye]);
        let c0 = [o[0] - tri.p0[0], -tri.p0[1], -tri.p0[2]];
        for xx in x..end {
            let dx = (xx as f32 - e.cx) * inv_fx;
            let nd = pl[0] * dx + nd0;
            let t = num / nd;
            let px = &mut rgb[3 * xx..3 * xx + 3];
            if !(t > 0.0 && t.is_finite()) {
                px.copy_from_slice(&SKY);
                continue;
            }
            // Hit point relative to corner 0, then barycentric weights (clamped onto the
            // triangle for pixels on its edge).
            let q = [c0[0] + t * dx, c0[1] + t * dy, c0[2] + t];
            let mut b1 = (q[0] * g1[0] + q[1] * g1[1] + q[2] * g1[2]).clamp(0.0, 1.0);
            let mut b2 = (q[0] * g2[0] + q[1] * g2[1] + q[2] * g2[2]).clamp(0.0, 1.0);
            let sum = b1 + b2;
            if sum > 1.0 {
                let inv = 1.0 / sum;
                b1 *= inv;
                b2 *= inv;
            }
            let b0 = 1.0 - b1 - b2;
            let u = b0 * uv[0][0] + b1 * uv[1][0] + b2 * uv[2][0];
            let v = b0 * uv[0][1] + b1 * uv[1][1] + b2 * uv[2][1];
            let albedo = mat.albedo_at_lod([u, v], fast_log2(t) + lod0);
            let sf = 255.0 * (b0 * shade[0] + b1 * shade[1] + b2 * shade[2]);
            let c = albedo.map(|a| (a * sf + 0.5).clamp(0.0, 255.0) as u8);
            px.copy_from_slice(&c);
            on_hit(xx, tri, &Hit { z: t, b1, b2 }, [dx, dy, 1.0]);
        }
        x = end;
    }
}

/// Fills the per-triangle shading constants: Lambert at the corners, and per eye the log2
/// pixel footprint at unit depth in level-0 texels, stretched by the slant of the triangle
/// (geometric mean of the footprint ellipse's axes, slant capped at cos = 0.05).
fn prepare_shading(tri: &mut CamTri, sh: &Shading, baseline: f32) {
    for k in 0..3 {
        let n = tri.n[k];
        let pk: [f32; 3] = std::array::from_fn(|j| {
            tri.p0[j]
                + match k {
                    1 => tri.e1[j],
                    2 => tri.e2[j],
                    _ => 0.0,
                }
        });
        let facing = if dot(n, pk) > 0.0 { -1.0 } else { 1.0 };
        tri.shade[k] = sh.ambient + sh.diffuse * (facing * dot(n, sh.light)).max(0.0);
    }
    let texel = sh.materials[tri.material as usize].texel_m;
    let c: [f32; 3] = std::array::from_fn(|j| tri.p0[j] + (tri.e1[j] + tri.e2[j]) / 3.0);
    let nl = dot(tri.plane, tri.plane).sqrt().max(1e-30);
    for (eye, ox) in [(0usize, 0.0f32), (1, baseline)] {
        let v = [c[0] - ox, c[1], c[2]];
        let cos = (dot(tri.plane, v).abs() / (nl * dot(v, v).sqrt().max(1e-20))).max(0.05);
        tri.lod[eye] = fast_log2(sh.inv_fx) - fast_log2(texel) - 0.5 * fast_log2(cos);
    }
}

impl Renderer {
    pub fn new() -> Renderer {
        Renderer::default()
    }

    /// Renders the left and right images and the left ground truth.
    pub fn render(
        &mut self,
        camera: &StereoCamera,
        input: &RenderInput,
        opts: &RenderOptions,
    ) -> RenderedPair {
        let (w, h) = (camera.width as usize, camera.height as usize);
        let cal = &camera.calibration;
        let torso_to_cam = camera.camera_to_torso.inverse();
        // Materials of all instances in one list; triangles index it.
        let mut materials: Vec<&Material> = Vec::new();
        self.tris.clear();
        for inst in &input.instances {
            // An instance without materials cannot be shaded.
            if inst.materials.is_empty() {
                continue;
            }
            let base = materials.len() as u16;
            materials.extend(inst.materials.iter());
            let to_cam = torso_to_cam * inst.pose;
            let rot = to_cam.rotation;
            for t in &inst.mesh.triangles {
                let p = t.p.map(|q| to_cam * Point3::from(q));
                let n =
                    t.n.map(|q| f3(rot * Vector3::new(q[0] as f64, q[1] as f64, q[2] as f64)));
                let l = t.p.map(Vector3::from);
                let material = base
                    + t.material
                        .min(inst.materials.len().saturating_sub(1) as u16);
                self.tris.push(CamTri::new(
                    p.map(|q| f3(q.coords)),
                    n,
                    t.uv,
                    l.map(f3),
                    material,
                    inst.id,
                ));
            }
        }
        let light = f3(torso_to_cam.rotation * Vector3::from(opts.light_dir).normalize());
        let sh = Shading {
            materials,
            light,
            ambient: opts.ambient,
            diffuse: opts.diffuse,
            inv_fx: (1.0 / cal.fx) as f32,
        };
        let baseline = cal.baseline_m as f32;
        self.tris
            .par_iter_mut()
            .with_min_len(1024)
            .for_each(|t| prepare_shading(t, &sh, baseline));
        let eye_l = Eye {
            fx: cal.fx as f32,
            fy: cal.fy as f32,
            cx: cal.cx_left as f32,
            cy: cal.cy as f32,
            x: 0.0,
        };
        let eye_r = Eye {
            cx: cal.cx_right as f32,
            x: cal.baseline_m as f32,
            ..eye_l
        };
        let mut vis_l = self
            .vis_l
            .take()
            .filter(|b| b.width == w && b.height == h)
            .unwrap_or_else(|| VisBuffer::new(w, h));
        let mut vis_r = self
            .vis_r
            .take()
            .filter(|b| b.width == w && b.height == h)
            .unwrap_or_else(|| VisBuffer::new(w, h));
        let tris = &self.tris;
        let mut left = vec![0u8; w * h * 3];
        let mut right = vec![0u8; w * h * 3];
        let mut gt = GroundTruth {
            width: w,
            height: h,
            disparity: vec![f32::INFINITY; w * h],
            depth: vec![f32::INFINITY; w * h],
            instance: vec![instance::NONE; w * h],
            grasp: vec![0; w * h],
            normal: vec![[0.0; 3]; w * h],
            visible_right: vec![0; w * h],
        };
        let fxb = (cal.fx * cal.baseline_m) as f32;
        let doffs = cal.doffs() as f32;
        // Torso z of a camera-frame point: row 2 of `torso <- camera`.
        let rm = camera.camera_to_torso.rotation.to_rotation_matrix();
        let zrow = [rm[(2, 0)] as f32, rm[(2, 1)] as f32, rm[(2, 2)] as f32];
        let zmin = (input.table_top_z + opts.min_grasp_height
            - camera.camera_to_torso.translation.vector.z) as f32;
        let target = input.target;
        // Sensor noise after the blur: fused into shading when there is no blur.
        let blur = opts.blur_sigma > 0.05;
        let fused_noise = if blur { 0.0 } else { opts.noise_sigma };
        let late_noise = if blur { opts.noise_sigma } else { 0.0 };
        let table = noise_table(fused_noise);
        let (seed_l, seed_r) = (
            opts.noise_seed.wrapping_mul(2),
            opts.noise_seed.wrapping_mul(2) | 1,
        );
        rayon::join(
            || {
                raster::rasterize(tris, &eye_l, &mut vis_l);
                let vis = &vis_l;
                left.par_chunks_mut(w * 3)
                    .zip(gt.disparity.par_chunks_mut(w))
                    .zip(gt.depth.par_chunks_mut(w))
                    .zip(gt.instance.par_chunks_mut(w))
                    .zip(gt.grasp.par_chunks_mut(w))
                    .zip(gt.normal.par_chunks_mut(w))
                    .enumerate()
                    .for_each(|(y, (((((rgb, disp), depth), inst), grasp), normal))| {
                        let ids = &vis.id[y * w..(y + 1) * w];
                        shade_row(tris, &sh, 0, &eye_l, y, ids, rgb, |x, tri, hit, d| {
                            depth[x] = hit.z;
                            disp[x] = fxb / hit.z - doffs;
                            inst[x] = tri.instance;
                            normal[x] = hit_normal(tri, hit.b1, hit.b2, d);
                            // Grasp labels: annotated and high enough above the table.
                            if tri.instance == instance::OBJECT
                                && let Some(obj) = target
                                && dot(zrow, d.map(|v| v * hit.z)) >= zmin
                            {
                                let lp: [f64; 3] = std::array::from_fn(|k| {
                                    (tri.lp0[k] + hit.b1 * tri.le1[k] + hit.b2 * tri.le2[k]) as f64
                                });
                                grasp[x] = obj.grasp_label(lp);
                            }
                        });
                        // Without blur the noise goes on while the row is in cache.
                        if fused_noise > 0.0 {
                            noise_row(rgb, y, &table, seed_l);
                        }
                    });
                post_process(&mut left, w, h, opts.blur_sigma, late_noise, seed_l);
            },
            || {
                raster::rasterize(tris, &eye_r, &mut vis_r);
                let vis = &vis_r;
                right
                    .par_chunks_mut(w * 3)
                    .enumerate()
                    .for_each(|(y, rgb)| {
                        let ids = &vis.id[y * w..(y + 1) * w];
                        shade_row(tris, &sh, 1, &eye_r, y, ids, rgb, |_, _, _, _| {});
                        if fused_noise > 0.0 {
                            noise_row(rgb, y, &table, seed_r);
                        }
                    });
                post_process(&mut right, w, h, opts.blur_sigma, late_noise, seed_r);
            },
        );
        // Visible in the right image: the right eye's nearest surface at x - d has this depth.
        {
            let (disp, depth, inv_z) = (&gt.disparity, &gt.depth, &vis_r.inv_z);
            gt.visible_right
                .par_chunks_mut(w)
                .enumerate()
                .for_each(|(y, vis)| {
                    for (x, v) in vis.iter_mut().enumerate() {
                        let i = y * w + x;
                        let xr = (x as f32 - disp[i]).round();
                        // NaN/inf disparities fail the range test.
                        if !(xr >= 0.0 && xr < w as f32) {
                            continue;
                        }
                        let iz = inv_z[y * w + xr as usize];
                        if iz > 0.0 && (1.0 / iz - depth[i]).abs() <= 0.01 * depth[i] {
                            *v = 1;
                        }
                    }
                });
        }
        self.vis_l = Some(vis_l);
        self.vis_r = Some(vis_r);
        RenderedPair {
            width: w,
            height: h,
            left,
            right,
            gt,
            camera_to_torso: camera.camera_to_torso,
            object_to_camera: input
                .instances
                .iter()
                .find(|i| i.id == instance::OBJECT)
                .map(|i| torso_to_cam * i.pose),
        }
    }
}

/// A table of standard normal samples, indexed by a per-pixel hash (cheaper than Box–Muller
/// per pixel, and deterministic).
fn gauss_table() -> &'static [f32; 4096] {
    static T: std::sync::OnceLock<Box<[f32; 4096]>> = std::sync::OnceLock::new();
    T.get_or_init(|| {
        let mut s = 0x1234_5678_9abc_def0u64;
        let mut next = || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            ((s >> 11) as f64 + 0.5) / (1u64 << 53) as f64
        };
        Box::new(std::array::from_fn(|_| {
            let (a, b) = (next(), next());
            ((-2.0 * a.ln()).sqrt() * (std::f64::consts::TAU * b).cos()) as f32
        }))
    })
}

#[inline]
fn mix(mut x: u64) -> u64 {
    x = (x ^ (x >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    x = (x ^ (x >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    x ^ (x >> 31)
}

/// Gaussian blur (separable, radius 3σ) then additive Gaussian noise, in place on RGB8.
pub fn post_process(
    img: &mut [u8],
    w: usize,
    h: usize,
    blur_sigma: f32,
    noise_sigma: f32,
    seed: u64,
) {
    if blur_sigma > 0.05 {
        blur_rgb(img, w, h, blur_sigma);
    }
    if noise_sigma > 0.0 {
        let table = noise_table(noise_sigma);
        img.par_chunks_mut(w * 3)
            .enumerate()
            .for_each(|(y, row)| noise_row(row, y, &table, seed));
    }
}

/// The noise table of one frame: standard normal samples times `sigma`, rounded to grey
/// levels (adding a rounded value to an 8-bit pixel equals rounding the noisy value).
pub fn noise_table(sigma: f32) -> Box<[i16; 4096]> {
    let g = gauss_table();
    Box::new(std::array::from_fn(|i| {
        (g[i] * sigma).round().clamp(-255.0, 255.0) as i16
    }))
}

/// Adds the sensor noise of image row `y` (a function of seed and pixel index only).
#[inline]
pub fn noise_row(row: &mut [u8], y: usize, table: &[i16; 4096], seed: u64) {
    let seed = mix(seed.wrapping_add(0x9E37_79B9_7F4A_7C15));
    let w = row.len() / 3;
    for (x, px) in row.chunks_exact_mut(3).enumerate() {
        let r = mix(seed ^ ((y * w + x) as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15));
        for (c, v) in px.iter_mut().enumerate() {
            let n = table[((r >> (12 * c)) & 4095) as usize];
            *v = (*v as i16 + n).clamp(0, 255) as u8;
        }
    }
}

fn blur_rgb(img: &mut [u8], w: usize, h: usize, sigma: f32) {
    let r = (3.0 * sigma).ceil() as isize;
    let k: Vec<f32> = (-r..=r)
        .map(|i| (-(i * i) as f32 / (2.0 * sigma * sigma)).exp())
        .collect();
    let sum: f32 = k.iter().sum();
    let k: Vec<f32> = k.iter().map(|v| v / sum).collect();
    let src: Vec<f32> = img.iter().map(|&v| v as f32).collect();
    let mut tmp = vec![0f32; src.len()];
    // Horizontal then vertical, clamping at the borders.
    tmp.par_chunks_mut(w * 3).enumerate().for_each(|(y, row)| {
        for x in 0..w {
            for c in 0..3 {
                let mut a = 0.0;
                for (j, kv) in k.iter().enumerate() {
                    let xx = (x as isize + j as isize - r).clamp(0, w as isize - 1) as usize;
                    a += kv * src[(y * w + xx) * 3 + c];
                }
                row[3 * x + c] = a;
            }
        }
    });
    img.par_chunks_mut(w * 3).enumerate().for_each(|(y, row)| {
        for x in 0..w {
            for c in 0..3 {
                let mut a = 0.0;
                for (j, kv) in k.iter().enumerate() {
                    let yy = (y as isize + j as isize - r).clamp(0, h as isize - 1) as usize;
                    a += kv * tmp[(yy * w + x) * 3 + c];
                }
                row[3 * x + c] = (a + 0.5).clamp(0.0, 255.0) as u8;
            }
        }
    });
}
