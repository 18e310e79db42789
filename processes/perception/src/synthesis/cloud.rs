//! The object cloud C^G checked and made ready for the synthesis: non-finite input rejected, a
//! deterministic subsample (every k-th point) bounding the work per frame, and a uniform grid
//! over it (cells of [`GRID_CELL_M`], sorted by cell) for neighbourhood queries (local planes,
//! curvature): cheaper to build per frame than a k-d tree and as fast to query at these radii.

use super::SynthesisError;
use crate::geometry::{mean_covariance, sym_eigen3};
use crate::object::{ObjectCloud, Plane};
use glam::Vec3;

/// Fewest points of C^G the synthesis accepts.
pub const MIN_POINTS: usize = 30;

/// Cell of the neighbourhood grid (m): radius queries up to this size visit 27 cells.
pub const GRID_CELL_M: f32 = 0.03;

/// Points binned in cubes of [`GRID_CELL_M`]: `(cell key, point index)` sorted by key.
struct Grid {
    origin: Vec3,
    entries: Vec<(u64, u32)>,
}

const KEY_BITS: u32 = 21;
const KEY_MASK: i64 = (1 << KEY_BITS) - 1;

impl Grid {
    fn cell(&self, p: Vec3) -> [i64; 3] {
        let c = ((p - self.origin) / GRID_CELL_M).floor();
        [c.x as i64, c.y as i64, c.z as i64]
    }

    fn key(c: [i64; 3]) -> Option<u64> {
        if c.iter().any(|&v| !(0..=KEY_MASK).contains(&v)) {
            return None;
        }
        Some(((c[0] as u64) << (2 * KEY_BITS)) | ((c[1] as u64) << KEY_BITS) | c[2] as u64)
    }

    fn new(points: &[Vec3]) -> Grid {
        let origin = points
            .iter()
            .copied()
            .fold(Vec3::splat(f32::MAX), Vec3::min)
            - Vec3::splat(GRID_CELL_M);
        let mut g = Grid {
            origin,
            entries: Vec::with_capacity(points.len()),
        };
        for (i, &p) in points.iter().enumerate() {
            if let Some(k) = Self::key(g.cell(p)) {
                g.entries.push((k, i as u32));
            }
        }
        g.entries.sort_unstable();
        g
    }

    /// Indices of points in the 27 cells around `p`.
    fn visit(&self, p: Vec3, mut f: impl FnMut(usize)) {
        let c = self.cell(p);
        for dx in -1..=1 {
            for dy in -1..=1 {
                for dz in -1..=1 {
                    let Some(k) = Self::key([c[0] + dx, c[1] + dy, c[2] + dz]) else {
                        continue;
                    };
                    let start = self.entries.partition_point(|e| e.0 < k);
                    for e in self.entries[start..].iter().take_while(|e| e.0 == k) {
                        f(e.1 as usize);
                    }
                }
            }
        }
    }
}

/// Image moments of the object's pixel mask (the paper's image moments of I^R), up to second
/// order, in pixels.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct ImageMoments {
    /// Number of mask pixels (m00).
    pub area: f32,
    /// Centroid (column, row).
    pub centroid: [f32; 2],
    /// Normalised central moments mu20, mu11, mu02 (px²).
    pub central: [f32; 3],
    /// Angle of the mask's major axis from the image's column axis (rad, -π/2..π/2).
    pub angle: f32,
    /// `1 - λmin/λmax` of the mask's second-moment matrix: 0 round, → 1 elongated.
    pub eccentricity: f32,
}

impl ImageMoments {
    /// The moments of the pixels `pixels` (row-major indices into an image `width` wide),
    /// estimated from every `step`-th pixel (`area` counts them all).
    pub fn of_pixels(pixels: &[u32], width: u32, step: usize) -> ImageMoments {
        if pixels.is_empty() || width == 0 {
            return ImageMoments::default();
        }
        let xy: Vec<(f64, f64)> = pixels
            .iter()
            .step_by(step.max(1))
            .map(|&p| ((p % width) as f64, (p / width) as f64))
            .collect();
        let n = xy.len() as f64;
        let (mut sx, mut sy) = (0.0f64, 0.0f64);
        for &(x, y) in &xy {
            sx += x;
            sy += y;
        }
        let (cx, cy) = (sx / n, sy / n);
        let (mut m20, mut m11, mut m02) = (0.0f64, 0.0f64, 0.0f64);
        for &(x, y) in &xy {
            let (dx, dy) = (x - cx, y - cy);
            m20 += dx * dx;
            m11 += dx * dy;
            m02 += dy * dy;
        }
        let (m20, m11, m02) = (m20 / n, m11 / n, m02 / n);
        let half_trace = 0.5 * (m20 + m02);
        let disc = (0.25 * (m20 - m02).powi(2) + m11 * m11).sqrt();
        let (l1, l2) = (half_trace + disc, half_trace - disc);
        ImageMoments {
            area: pixels.len() as f32,
            centroid: [cx as f32, cy as f32],
            central: [m20 as f32, m11 as f32, m02 as f32],
            angle: (0.5 * (2.0 * m11).atan2(m20 - m02)) as f32,
            eccentricity: if l1 > 1e-12 {
                (1.0 - l2.max(0.0) / l1) as f32
            } else {
                0.0
            },
        }
    }
}

/// A local plane fitted to the neighbours of a point (orthogonal distance regression).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LocalPlane {
    /// Unit normal, turned towards the viewpoint.
    pub normal: Vec3,
    /// Surface variation `λ3 / (λ1 + λ2 + λ3)` (0 flat, 1/3 isotropic).
    pub variation: f32,
    /// Neighbours used.
    pub neighbours: usize,
}

/// C^G validated, subsampled and indexed.
pub struct PreparedCloud {
    /// The subsample (torso frame, m).
    pub points: Vec<Vec3>,
    /// The table.
    pub table: Plane,
    /// Moments of the full pixel mask.
    pub moments: ImageMoments,
    grid: Grid,
}

impl std::fmt::Debug for PreparedCloud {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PreparedCloud")
            .field("points", &self.points.len())
            .field("table", &self.table)
            .field("moments", &self.moments)
            .finish()
    }
}

impl PreparedCloud {
    /// Checks `cloud` (at least [`MIN_POINTS`] finite points, a finite table with a non-zero
    /// normal, one pixel per point or none) and keeps every k-th point so at most `max_points`
    /// remain.
    pub fn new(cloud: &ObjectCloud, max_points: usize) -> Result<PreparedCloud, SynthesisError> {
        if cloud.points.is_empty() {
            return Err(SynthesisError::EmptyCloud);
        }
        if cloud.points.len() < MIN_POINTS {
            return Err(SynthesisError::TooFewPoints {
                found: cloud.points.len(),
                needed: MIN_POINTS,
            });
        }
        if let Some(index) = cloud.points.iter().position(|p| !p.is_finite()) {
            return Err(SynthesisError::NonFinitePoint {
                index,
                value: cloud.points[index].to_array(),
            });
        }
        let n = cloud.table.normal;
        if !(n.is_finite() && cloud.table.offset.is_finite() && n.length() > 1e-6) {
            return Err(SynthesisError::BadTable {
                normal: n.to_array(),
                offset: cloud.table.offset,
            });
        }
        if !cloud.pixels.is_empty() && cloud.pixels.len() != cloud.points.len() {
            return Err(SynthesisError::PixelCount {
                points: cloud.points.len(),
                pixels: cloud.pixels.len(),
            });
        }
        let table = Plane {
            normal: n.normalize(),
            offset: cloud.table.offset / n.length(),
        };
        let step = cloud.points.len().div_ceil(max_points.max(MIN_POINTS));
        let points: Vec<Vec3> = cloud.points.iter().step_by(step).copied().collect();
        let grid = Grid::new(&points);
        Ok(PreparedCloud {
            points,
            table,
            moments: ImageMoments::of_pixels(&cloud.pixels, cloud.width, step),
            grid,
        })
    }

    /// Indices of the subsample's points within `radius` of `p` (in a deterministic order).
    pub fn within(&self, p: Vec3, radius: f32) -> Vec<usize> {
        let r2 = radius * radius;
        let mut out = Vec::new();
        if radius <= GRID_CELL_M {
            self.grid.visit(p, |i| {
                if self.points[i].distance_squared(p) <= r2 {
                    out.push(i);
                }
            });
        } else {
            out.extend(
                (0..self.points.len()).filter(|&i| self.points[i].distance_squared(p) <= r2),
            );
        }
        out
    }

    /// The best-fit plane of the neighbours of `p` within `radius`, its normal towards
    /// `viewpoint`; `None` with fewer than 5 neighbours.
    pub fn local_plane(&self, p: Vec3, radius: f32, viewpoint: Vec3) -> Option<LocalPlane> {
        let idx = self.within(p, radius);
        if idx.len() < 5 {
            return None;
        }
        let (_, cov) = mean_covariance(idx.iter().map(|&i| self.points[i]));
        let e = sym_eigen3(cov);
        let sum = e.values.iter().map(|v| v.max(0.0)).sum::<f64>();
        let mut normal = e.vectors[0].as_vec3();
        if normal.dot(viewpoint - p) < 0.0 {
            normal = -normal;
        }
        Some(LocalPlane {
            normal,
            variation: if sum > 0.0 {
                (e.values[0].max(0.0) / sum) as f32
            } else {
                0.0
            },
            neighbours: idx.len(),
        })
    }
}
