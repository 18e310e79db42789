//! The object's parameter vector (paper IV-B, first stage): shape statistics of C^G in metric
//! units (size tells a can from a bottle), computed in the estimated object frame
//! ([`super::orientation`]) so they do not depend on the object's yaw.
//!
//! Fields ([`DESCRIPTOR_FIELDS`], in order):
//!
//! | field | meaning |
//! |---|---|
//! | `height_top_m` | 98th percentile of the height above the table |
//! | `height_centroid_m` | height of the centroid above the table |
//! | `extent_x_m`, `extent_y_m` | 2nd–98th percentile range along the frame's x (major horizontal axis) and y |
//! | `sigma1_m` … `sigma3_m` | square roots of the 3-D covariance eigenvalues, largest first |
//! | `ratio_sigma2_sigma1`, `ratio_sigma3_sigma1` | their ratios |
//! | `footprint_fill` | occupied 1 cm cells of the footprint over the cells of its x–y box |
//! | `box_fill` | occupied 1 cm voxels over the voxels of the box (table to top) |
//! | `spread_low_m`, `spread_mid_m`, `spread_high_m` | RMS horizontal distance to the vertical line through the centroid, in the lower, middle and upper third of the height |
//! | `curvature_mean`, `curvature_std`, `curvature_p90` | surface variation λ3/(λ1+λ2+λ3) of local planes (2.5 cm neighbourhoods) at sampled points |
//! | `horizontal_surface_fraction` | fraction of those local planes facing up (\|n·up\| > 0.9) |
//! | `mask_eccentricity` | eccentricity of the pixel mask (image moments) |
//! | `aspect_height_extent` | `height_top_m` over the larger horizontal extent |
//! | `footprint_anisotropy` | (λ1−λ2)/(λ1+λ2) of the footprint's covariance |

use super::cloud::PreparedCloud;
use super::orientation::ObjectFrame;
use crate::geometry::{mean_covariance, quantile, sym_eigen3};
use glam::Vec3;

/// Length of the descriptor.
pub const DESCRIPTOR_LEN: usize = 21;

/// Names of the descriptor's fields, in order.
pub const DESCRIPTOR_FIELDS: [&str; DESCRIPTOR_LEN] = [
    "height_top_m",
    "height_centroid_m",
    "extent_x_m",
    "extent_y_m",
    "sigma1_m",
    "sigma2_m",
    "sigma3_m",
    "ratio_sigma2_sigma1",
    "ratio_sigma3_sigma1",
    "footprint_fill",
    "box_fill",
    "spread_low_m",
    "spread_mid_m",
    "spread_high_m",
    "curvature_mean",
    "curvature_std",
    "curvature_p90",
    "horizontal_surface_fraction",
    "mask_eccentricity",
    "aspect_height_extent",
    "footprint_anisotropy",
];

/// Cell size of the fill statistics (m).
const CELL_M: f32 = 0.01;
/// Neighbourhood radius of the curvature statistics (m).
const CURVATURE_RADIUS_M: f32 = 0.025;
/// Local planes sampled for the curvature statistics.
const CURVATURE_SAMPLES: usize = 48;

/// The object descriptor: [`DESCRIPTOR_FIELDS`] in order.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Descriptor(pub [f32; DESCRIPTOR_LEN]);

impl Descriptor {
    /// The values as f64 (the classifier's input).
    pub fn to_f64(&self) -> [f64; DESCRIPTOR_LEN] {
        self.0.map(|v| v as f64)
    }
}

/// The descriptor of a prepared C^G in its estimated frame; `viewpoint` orients local normals.
pub fn describe(cloud: &PreparedCloud, frame: &ObjectFrame, viewpoint: Vec3) -> Descriptor {
    let pts = &cloud.points;
    let table = &cloud.table;
    let up = table.normal;
    let local: Vec<Vec3> = pts.iter().map(|&p| frame.to_object(p)).collect();
    let mut heights: Vec<f32> = pts.iter().map(|&p| table.height(p)).collect();
    let top = quantile(&mut heights, 0.98).max(1e-3);
    let h_centroid = table.height(frame.origin);
    let mut xs: Vec<f32> = local.iter().map(|p| p.x).collect();
    let mut ys: Vec<f32> = local.iter().map(|p| p.y).collect();
    let (x0, x1) = (quantile(&mut xs, 0.02), quantile(&mut xs, 0.98));
    let (y0, y1) = (quantile(&mut ys, 0.02), quantile(&mut ys, 0.98));
    let (ex, ey) = ((x1 - x0).max(1e-3), (y1 - y0).max(1e-3));

    let (_, cov) = mean_covariance(pts.iter().copied());
    let e = sym_eigen3(cov);
    let s = e.values.map(|v| v.max(0.0).sqrt() as f32);
    let (s1, s2, s3) = (s[2].max(1e-6), s[1], s[0]);

    // Occupancy of the footprint and of the box.
    let cell = |v: f32, lo: f32| ((v - lo) / CELL_M).floor() as i32;
    let mut cells3: Vec<(i32, i32, i32)> = local
        .iter()
        .zip(pts)
        .filter(|(p, _)| p.x >= x0 && p.x <= x1 && p.y >= y0 && p.y <= y1)
        .map(|(p, &q)| (cell(p.x, x0), cell(p.y, y0), cell(table.height(q), 0.0)))
        .collect();
    cells3.sort_unstable();
    cells3.dedup();
    let mut cells2: Vec<(i32, i32)> = cells3.iter().map(|&(i, j, _)| (i, j)).collect();
    cells2.dedup();
    let nx = (ex / CELL_M).ceil().max(1.0);
    let ny = (ey / CELL_M).ceil().max(1.0);
    let nz = (top / CELL_M).ceil().max(1.0);
    let footprint_fill = cells2.len() as f32 / (nx * ny);
    let box_fill = cells3.len() as f32 / (nx * ny * nz);

    // Horizontal spread per third of the height.
    let mut spread = [(0.0f64, 0usize); 3];
    for (p, &q) in local.iter().zip(pts) {
        let band = ((table.height(q) / top * 3.0).floor().clamp(0.0, 2.0)) as usize;
        spread[band].0 += (p.x * p.x + p.y * p.y) as f64;
        spread[band].1 += 1;
    }
    let spread = spread.map(|(s, n)| {
        if n > 0 {
            (s / n as f64).sqrt() as f32
        } else {
            0.0
        }
    });

    // Curvature: local planes at evenly spaced points.
    let step = pts.len().div_ceil(CURVATURE_SAMPLES).max(1);
    let mut variations = Vec::with_capacity(CURVATURE_SAMPLES);
    let mut facing_up = 0usize;
    for &p in pts.iter().step_by(step) {
        if let Some(lp) = cloud.local_plane(p, CURVATURE_RADIUS_M, viewpoint) {
            variations.push(lp.variation);
            if lp.normal.dot(up).abs() > 0.9 {
                facing_up += 1;
            }
        }
    }
    let nv = variations.len().max(1) as f32;
    let c_mean = variations.iter().sum::<f32>() / nv;
    let c_std = (variations.iter().map(|v| (v - c_mean).powi(2)).sum::<f32>() / nv).sqrt();
    let c_p90 = if variations.is_empty() {
        0.0
    } else {
        quantile(&mut variations, 0.9)
    };

    Descriptor([
        top,
        h_centroid,
        ex,
        ey,
        s1,
        s2,
        s3,
        s2 / s1,
        s3 / s1,
        footprint_fill,
        box_fill,
        spread[0],
        spread[1],
        spread[2],
        c_mean,
        c_std,
        c_p90,
        facing_up as f32 / nv,
        frame.moments.eccentricity,
        top / ex.max(ey),
        frame.anisotropy,
    ])
}
