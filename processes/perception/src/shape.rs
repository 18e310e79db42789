//! Where a pixel's point sits on the object (C^G): extra inputs of the grasp-point classifier
//! beside Saxena's image filters. A filter bank sees texture; it cannot tell a can's end face
//! from its side, nor a bottle's cap from its body, when both wear the same print. The
//! object's own geometry can: how far along its principal axis the point is, how high, and
//! which way the surface faces. All are relative to C^G, so they do not depend on the object's
//! size or pose and carry over to objects never trained on.

use crate::geometry::{Moments, symmetric_eigen3};
use crate::object::{ObjectCloud, Plane};
use glam::Vec3;

/// Length of the shape feature vector.
pub const SHAPE_FEATURES: usize = 5;

/// The features' names, in order.
pub const SHAPE_NAMES: [&str; SHAPE_FEATURES] = [
    "axial_position",
    "axial_position_squared",
    "height",
    "normal_along_axis",
    "normal_up",
];

/// A point without depth, or a surface without a normal, takes this neutral value (the middle
/// of each feature's range), in training and in use alike.
const MISSING: f32 = 0.5;

/// The features of a pixel whose object has no [`ObjectShape`].
pub const NEUTRAL: [f32; SHAPE_FEATURES] = [MISSING; SHAPE_FEATURES];

/// Pixel step of the central differences that give a point's normal: two pixels either side
/// smooth stereo's per-pixel depth noise.
const NORMAL_STEP: usize = 2;

/// C^G's frame for the shape features.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObjectShape {
    centroid: Vec3,
    /// Principal axis of largest spread (unit).
    axis: Vec3,
    /// Largest distance of a point from the centroid along `axis` (m, > 0).
    half_length: f32,
    /// Height of C^G's highest point above the table (m, > 0).
    top: f32,
    table: Plane,
}

impl ObjectShape {
    /// The frame of `object`; `None` with fewer than 3 points or a flat, degenerate cloud.
    pub fn of(object: &ObjectCloud) -> Option<Self> {
        let first = *object.points.first()?;
        let mut m = Moments::about(first);
        for &p in &object.points {
            m.add(p);
        }
        let (centroid, cov) = (m.mean()?, m.covariance()?);
        let (_, vectors) = symmetric_eigen3(cov);
        let axis = vectors[2];
        let (mut half_length, mut top) = (0f32, 0f32);
        for &p in &object.points {
            half_length = half_length.max((p - centroid).dot(axis).abs());
            top = top.max(object.table.height(p));
        }
        (axis.is_finite() && half_length > 1e-4 && top > 1e-4).then_some(ObjectShape {
            centroid,
            axis,
            half_length,
            top,
            table: object.table,
        })
    }

    /// The shape features of image pixel `(x, y)` of the organised `cloud` (`width` × `height`,
    /// NaN = no depth).
    pub fn features(
        &self,
        cloud: &[Vec3],
        width: usize,
        height: usize,
        x: usize,
        y: usize,
    ) -> [f32; SHAPE_FEATURES] {
        let mut f = [MISSING; SHAPE_FEATURES];
        let Some(&p) = cloud.get(y * width + x).filter(|p| p.is_finite()) else {
            return f;
        };
        let a = ((p - self.centroid).dot(self.axis).abs() / self.half_length).min(1.5);
        f[0] = a;
        f[1] = a * a;
        f[2] = (self.table.height(p) / self.top).clamp(-0.5, 1.5);
        if let Some(n) = normal(cloud, width, height, x, y) {
            f[3] = n.dot(self.axis).abs();
            f[4] = n.dot(self.table.normal).abs();
        }
        f
    }
}

/// The shape features of pixel `(x, y)` on the object whose frame is `shape`, [`NEUTRAL`] when
/// it has none: the one rule training and pixel selection share.
pub fn features_or_neutral(
    shape: Option<&ObjectShape>,
    cloud: &[Vec3],
    width: usize,
    height: usize,
    x: usize,
    y: usize,
) -> [f32; SHAPE_FEATURES] {
    shape.map_or(NEUTRAL, |s| s.features(cloud, width, height, x, y))
}

/// The unit surface normal at `(x, y)` from central differences of the organised cloud.
pub(crate) fn normal(
    cloud: &[Vec3],
    width: usize,
    height: usize,
    x: usize,
    y: usize,
) -> Option<Vec3> {
    let s = NORMAL_STEP;
    if x < s || y < s || x + s >= width || y + s >= height {
        return None;
    }
    let at = |x: usize, y: usize| Some(cloud[y * width + x]).filter(|p| p.is_finite());
    let dx = at(x + s, y)? - at(x - s, y)?;
    let dy = at(x, y + s)? - at(x, y - s)?;
    let n = dx.cross(dy);
    (n.length_squared() > 1e-12).then(|| n.normalize())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An upright box 0.2 m tall, 0.1 m wide, seen from the front: a vertical face at y = 0
    /// filling a 21 x 41 image, table z = 0.
    fn face() -> (Vec<Vec3>, ObjectCloud, usize, usize) {
        let (w, h) = (21usize, 41usize);
        let cloud: Vec<Vec3> = (0..w * h)
            .map(|i| {
                let (x, y) = (i % w, i / w);
                Vec3::new(0.005 * x as f32, 0.0, 0.2 - 0.005 * y as f32)
            })
            .collect();
        let object = ObjectCloud::organised(&cloud, w, h, 0.0);
        (cloud, object, w, h)
    }

    #[test]
    fn a_face_of_an_upright_box_has_its_axis_up_and_a_side_normal() {
        let (cloud, object, w, h) = face();
        let s = ObjectShape::of(&object).unwrap();
        assert!(s.axis.dot(Vec3::Z).abs() > 0.999, "{:?}", s.axis);
        // the middle of the face: centre of the axis, half height, normal horizontal
        let mid = s.features(&cloud, w, h, 10, 20);
        assert!(mid[0] < 0.01 && mid[1] < 1e-4, "{mid:?}");
        assert!((mid[2] - 0.5).abs() < 0.01, "{mid:?}");
        assert!(mid[3] < 1e-3 && mid[4] < 1e-3, "{mid:?}");
        // near the top: at the end of the axis, high up
        let top = s.features(&cloud, w, h, 10, 2);
        assert!(top[0] > 0.85 && top[2] > 0.9, "{top:?}");
    }

    #[test]
    fn missing_depth_and_image_borders_give_the_neutral_values() {
        let (mut cloud, object, w, h) = face();
        let s = ObjectShape::of(&object).unwrap();
        cloud[20 * w + 10] = Vec3::NAN;
        assert_eq!(s.features(&cloud, w, h, 10, 20), [MISSING; SHAPE_FEATURES]);
        // a point at the border has a position but no normal
        let edge = s.features(&cloud, w, h, 0, 20);
        assert!(
            edge[0] < 0.01 && edge[3] == MISSING && edge[4] == MISSING,
            "{edge:?}"
        );
        assert!(ObjectShape::of(&ObjectCloud::default()).is_none());
    }
}
