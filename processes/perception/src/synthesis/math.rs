//! Small dense linear algebra the synthesis needs and glam lacks: the eigen-decomposition of
//! a symmetric 3×3 matrix (cyclic Jacobi, f64) and covariance accumulation.

// Index loops are how the matrix algebra reads best here.
#![allow(clippy::needless_range_loop)]

use glam::{DVec3, Vec3};

/// Eigen-decomposition of a symmetric 3×3 matrix: eigenvalues ascending and the matching unit
/// eigenvectors (`vectors[k]` belongs to `values[k]`), a right-handed basis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Eigen3 {
    pub values: [f64; 3],
    pub vectors: [DVec3; 3],
}

/// Cyclic Jacobi sweeps until the off-diagonal part vanishes (a handful of sweeps for 3×3).
pub(crate) fn sym_eigen3(m: [[f64; 3]; 3]) -> Eigen3 {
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
pub(crate) fn mean_covariance(
    points: impl Iterator<Item = Vec3> + Clone,
) -> (DVec3, [[f64; 3]; 3]) {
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
pub(crate) fn quantile(values: &mut [f32], q: f32) -> f32 {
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
