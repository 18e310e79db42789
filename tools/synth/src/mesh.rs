//! Triangle meshes as the renderer consumes them: a triangle soup with per-corner normals and
//! texture coordinates (metres on the surface, so a texture keeps its physical scale on every
//! object), and a material index per triangle. Object coordinates, metres.

use nalgebra::{Isometry3, Point3, Vector3};

/// One triangle: corner positions, corner (shading) normals, corner texture coordinates (m).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Triangle {
    pub p: [[f64; 3]; 3],
    pub n: [[f32; 3]; 3],
    pub uv: [[f32; 2]; 3],
    pub material: u16,
}

impl Triangle {
    /// Geometric normal (right-hand rule over the corners), unit length or zero if degenerate.
    pub fn face_normal(&self) -> [f64; 3] {
        let a = Vector3::from(self.p[0]);
        let e1 = Vector3::from(self.p[1]) - a;
        let e2 = Vector3::from(self.p[2]) - a;
        let n = e1.cross(&e2);
        let l = n.norm();
        if l > 0.0 { (n / l).into() } else { [0.0; 3] }
    }

    pub fn centroid(&self) -> [f64; 3] {
        std::array::from_fn(|k| (self.p[0][k] + self.p[1][k] + self.p[2][k]) / 3.0)
    }
}

/// A triangle soup.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Mesh {
    pub triangles: Vec<Triangle>,
}

/// Axis-aligned bounding box.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Aabb {
    pub min: [f64; 3],
    pub max: [f64; 3],
}

impl Aabb {
    pub const EMPTY: Aabb = Aabb {
        min: [f64::INFINITY; 3],
        max: [f64::NEG_INFINITY; 3],
    };

    pub fn grow(&mut self, p: [f64; 3]) {
        for (k, v) in p.into_iter().enumerate() {
            self.min[k] = self.min[k].min(v);
            self.max[k] = self.max[k].max(v);
        }
    }

    pub fn extent(&self) -> [f64; 3] {
        std::array::from_fn(|k| self.max[k] - self.min[k])
    }

    pub fn center(&self) -> [f64; 3] {
        std::array::from_fn(|k| 0.5 * (self.max[k] + self.min[k]))
    }

    pub fn is_empty(&self) -> bool {
        (0..3).any(|k| self.min[k] > self.max[k])
    }

    pub fn intersects(&self, o: &Aabb) -> bool {
        (0..3).all(|k| self.min[k] <= o.max[k] && o.min[k] <= self.max[k])
    }

    /// The eight corners.
    pub fn corners(&self) -> [[f64; 3]; 8] {
        std::array::from_fn(|i| {
            [
                if i & 1 == 0 { self.min[0] } else { self.max[0] },
                if i & 2 == 0 { self.min[1] } else { self.max[1] },
                if i & 4 == 0 { self.min[2] } else { self.max[2] },
            ]
        })
    }
}

impl Mesh {
    pub fn len(&self) -> usize {
        self.triangles.len()
    }

    pub fn is_empty(&self) -> bool {
        self.triangles.is_empty()
    }

    pub fn bounding_box(&self) -> Aabb {
        let mut b = Aabb::EMPTY;
        for t in &self.triangles {
            for p in t.p {
                b.grow(p);
            }
        }
        b
    }

    /// Bounding box of the mesh after a rigid transform.
    pub fn bounding_box_in(&self, pose: &Isometry3<f64>) -> Aabb {
        let mut b = Aabb::EMPTY;
        for t in &self.triangles {
            for p in t.p {
                b.grow((pose * Point3::from(p)).coords.into());
            }
        }
        b
    }

    pub fn append(&mut self, other: Mesh) {
        self.triangles.extend(other.triangles);
    }

    /// Moves every vertex by `d` (normals unchanged).
    pub fn translate(&mut self, d: [f64; 3]) {
        for t in &mut self.triangles {
            for p in &mut t.p {
                for k in 0..3 {
                    p[k] += d[k];
                }
            }
        }
    }

    /// Scales every vertex about the origin (normals unchanged for a positive uniform scale).
    pub fn scale(&mut self, s: f64) {
        for t in &mut self.triangles {
            for p in &mut t.p {
                for v in p.iter_mut() {
                    *v *= s;
                }
            }
            for uv in &mut t.uv {
                for v in uv.iter_mut() {
                    *v *= s as f32;
                }
            }
        }
    }

    /// Points on the surface: corners, edge midpoints and centroids (for region checks).
    pub fn surface_samples(&self) -> impl Iterator<Item = [f64; 3]> + '_ {
        self.triangles.iter().flat_map(|t| {
            let m = |a: usize, b: usize| std::array::from_fn(|k| 0.5 * (t.p[a][k] + t.p[b][k]));
            [
                t.p[0],
                t.p[1],
                t.p[2],
                m(0, 1),
                m(1, 2),
                m(2, 0),
                t.centroid(),
            ]
        })
    }
}

/// Rotation mapping z to `axis` (one of the coordinate axes), used to lay cylinders and lathe
/// profiles along x or y.
pub fn axis_rotation(axis: crate::shape::Axis) -> nalgebra::Rotation3<f64> {
    use crate::shape::Axis;
    match axis {
        Axis::Z => nalgebra::Rotation3::identity(),
        // z -> x: rotate +90° about y.
        Axis::X => {
            nalgebra::Rotation3::from_axis_angle(&Vector3::y_axis(), std::f64::consts::FRAC_PI_2)
        }
        // z -> y: rotate -90° about x.
        Axis::Y => {
            nalgebra::Rotation3::from_axis_angle(&Vector3::x_axis(), -std::f64::consts::FRAC_PI_2)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn axis_rotation_maps_z_to_the_axis() {
        use crate::shape::Axis;
        for (a, e) in [
            (Axis::X, [1.0, 0.0, 0.0]),
            (Axis::Y, [0.0, 1.0, 0.0]),
            (Axis::Z, [0.0, 0.0, 1.0]),
        ] {
            let v = axis_rotation(a) * Vector3::z();
            assert!((v - Vector3::from(e)).norm() < 1e-12, "{a:?}: {v:?}");
        }
    }

    #[test]
    fn aabb_of_transformed_mesh() {
        let t = Triangle {
            p: [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 2.0, 0.0]],
            n: [[0.0, 0.0, 1.0]; 3],
            uv: [[0.0; 2]; 3],
            material: 0,
        };
        let m = Mesh { triangles: vec![t] };
        assert_eq!(m.bounding_box().extent(), [1.0, 2.0, 0.0]);
        let pose = Isometry3::translation(1.0, 1.0, 1.0);
        assert_eq!(m.bounding_box_in(&pose).min, [1.0, 1.0, 1.0]);
        assert_eq!(t.face_normal(), [0.0, 0.0, 1.0]);
    }
}
