//! Object isolation, the paper's denoising (IV-A, Fig. 2(b)): the table is the highest large
//! horizontal plane of the organised cloud, found by RANSAC and refined by orthogonal distance
//! regression (total least squares); what stands on it is split into connected clusters on the
//! pixel grid; the largest cluster that touches the table is the object, cleaned of stereo
//! outliers by the quartile-range rule. The result is C^G.
//!
//! The table is not simply the dominant plane: a camera looking down at a small table sees more
//! floor than table, and the floor's plane would make the table's front face "the object". So
//! RANSAC runs again on what each plane leaves, and among the near-horizontal planes holding a
//! fair share of the dominant one's points the one nearest below the camera is the table.
//!
//! The quartile rule runs on the chosen cluster rather than on everything above the table: on a
//! residual holding several objects it would cut real surfaces, while on one object it removes
//! what it is meant to remove, the flying pixels at depth edges.
//!
//! Cost: one pass over the cloud for the valid points, RANSAC on a fixed subsample, the total
//! least squares on a strided subsample, one pass over the valid points for the table and the
//! candidates, and union-find over the candidates only.

use crate::geometry::{Moments, SplitMix, symmetric_eigen3};
use crate::object::{ObjectCloud, Plane};
use glam::Vec3;
use serde::Deserialize;

/// Tuning of [`isolate`]; every field has a default that works for a table 0.5-1.5 m from the
/// camera.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct IsolationParams {
    /// RANSAC plane hypotheses per plane searched.
    pub ransac_iterations: u32,
    /// Points each hypothesis is scored on (a fixed random subsample of the valid points).
    pub ransac_sample: usize,
    /// Planes searched for the table (each on what the previous ones left).
    pub max_planes: u32,
    /// A plane above the dominant one is the table when it holds at least this share of the
    /// dominant plane's points (a floor seen past a small table outweighs the table).
    pub min_support_ratio: f32,
    /// Points the total least squares is fitted on (a strided subsample of the plane's points).
    pub refine_sample: usize,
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
            max_planes: 3,
            min_support_ratio: 0.2,
            refine_sample: 4096,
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

const NONE: u32 = u32::MAX;

/// Reusable buffers of [`isolate`].
#[derive(Debug, Default)]
pub struct IsolationScratch {
    /// The RANSAC sample, then what the planes found so far leave of it.
    rest: Sample,
    /// Candidate pixels (raster order) and their heights above the table.
    candidates: Vec<u32>,
    heights: Vec<f32>,
    /// Per pixel: its candidate index, or `NONE`. All `NONE` between calls.
    slot: Vec<u32>,
    /// Union-find over candidate indices, then sizes and lowest heights by root.
    parent: Vec<u32>,
    sizes: Vec<u32>,
    lowest: Vec<f32>,
    values: Vec<f32>,
}

/// Isolates the object in an organised cloud of `width x height` points (NaN = no depth), in a
/// frame whose up direction is `params.up`; `viewpoint` is the camera's position in that frame
/// (it orients the table normal and tells which plane is highest).
pub fn isolate(
    points: &[Vec3],
    width: usize,
    height: usize,
    viewpoint: Vec3,
    params: &IsolationParams,
    scratch: &mut IsolationScratch,
) -> Result<Isolation, IsolationFailure> {
    debug_assert_eq!(points.len(), width * height);
    let (table, frame) = fit_table(points, width, viewpoint, params, scratch)?;

    // One pass: valid points, table points and candidates (above the table, under the height
    // limit).
    let tol = params.plane_tolerance_m;
    let mut table_points = 0usize;
    let mut valid = 0usize;
    scratch.candidates.clear();
    scratch.heights.clear();
    for (i, &p) in points.iter().enumerate() {
        valid += p.is_finite() as usize;
        // NaN fails both tests.
        let h = table.height(p);
        if h.abs() < tol {
            table_points += 1;
        } else if h > params.min_height_m && h < params.max_height_m {
            scratch.candidates.push(i as u32);
            scratch.heights.push(h);
        }
    }
    if (table_points as f32) < params.min_table_fraction * valid as f32 {
        return Err(IsolationFailure::NoTable {
            inliers: table_points,
            valid,
        });
    }
    // ... over the table's footprint.
    let mut kept = 0;
    for k in 0..scratch.candidates.len() {
        let i = scratch.candidates[k];
        if frame.covers(points[i as usize]) {
            scratch.candidates[kept] = i;
            scratch.heights[kept] = scratch.heights[k];
            kept += 1;
        }
    }
    scratch.candidates.truncate(kept);
    scratch.heights.truncate(kept);
    if kept < params.min_object_points {
        return Err(IsolationFailure::NoObject {
            clusters: 0,
            largest: kept,
        });
    }

    let (clusters, best) = cluster(points, width, height, params, scratch);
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
    for k in 0..scratch.candidates.len() {
        if find(&mut scratch.parent, k as u32) == root {
            let i = scratch.candidates[k];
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

/// Connected components of the candidates on the pixel grid (union-find; neighbours up to two
/// pixels away so a single missing disparity does not split a surface). Returns the number of
/// clusters and the largest one standing on the table as (size, root candidate index).
fn cluster(
    points: &[Vec3],
    width: usize,
    height: usize,
    params: &IsolationParams,
    s: &mut IsolationScratch,
) -> (usize, Option<(u32, u32)>) {
    if s.slot.len() != points.len() {
        s.slot.clear();
        s.slot.resize(points.len(), NONE);
    }
    for (k, &i) in s.candidates.iter().enumerate() {
        s.slot[i as usize] = k as u32;
    }
    let n = s.candidates.len();
    s.parent.clear();
    s.parent.extend(0..n as u32);
    let gap2 = params.cluster_gap_m * params.cluster_gap_m;
    // Forward neighbours only: each pair is visited once.
    let offsets: [(isize, usize); 6] = [(1, 0), (2, 0), (-1, 1), (0, 1), (1, 1), (0, 2)];
    for k in 0..n {
        let i = s.candidates[k] as usize;
        let (x, y) = (i % width, i / width);
        let p = points[i];
        for &(dx, dy) in &offsets {
            let (nx, ny) = (x as isize + dx, y + dy);
            if nx < 0 || nx as usize >= width || ny >= height {
                continue;
            }
            let j = ny * width + nx as usize;
            let m = s.slot[j];
            if m != NONE && p.distance_squared(points[j]) < gap2 {
                union(&mut s.parent, k as u32, m);
            }
        }
    }
    // The slot grid goes back to all-NONE for the next call.
    for &i in &s.candidates {
        s.slot[i as usize] = NONE;
    }
    s.sizes.clear();
    s.sizes.resize(n, 0);
    s.lowest.clear();
    s.lowest.resize(n, f32::INFINITY);
    for k in 0..n {
        let r = find(&mut s.parent, k as u32) as usize;
        s.sizes[r] += 1;
        s.lowest[r] = s.lowest[r].min(s.heights[k]);
    }
    let mut clusters = 0;
    let mut best: Option<(u32, u32)> = None;
    for r in 0..n {
        if s.sizes[r] == 0 {
            continue;
        }
        clusters += 1;
        // Ties go to the earlier root (raster order): deterministic.
        if s.lowest[r] <= params.contact_m && best.is_none_or(|(size, _)| s.sizes[r] > size) {
            best = Some((s.sizes[r], r as u32));
        }
    }
    (clusters, best)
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
    /// An empty footprint on `plane`.
    fn new(plane: Plane) -> Self {
        let u = plane.normal.any_orthonormal_vector();
        TableFrame {
            origin: -plane.normal * plane.offset,
            u,
            v: plane.normal.cross(u),
            min: [f32::INFINITY; 2],
            max: [f32::NEG_INFINITY; 2],
        }
    }

    #[inline]
    fn coords(&self, p: Vec3) -> [f32; 2] {
        let d = p - self.origin;
        [d.dot(self.u), d.dot(self.v)]
    }

    #[inline]
    fn extend(&mut self, p: Vec3) {
        let [a, b] = self.coords(p);
        self.min = [self.min[0].min(a), self.min[1].min(b)];
        self.max = [self.max[0].max(a), self.max[1].max(b)];
    }

    #[inline]
    fn covers(&self, p: Vec3) -> bool {
        let c = self.coords(p);
        c[0] >= self.min[0] && c[0] <= self.max[0] && c[1] >= self.min[1] && c[1] <= self.max[1]
    }
}

/// Points as three coordinate arrays, so a plane's inliers are counted eight at a time.
#[derive(Debug, Default)]
struct Sample {
    x: Vec<f32>,
    y: Vec<f32>,
    z: Vec<f32>,
}

impl Sample {
    fn clear(&mut self) {
        self.x.clear();
        self.y.clear();
        self.z.clear();
    }

    fn push(&mut self, p: Vec3) {
        self.x.push(p.x);
        self.y.push(p.y);
        self.z.push(p.z);
    }

    fn len(&self) -> usize {
        self.x.len()
    }

    fn get(&self, k: usize) -> Vec3 {
        Vec3::new(self.x[k], self.y[k], self.z[k])
    }

    /// Points within `tol` of `plane`.
    fn inliers(&self, plane: &Plane, tol: f32) -> usize {
        let (n, d) = (plane.normal, plane.offset);
        self.x
            .iter()
            .zip(&self.y)
            .zip(&self.z)
            .map(|((&x, &y), &z)| ((n.x * x + n.y * y + n.z * z + d).abs() < tol) as usize)
            .sum()
    }

    /// Keeps the points farther than `tol` from `plane`.
    fn remove_inliers(&mut self, plane: &Plane, tol: f32) {
        let mut w = 0;
        for k in 0..self.len() {
            if plane.height(self.get(k)).abs() >= tol {
                self.x[w] = self.x[k];
                self.y[w] = self.y[k];
                self.z[w] = self.z[k];
                w += 1;
            }
        }
        self.x.truncate(w);
        self.y.truncate(w);
        self.z.truncate(w);
    }
}

/// Points with depth: counted only for a failure's message, the main pass counts them anyway.
fn count_valid(points: &[Vec3]) -> usize {
    points.iter().filter(|p| p.is_finite()).count()
}

/// The table plane: RANSAC planes on a random subsample of the valid points (each plane on what
/// the previous ones left), the highest near-horizontal one with enough support, refined twice
/// by total least squares on every k-th row's points of it, its normal towards the camera; and
/// the footprint of those points (the table's extent to within k rows).
fn fit_table(
    points: &[Vec3],
    width: usize,
    viewpoint: Vec3,
    params: &IsolationParams,
    scratch: &mut IsolationScratch,
) -> Result<(Plane, TableFrame), IsolationFailure> {
    let n = points.len();
    let mut rng = SplitMix::new(params.seed);
    // Rejection sampling of pixels, bounded: a cloud with under 1/64 of its pixels valid gives
    // a smaller sample.
    let want = params.ransac_sample.max(3);
    let rest = &mut scratch.rest;
    rest.clear();
    let mut draws = want * 64;
    while rest.len() < want && draws > 0 && n > 0 {
        draws -= 1;
        let p = points[rng.below(n)];
        if p.is_finite() {
            rest.push(p);
        }
    }
    let sampled = rest.len();
    if sampled < params.min_object_points.max(3) * 2 {
        return Err(IsolationFailure::NoPoints {
            valid: count_valid(points),
        });
    }
    // Sample counts scaled to the cloud: each sample point stands for n / draws pixels.
    let drawn = want * 64 - draws;
    let estimate = move |support: usize| support * n / drawn.max(1);
    let up = params
        .up
        .map(|u| Vec3::from_array(u).normalize_or_zero())
        .filter(|u| *u != Vec3::ZERO);
    let min_cos = params.max_tilt_deg.to_radians().cos();
    let tol = params.plane_tolerance_m;
    let min_support = (params.min_table_fraction * sampled as f32).ceil() as usize;

    // Sequential RANSAC: (support, plane oriented towards the camera) of each plane found.
    let mut planes: Vec<(usize, Plane)> = Vec::with_capacity(params.max_planes as usize);
    for _ in 0..params.max_planes.max(1) {
        let Some((support, plane)) = ransac(rest, up, min_cos, tol, params, &mut rng) else {
            break;
        };
        if support < min_support.max(3) {
            break;
        }
        planes.push((support, towards(plane, viewpoint)));
        rest.remove_inliers(&plane, tol);
    }
    let dominant = planes.iter().map(|&(k, _)| k).max().unwrap_or(0);
    // Nearest below the camera among those with a fair share of the dominant plane's support.
    let chosen = planes
        .iter()
        .filter(|(k, p)| {
            *k as f32 >= params.min_support_ratio * dominant as f32 && p.height(viewpoint) > 0.0
        })
        .min_by(|a, b| a.1.height(viewpoint).total_cmp(&b.1.height(viewpoint)));
    let Some(&(support, mut plane)) = chosen else {
        let inliers = estimate(dominant);
        return Err(IsolationFailure::NoTable {
            inliers,
            valid: count_valid(points),
        });
    };

    // Every k-th row (whole rows: a pixel stride would still touch every cache line), about
    // `refine_sample` of the plane's points.
    let row_stride = (estimate(support) / params.refine_sample.max(1)).max(1);
    let rows = || points.chunks(width.max(1)).step_by(row_stride).flatten();
    for _ in 0..2 {
        let mut m = Moments::about(-plane.normal * plane.offset);
        for &p in rows() {
            if plane.height(p).abs() < tol {
                m.add(p);
            }
        }
        let (Some(mean), Some(cov)) = (m.mean(), m.covariance()) else {
            break;
        };
        if m.count() < 3 {
            break;
        }
        let (_, axes) = symmetric_eigen3(cov);
        let n = axes[0];
        plane = towards(
            Plane {
                normal: n,
                offset: -n.dot(mean),
            },
            viewpoint,
        );
    }
    if up.is_some_and(|u| plane.normal.dot(u) < min_cos) {
        let inliers = estimate(support);
        return Err(IsolationFailure::NoTable {
            inliers,
            valid: count_valid(points),
        });
    }
    let mut frame = TableFrame::new(plane);
    for &p in rows() {
        if plane.height(p).abs() < tol {
            frame.extend(p);
        }
    }
    Ok((plane, frame))
}

/// The best three-point plane on `sample` (normal within the tilt of `up`), as (inliers on the
/// sample, plane): at most `params.ransac_iterations` hypotheses, fewer once the best one's
/// inlier share makes a better plane unlikely to be missed (p = 0.999).
fn ransac(
    sample: &Sample,
    up: Option<Vec3>,
    min_cos: f32,
    tol: f32,
    params: &IsolationParams,
    rng: &mut SplitMix,
) -> Option<(usize, Plane)> {
    let len = sample.len();
    if len < 3 {
        return None;
    }
    let mut best: Option<(usize, Plane)> = None;
    let mut needed = params.ransac_iterations;
    let mut k = 0;
    while k < needed {
        k += 1;
        let a = sample.get(rng.below(len));
        let b = sample.get(rng.below(len));
        let c = sample.get(rng.below(len));
        let n = (b - a).cross(c - a);
        let norm = n.length();
        if norm < 1e-6 {
            continue;
        }
        let mut n = n / norm;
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
        let inliers = sample.inliers(&plane, tol);
        if best.is_none_or(|(k, _)| inliers > k) {
            best = Some((inliers, plane));
            // Hypotheses for a 99.9% chance of one all-inlier triple at this inlier share.
            let w = inliers as f64 / len as f64;
            let miss = 1.0 - w * w * w;
            if miss < 1.0 {
                let n = ((1.0f64 - 0.999).ln() / miss.max(1e-12).ln()).ceil();
                needed = needed.min(n.max(1.0) as u32).max(k.min(needed));
            }
        }
    }
    best
}

/// `plane` with its normal on the side of `viewpoint` (up out of the table).
fn towards(plane: Plane, viewpoint: Vec3) -> Plane {
    if plane.height(viewpoint) < 0.0 {
        Plane {
            normal: -plane.normal,
            offset: -plane.offset,
        }
    } else {
        plane
    }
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

/// First and third quartiles (nearest rank) of a non-empty slice; reorders it. The third is
/// selected among the values above the first only.
fn quartiles(v: &mut [f32]) -> (f32, f32) {
    let n = v.len();
    let i1 = n / 4;
    let i3 = (3 * n / 4).min(n - 1);
    let (_, q1, upper) = v.select_nth_unstable_by(i1, f32::total_cmp);
    let q1 = *q1;
    let q3 = if i3 == i1 {
        q1
    } else {
        *upper.select_nth_unstable_by(i3 - i1 - 1, f32::total_cmp).1
    };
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
    fn a_small_table_above_a_larger_floor_is_the_table() {
        // The floor fills 70% of the view, the table (z = 0.7) the rest, a box stands on the
        // table: the dominant plane is the floor, whose "objects" would be the table's sides.
        let (w, h) = (160usize, 120usize);
        let mut pts = vec![Vec3::NAN; w * h];
        let mut rng = SplitMix::new(5);
        for y in 0..h {
            for x in 0..w {
                let (px, py) = (0.3 + x as f32 * 0.005, -0.3 + y as f32 * 0.005);
                let noise = (rng.below(1000) as f32 / 1000.0 - 0.5) * 0.004;
                let mut z = if x < 48 { 0.7 } else { 0.0 };
                if (10..30).contains(&x) && (40..60).contains(&y) {
                    z = 0.76;
                }
                // The table's front face, seen edge-on: a strip of points from 0 to 0.7 m.
                if (48..52).contains(&x) {
                    z = 0.7 * (52 - x) as f32 / 5.0;
                }
                pts[y * w + x] = Vec3::new(px, py, z + noise);
            }
        }
        let iso = isolate(
            &pts,
            w,
            h,
            Vec3::new(0.2, 0.0, 1.5),
            &IsolationParams::default(),
            &mut IsolationScratch::default(),
        )
        .unwrap();
        assert!((iso.object.table.height(Vec3::new(0.4, 0.0, 0.7))).abs() < 0.003);
        assert_eq!(iso.object.points.len(), 400);
        assert!(iso.object.points.iter().all(|p| (p.z - 0.76).abs() < 0.01));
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
