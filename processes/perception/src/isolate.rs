//! Object isolation, the paper's denoising (IV-A, Fig. 2(b)): the table is the dominant plane of
//! the organised cloud, found by RANSAC and refined by orthogonal distance regression (total
//! least squares); what stands on it is split into connected clusters on the pixel grid; the
//! largest cluster that touches the table is the object, cleaned of stereo outliers by the
//! quartile-range rule. The result is C^G.
//!
//! The quartile rule runs on the chosen cluster rather than on everything above the table: on a
//! residual holding several objects it would cut real surfaces, while on one object it removes
//! what it is meant to remove, the flying pixels at depth edges.

use crate::geometry::{Moments, SplitMix, symmetric_eigen3};
use crate::object::{ObjectCloud, Plane};
use glam::Vec3;
use serde::Deserialize;

/// Tuning of [`isolate`]; every field has a default that works for a table 0.5-1.5 m from the
/// camera.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct IsolationParams {
    /// RANSAC plane hypotheses.
    pub ransac_iterations: u32,
    /// Points each hypothesis is scored on (a fixed random subsample of the valid points).
    pub ransac_sample: usize,
    /// Largest distance of a table point from the plane (m).
    pub plane_tolerance_m: f32,
    /// The up direction of the cloud's frame (torso: +z); the table normal must be within
    /// `max_tilt_deg` of it. `None` accepts any plane.
    pub up: Option<[f32; 3]>,
    /// Largest angle between the table normal and `up` (degrees).
    pub max_tilt_deg: f32,
    /// Smallest share of the valid points on the table for it to count as one.
    pub min_table_fraction: f32,
    /// Lowest height above the table of an object point (m): below it the point is table.
    pub min_height_m: f32,
    /// Highest object point above the table (m): above it, walls, people, the robot.
    pub max_height_m: f32,
    /// Neighbouring pixels closer than this in 3-D belong to one cluster (m).
    pub cluster_gap_m: f32,
    /// A cluster stands on the table when its lowest point is at most this high (m): generous,
    /// since stereo loses the bottom rim and a camera high above sees little of the sides.
    pub contact_m: f32,
    /// Fewer points than this is no object.
    pub min_object_points: usize,
    /// Quartile-range factor: points beyond `Q1 − k·IQR` or `Q3 + k·IQR` on any axis are
    /// outliers.
    pub iqr_k: f32,
    /// RANSAC seed (the result is deterministic for a seed).
    pub seed: u64,
}

impl Default for IsolationParams {
    fn default() -> Self {
        IsolationParams {
            ransac_iterations: 150,
            ransac_sample: 2048,
            plane_tolerance_m: 0.01,
            up: Some([0.0, 0.0, 1.0]),
            max_tilt_deg: 35.0,
            min_table_fraction: 0.05,
            min_height_m: 0.012,
            max_height_m: 0.6,
            cluster_gap_m: 0.02,
            contact_m: 0.1,
            min_object_points: 150,
            iqr_k: 1.5,
            seed: 0x7AB1E,
        }
    }
}

/// Why no object was isolated.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum IsolationFailure {
    /// The cloud has no (or too few) valid points.
    #[error("the cloud has {valid} valid points, too few for a table")]
    NoPoints {
        /// Points with depth.
        valid: usize,
    },
    /// No plane holds enough points within the allowed tilt.
    #[error("no table in view: the best plane holds {inliers} of {valid} points")]
    NoTable {
        /// Points on the best plane found.
        inliers: usize,
        /// Points with depth.
        valid: usize,
    },
    /// Nothing large enough stands on the table.
    #[error(
        "no object on the table ({clusters} clusters, the largest standing one has {largest} points)"
    )]
    NoObject {
        /// Clusters above the table.
        clusters: usize,
        /// Points of the largest cluster standing on the table.
        largest: usize,
    },
}

/// What [`isolate`] found besides the object.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IsolationStats {
    /// Points with depth.
    pub valid_points: usize,
    /// Points on the table plane.
    pub table_points: usize,
    /// Clusters standing above the table.
    pub clusters: usize,
    /// Points the quartile rule removed from the object.
    pub outliers: usize,
}

/// The object and the figures of its isolation.
#[derive(Debug, Clone, PartialEq)]
pub struct Isolation {
    /// C^G.
    pub object: ObjectCloud,
    /// Counts along the way.
    pub stats: IsolationStats,
}

/// Reusable buffers of [`isolate`].
#[derive(Debug, Default)]
pub struct IsolationScratch {
    valid: Vec<u32>,
    sample: Vec<Vec3>,
    label: Vec<u32>,
    parent: Vec<u32>,
    sizes: Vec<u32>,
    lowest: Vec<f32>,
    values: Vec<f32>,
}

/// Isolates the object in an organised cloud of `width x height` points (NaN = no depth), in a
/// frame whose up direction is `params.up`; `viewpoint` is the camera's position in that frame
/// (it orients the table normal).
pub fn isolate(
    points: &[Vec3],
    width: usize,
    height: usize,
    viewpoint: Vec3,
    params: &IsolationParams,
    scratch: &mut IsolationScratch,
) -> Result<Isolation, IsolationFailure> {
    debug_assert_eq!(points.len(), width * height);
    scratch.valid.clear();
    scratch.valid.extend(
        points
            .iter()
            .enumerate()
            .filter(|(_, p)| p.is_finite())
            .map(|(i, _)| i as u32),
    );
    let valid = scratch.valid.len();
    if valid < params.min_object_points.max(3) * 2 {
        return Err(IsolationFailure::NoPoints { valid });
    }
    let table = fit_table(points, viewpoint, params, scratch)?;
    let (table, table_points, frame) = table;

    // Candidates: above the table, under the height limit, over the table's footprint.
    const NONE: u32 = u32::MAX;
    scratch.label.clear();
    scratch.label.resize(points.len(), NONE);
    let mut candidates = 0usize;
    for &i in &scratch.valid {
        let p = points[i as usize];
        let h = table.height(p);
        if h > params.min_height_m && h < params.max_height_m && frame.covers(p) {
            scratch.label[i as usize] = i;
            candidates += 1;
        }
    }
    if candidates < params.min_object_points {
        return Err(IsolationFailure::NoObject {
            clusters: 0,
            largest: candidates,
        });
    }

    // Connected components on the pixel grid (union-find; neighbours up to two pixels away so a
    // single missing disparity does not split a surface).
    let parent = &mut scratch.parent;
    parent.clear();
    parent.extend(0..points.len() as u32);
    let gap2 = params.cluster_gap_m * params.cluster_gap_m;
    let offsets: [(isize, isize); 6] = [(1, 0), (2, 0), (-1, 1), (0, 1), (1, 1), (0, 2)];
    for y in 0..height {
        for x in 0..width {
            let i = y * width + x;
            if scratch.label[i] == NONE {
                continue;
            }
            for &(dx, dy) in &offsets {
                let (nx, ny) = (x as isize + dx, y + dy as usize);
                if nx < 0 || nx as usize >= width || ny >= height {
                    continue;
                }
                let j = ny * width + nx as usize;
                if scratch.label[j] != NONE && points[i].distance_squared(points[j]) < gap2 {
                    union(parent, i as u32, j as u32);
                }
            }
        }
    }
    // Cluster sizes and lowest points, by root.
    scratch.sizes.clear();
    scratch.sizes.resize(points.len(), 0);
    scratch.lowest.clear();
    scratch.lowest.resize(points.len(), f32::INFINITY);
    for &i in &scratch.valid {
        if scratch.label[i as usize] == NONE {
            continue;
        }
        let r = find(parent, i) as usize;
        scratch.sizes[r] += 1;
        scratch.lowest[r] = scratch.lowest[r].min(table.height(points[i as usize]));
    }
    let roots = || (0..points.len()).filter(|&r| scratch.sizes[r] > 0);
    let clusters = roots().count();
    let best = roots()
        .filter(|&r| scratch.lowest[r] <= params.contact_m)
        .map(|r| (scratch.sizes[r], r as u32))
        .max();
    let Some((size, root)) = best else {
        return Err(IsolationFailure::NoObject {
            clusters,
            largest: 0,
        });
    };
    if (size as usize) < params.min_object_points {
        return Err(IsolationFailure::NoObject {
            clusters,
            largest: size as usize,
        });
    }

    let mut object = ObjectCloud {
        points: Vec::with_capacity(size as usize),
        pixels: Vec::with_capacity(size as usize),
        width: width as u32,
        height: height as u32,
        table,
    };
    for &i in &scratch.valid {
        if scratch.label[i as usize] != NONE && find(parent, i) == root {
            object.points.push(points[i as usize]);
            object.pixels.push(i);
        }
    }
    let before = object.points.len();
    remove_quartile_outliers(&mut object, &frame, params.iqr_k, &mut scratch.values);
    let outliers = before - object.points.len();
    if object.points.len() < params.min_object_points {
        return Err(IsolationFailure::NoObject {
            clusters,
            largest: object.points.len(),
        });
    }
    Ok(Isolation {
        object,
        stats: IsolationStats {
            valid_points: valid,
            table_points,
            clusters,
            outliers,
        },
    })
}

/// The table's in-plane axes and the rectangle its points cover.
#[derive(Debug, Clone, Copy)]
struct TableFrame {
    origin: Vec3,
    u: Vec3,
    v: Vec3,
    min: [f32; 2],
    max: [f32; 2],
}

impl TableFrame {
    fn coords(&self, p: Vec3) -> [f32; 2] {
        let d = p - self.origin;
        [d.dot(self.u), d.dot(self.v)]
    }

    fn covers(&self, p: Vec3) -> bool {
        let c = self.coords(p);
        c[0] >= self.min[0] && c[0] <= self.max[0] && c[1] >= self.min[1] && c[1] <= self.max[1]
    }
}

/// RANSAC on a subsample, then total least squares on all points within the tolerance, twice.
fn fit_table(
    points: &[Vec3],
    viewpoint: Vec3,
    params: &IsolationParams,
    scratch: &mut IsolationScratch,
) -> Result<(Plane, usize, TableFrame), IsolationFailure> {
    let valid = scratch.valid.len();
    let mut rng = SplitMix::new(params.seed);
    scratch.sample.clear();
    for _ in 0..params.ransac_sample.min(valid) {
        scratch
            .sample
            .push(points[scratch.valid[rng.below(valid)] as usize]);
    }
    let up = params
        .up
        .map(|u| Vec3::from_array(u).normalize_or_zero())
        .filter(|u| *u != Vec3::ZERO);
    let min_cos = params.max_tilt_deg.to_radians().cos();
    let tol = params.plane_tolerance_m;
    let sample = &scratch.sample;
    let mut best: Option<(usize, Plane)> = None;
    for _ in 0..params.ransac_iterations {
        let a = sample[rng.below(sample.len())];
        let b = sample[rng.below(sample.len())];
        let c = sample[rng.below(sample.len())];
        let n = (b - a).cross(c - a);
        let len = n.length();
        if len < 1e-6 {
            continue;
        }
        let mut n = n / len;
        if let Some(up) = up {
            if n.dot(up) < 0.0 {
                n = -n;
            }
            if n.dot(up) < min_cos {
                continue;
            }
        }
        let plane = Plane {
            normal: n,
            offset: -n.dot(a),
        };
        let inliers = sample
            .iter()
            .filter(|&&p| plane.height(p).abs() < tol)
            .count();
        if best.is_none_or(|(k, _)| inliers > k) {
            best = Some((inliers, plane));
        }
    }
    let Some((_, mut plane)) = best else {
        return Err(IsolationFailure::NoTable { inliers: 0, valid });
    };
    let mut inliers = 0;
    for _ in 0..2 {
        let mut m = Moments::about(-plane.normal * plane.offset);
        for &i in &scratch.valid {
            let p = points[i as usize];
            if plane.height(p).abs() < tol {
                m.add(p);
            }
        }
        inliers = m.count();
        let (Some(mean), Some(cov)) = (m.mean(), m.covariance()) else {
            break;
        };
        if inliers < 3 {
            break;
        }
        let (_, axes) = symmetric_eigen3(cov);
        let n = axes[0];
        plane = Plane {
            normal: n,
            offset: -n.dot(mean),
        };
    }
    // Orient the normal towards the camera (up out of the table).
    if plane.height(viewpoint) < 0.0 {
        plane = Plane {
            normal: -plane.normal,
            offset: -plane.offset,
        };
    }
    let tilted = up.is_some_and(|u| plane.normal.dot(u) < min_cos);
    if tilted || (inliers as f32) < params.min_table_fraction * valid as f32 {
        return Err(IsolationFailure::NoTable { inliers, valid });
    }
    // The footprint: the rectangle of the table points in the plane's axes.
    let origin = -plane.normal * plane.offset;
    let u = plane.normal.any_orthonormal_vector();
    let v = plane.normal.cross(u);
    let mut frame = TableFrame {
        origin,
        u,
        v,
        min: [f32::INFINITY; 2],
        max: [f32::NEG_INFINITY; 2],
    };
    for &i in &scratch.valid {
        let p = points[i as usize];
        if plane.height(p).abs() < tol {
            let c = frame.coords(p);
            for ((lo, hi), v) in frame.min.iter_mut().zip(frame.max.iter_mut()).zip(c) {
                *lo = lo.min(v);
                *hi = hi.max(v);
            }
        }
    }
    Ok((plane, inliers, frame))
}

/// Drops the points outside `[Q1 − k·IQR, Q3 + k·IQR]` along either table axis or the height.
fn remove_quartile_outliers(
    object: &mut ObjectCloud,
    frame: &TableFrame,
    k: f32,
    values: &mut Vec<f32>,
) {
    let table = object.table;
    let coord = |p: Vec3, axis: usize| match axis {
        0 | 1 => frame.coords(p)[axis],
        _ => table.height(p),
    };
    let mut bounds = [(f32::NEG_INFINITY, f32::INFINITY); 3];
    for (axis, b) in bounds.iter_mut().enumerate() {
        values.clear();
        values.extend(object.points.iter().map(|&p| coord(p, axis)));
        let (q1, q3) = quartiles(values);
        let iqr = q3 - q1;
        *b = (q1 - k * iqr, q3 + k * iqr);
    }
    let keep = |p: Vec3| (0..3).all(|a| (bounds[a].0..=bounds[a].1).contains(&coord(p, a)));
    let mut w = 0;
    for r in 0..object.points.len() {
        if keep(object.points[r]) {
            object.points[w] = object.points[r];
            object.pixels[w] = object.pixels[r];
            w += 1;
        }
    }
    object.points.truncate(w);
    object.pixels.truncate(w);
}

/// First and third quartiles (nearest rank) of a non-empty slice; reorders it.
fn quartiles(v: &mut [f32]) -> (f32, f32) {
    let n = v.len();
    let i1 = n / 4;
    let i3 = (3 * n / 4).min(n - 1);
    let q1 = *v.select_nth_unstable_by(i1, f32::total_cmp).1;
    let q3 = *v.select_nth_unstable_by(i3, f32::total_cmp).1;
    (q1, q3)
}

fn find(parent: &mut [u32], mut i: u32) -> u32 {
    while parent[i as usize] != i {
        let p = parent[i as usize];
        parent[i as usize] = parent[p as usize];
        i = p;
    }
    i
}

fn union(parent: &mut [u32], a: u32, b: u32) {
    let (ra, rb) = (find(parent, a), find(parent, b));
    if ra != rb {
        // The smaller index becomes the root: deterministic whatever the visiting order.
        let (lo, hi) = if ra < rb { (ra, rb) } else { (rb, ra) };
        parent[hi as usize] = lo;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 160x120 organised cloud seen from above: a table at z = 0.7 (torso), a box on it, a
    /// smaller box elsewhere, the floor beyond the table, and a few flying pixels.
    fn scene() -> (Vec<Vec3>, usize, usize) {
        let (w, h) = (160usize, 120usize);
        let mut pts = vec![Vec3::NAN; w * h];
        let mut rng = SplitMix::new(3);
        for y in 0..h {
            for x in 0..w {
                let (px, py) = (0.3 + x as f32 * 0.005, -0.3 + y as f32 * 0.005);
                let noise = (rng.below(1000) as f32 / 1000.0 - 0.5) * 0.004;
                let mut z = if x < 140 { 0.7 } else { 0.0 };
                if (40..80).contains(&x) && (30..70).contains(&y) {
                    z = 0.78; // the object: 20 x 20 x 8 cm
                }
                if (100..108).contains(&x) && (90..98).contains(&y) {
                    z = 0.75; // a small box
                }
                pts[y * w + x] = Vec3::new(px, py, z + noise);
            }
        }
        // Flying pixels above the object's edge.
        pts[50 * w + 81] = Vec3::new(0.3 + 81.0 * 0.005, -0.3 + 50.0 * 0.005, 0.8);
        (pts, w, h)
    }

    #[test]
    fn finds_the_table_and_the_largest_standing_object() {
        let (pts, w, h) = scene();
        let iso = isolate(
            &pts,
            w,
            h,
            Vec3::new(0.2, 0.0, 1.5),
            &IsolationParams::default(),
            &mut IsolationScratch::default(),
        )
        .unwrap();
        let t = iso.object.table;
        assert!(t.normal.z > 0.999, "{t:?}");
        assert!((t.height(Vec3::new(0.5, 0.0, 0.7))).abs() < 0.003);
        // The box top (40 x 40 px) only: the small box and the flying pixel are the others.
        assert_eq!(iso.stats.clusters, 3);
        assert_eq!(iso.object.points.len(), 1600);
        assert!(iso.object.points.iter().all(|p| (p.z - 0.78).abs() < 0.01));
        let (x, y) = (
            iso.object.pixels[0] as usize % w,
            iso.object.pixels[0] as usize / w,
        );
        assert!((40..80).contains(&x) && (30..70).contains(&y));
    }

    #[test]
    fn the_quartile_rule_drops_a_flying_pixel() {
        let (mut pts, w, h) = scene();
        // A spike connected to the object but far above it.
        pts[50 * w + 60] = Vec3::new(0.6, -0.05, 0.795);
        pts[51 * w + 60] = Vec3::new(0.6, -0.045, 0.81);
        let iso = isolate(
            &pts,
            w,
            h,
            Vec3::new(0.2, 0.0, 1.5),
            &IsolationParams::default(),
            &mut IsolationScratch::default(),
        )
        .unwrap();
        assert!(iso.object.points.iter().all(|p| p.z < 0.79));
        assert_eq!(iso.stats.outliers, 2);
    }

    #[test]
    fn empty_tilted_and_bare_clouds_say_why() {
        let mut s = IsolationScratch::default();
        let p = IsolationParams::default();
        let v = Vec3::new(0.0, 0.0, 2.0);
        let nan = vec![Vec3::NAN; 64 * 48];
        assert!(matches!(
            isolate(&nan, 64, 48, v, &p, &mut s),
            Err(IsolationFailure::NoPoints { valid: 0 })
        ));
        // A wall (plane x = 1) only: no table within 35° of up.
        let wall: Vec<Vec3> = (0..64 * 48)
            .map(|i| Vec3::new(1.0, (i % 64) as f32 * 0.01, (i / 64) as f32 * 0.01))
            .collect();
        assert!(matches!(
            isolate(&wall, 64, 48, v, &p, &mut s),
            Err(IsolationFailure::NoTable { .. })
        ));
        // A bare table.
        let table: Vec<Vec3> = (0..64 * 48)
            .map(|i| Vec3::new((i % 64) as f32 * 0.01, (i / 64) as f32 * 0.01, 0.7))
            .collect();
        assert!(matches!(
            isolate(&table, 64, 48, v, &p, &mut s),
            Err(IsolationFailure::NoObject { .. })
        ));
    }
}
