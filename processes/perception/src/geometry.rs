//! Small dense geometry perception needs and glam lacks: the eigen-decomposition of a symmetric
//! 3x3 matrix (principal axes, total-least-squares planes), covariances, quantiles and a
//! deterministic RNG.

use glam::{DVec3, Mat3, Vec3};

/// Eigenvalues (ascending) and unit eigenvectors (matching) of a symmetric 3x3 glam matrix:
/// [`sym_eigen3`] in f64.
pub fn symmetric_eigen3(m: Mat3) -> ([f32; 3], [Vec3; 3]) {
    let a: [[f64; 3]; 3] = std::array::from_fn(|i| std::array::from_fn(|j| m.col(j)[i] as f64));
    let e = sym_eigen3(a);
    (
        e.values.map(|v| v as f32),
        e.vectors.map(|v| v.as_vec3().normalize()),
    )
}

/// Mean and covariance of points, accumulated in f64 about a reference point so a cloud a metre
/// from the origin keeps its millimetre detail.
#[derive(Debug, Clone, Copy, Default)]
pub struct Moments {
    n: f64,
    origin: [f64; 3],
    s: [f64; 3],
    ss: [f64; 6],
}

impl Moments {
    /// Empty moments about `origin` (any point near the data).
    pub fn about(origin: Vec3) -> Self {
        Moments {
            origin: [origin.x as f64, origin.y as f64, origin.z as f64],
            ..Default::default()
        }
    }

    /// Adds one point.
    #[inline]
    pub fn add(&mut self, p: Vec3) {
        let d = [
            p.x as f64 - self.origin[0],
            p.y as f64 - self.origin[1],
            p.z as f64 - self.origin[2],
        ];
        self.n += 1.0;
        for (s, d) in self.s.iter_mut().zip(d) {
            *s += d;
        }
        self.ss[0] += d[0] * d[0];
        self.ss[1] += d[0] * d[1];
        self.ss[2] += d[0] * d[2];
        self.ss[3] += d[1] * d[1];
        self.ss[4] += d[1] * d[2];
        self.ss[5] += d[2] * d[2];
    }

    /// Number of points added.
    pub fn count(&self) -> usize {
        self.n as usize
    }

    /// The centroid (`None` without points).
    pub fn mean(&self) -> Option<Vec3> {
        (self.n > 0.0).then(|| {
            Vec3::new(
                (self.origin[0] + self.s[0] / self.n) as f32,
                (self.origin[1] + self.s[1] / self.n) as f32,
                (self.origin[2] + self.s[2] / self.n) as f32,
            )
        })
    }

    /// The covariance matrix (population), `None` without points.
    pub fn covariance(&self) -> Option<Mat3> {
        if self.n <= 0.0 {
            return None;
        }
        let n = self.n;
        let m = [self.s[0] / n, self.s[1] / n, self.s[2] / n];
        let c = |k: usize, i: usize, j: usize| (self.ss[k] / n - m[i] * m[j]) as f32;
        let (xx, xy, xz, yy, yz, zz) = (
            c(0, 0, 0),
            c(1, 0, 1),
            c(2, 0, 2),
            c(3, 1, 1),
            c(4, 1, 2),
            c(5, 2, 2),
        );
        Some(Mat3::from_cols(
            Vec3::new(xx, xy, xz),
            Vec3::new(xy, yy, yz),
            Vec3::new(xz, yz, zz),
        ))
    }
}

/// A small deterministic generator (SplitMix64): RANSAC and subsampling give the same answer
/// for the same frame on every run.
#[derive(Debug, Clone)]
pub struct SplitMix(u64);

impl SplitMix {
    /// Seeded generator.
    pub fn new(seed: u64) -> Self {
        SplitMix(seed)
    }

    /// Next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in `0..n` (`n > 0`).
    pub fn below(&mut self, n: usize) -> usize {
        (((self.next_u64() >> 32) * n as u64) >> 32) as usize
    }
}

/// Eigen-decomposition of a symmetric 3×3 matrix: eigenvalues ascending and the matching unit
/// eigenvectors (`vectors[k]` belongs to `values[k]`), a right-handed basis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Eigen3 {
    /// Eigenvalues, ascending.
    pub values: [f64; 3],
    /// Unit eigenvectors, `vectors[k]` of `values[k]`.
    pub vectors: [DVec3; 3],
}

/// Cyclic Jacobi sweeps until the off-diagonal part vanishes (a handful of sweeps for 3×3).
#[allow(clippy::needless_range_loop)] // index notation mirrors the rotation formulas
pub fn sym_eigen3(m: [[f64; 3]; 3]) -> Eigen3 {
    let mut a = m;
    let mut v = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    for _sweep in 0..32 {
        let off = a[0][1] * a[0][1] + a[0][2] * a[0][2] + a[1][2] * a[1][2];
        let diag = a[0][0] * a[0][0] + a[1][1] * a[1][1] + a[2][2] * a[2][2];
        if off <= 1e-24 * diag.max(1e-300) {
            break;
        }
        for (p, q) in [(0usize, 1usize), (0, 2), (1, 2)] {
            if a[p][q].abs() < 1e-300 {
                continue;
            }
            let theta = (a[q][q] - a[p][p]) / (2.0 * a[p][q]);
            let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
            let t = if theta == 0.0 { 1.0 } else { t };
            let c = 1.0 / (t * t + 1.0).sqrt();
            let s = t * c;
            // a <- Jᵀ a J with the rotation J in the (p, q) plane.
            for k in 0..3 {
                let (akp, akq) = (a[k][p], a[k][q]);
                a[k][p] = c * akp - s * akq;
                a[k][q] = s * akp + c * akq;
            }
            for k in 0..3 {
                let (apk, aqk) = (a[p][k], a[q][k]);
                a[p][k] = c * apk - s * aqk;
                a[q][k] = s * apk + c * aqk;
            }
            for row in &mut v {
                let (vkp, vkq) = (row[p], row[q]);
                row[p] = c * vkp - s * vkq;
                row[q] = s * vkp + c * vkq;
            }
        }
    }
    let mut order = [0usize, 1, 2];
    order.sort_by(|&i, &j| a[i][i].total_cmp(&a[j][j]));
    let col = |k: usize| DVec3::new(v[0][k], v[1][k], v[2][k]);
    let values = order.map(|k| a[k][k]);
    let mut vectors = order.map(col);
    // Right-handed: the largest axis is the cross product of the other two.
    vectors[2] = vectors[0].cross(vectors[1]).normalize_or(vectors[2]);
    Eigen3 { values, vectors }
}

/// Mean and covariance (population) of points.
#[allow(clippy::needless_range_loop)] // the upper triangle by (i, j)
pub fn mean_covariance(points: impl Iterator<Item = Vec3> + Clone) -> (DVec3, [[f64; 3]; 3]) {
    let mut n = 0usize;
    let mut sum = DVec3::ZERO;
    for p in points.clone() {
        sum += p.as_dvec3();
        n += 1;
    }
    if n == 0 {
        return (DVec3::ZERO, [[0.0; 3]; 3]);
    }
    let mean = sum / n as f64;
    let mut c = [[0.0; 3]; 3];
    for p in points {
        let d = (p.as_dvec3() - mean).to_array();
        for i in 0..3 {
            for j in i..3 {
                c[i][j] += d[i] * d[j];
            }
        }
    }
    for i in 0..3 {
        for j in i..3 {
            c[i][j] /= n as f64;
            c[j][i] = c[i][j];
        }
    }
    (mean, c)
}

/// The `q`-quantile (0..=1) of `values` (reordered in place); `NaN` when empty.
pub fn quantile(values: &mut [f32], q: f32) -> f32 {
    if values.is_empty() {
        return f32::NAN;
    }
    let k = ((values.len() - 1) as f32 * q.clamp(0.0, 1.0)).round() as usize;
    let (_, v, _) = values.select_nth_unstable_by(k, f32::total_cmp);
    *v
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn eigen_of_a_rotated_diagonal_matrix() {
        let r = Mat3::from_rotation_z(0.7) * Mat3::from_rotation_x(0.3);
        let d = Mat3::from_diagonal(Vec3::new(3.0, 1.0, 0.01));
        let (vals, vecs) = symmetric_eigen3(r * d * r.transpose());
        assert!((vals[0] - 0.01).abs() < 1e-5 && (vals[2] - 3.0).abs() < 1e-5);
        assert!(vecs[0].dot(r.col(2)).abs() > 0.99999);
        assert!(vecs[2].dot(r.col(0)).abs() > 0.99999);
    }

    #[test]
    fn moments_far_from_the_origin_keep_millimetres() {
        let mut m = Moments::about(Vec3::new(1.0, 1.0, 1.0));
        for k in 0..100 {
            m.add(Vec3::new(
                1.0 + (k % 10) as f32 * 1e-3,
                1.0,
                1.0 + (k / 10) as f32 * 1e-3,
            ));
        }
        let (vals, vecs) = symmetric_eigen3(m.covariance().unwrap());
        assert!(vals[0].abs() < 1e-9);
        assert!(vecs[0].y.abs() > 0.9999);
    }
}

#[cfg(test)]
mod shared_tests {
    use super::*;

    #[test]
    fn jacobi_recovers_a_rotated_diagonal() {
        let r = glam::DMat3::from_euler(glam::EulerRot::ZYX, 0.4, -0.3, 1.1);
        let d = glam::DMat3::from_diagonal(DVec3::new(3.0, 1.0, 0.2));
        let m = r * d * r.transpose();
        let a = [
            m.row(0).to_array(),
            m.row(1).to_array(),
            m.row(2).to_array(),
        ];
        let e = sym_eigen3(a);
        assert!((e.values[0] - 0.2).abs() < 1e-9, "{:?}", e.values);
        assert!((e.values[2] - 3.0).abs() < 1e-9);
        assert!((e.vectors[2].dot(r.x_axis).abs() - 1.0).abs() < 1e-9);
        assert!((e.vectors[0].dot(r.z_axis).abs() - 1.0).abs() < 1e-9);
        assert!(
            (e.vectors[0].cross(e.vectors[1]).dot(e.vectors[2]) - 1.0).abs() < 1e-9,
            "right-handed"
        );
    }

    #[test]
    fn quantiles() {
        let mut v: Vec<f32> = (0..101).map(|i| i as f32).collect();
        assert_eq!(quantile(&mut v, 0.5), 50.0);
        assert_eq!(quantile(&mut v, 0.02), 2.0);
        assert!(quantile(&mut [], 0.5).is_nan());
    }
}
