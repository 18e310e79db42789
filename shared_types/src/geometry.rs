//! Named coordinate frames and rigid transforms, as they travel on the wire.

use iceoryx2::prelude::ZeroCopySend;

crate::wire_enum! {
    /// The frames of DESIGN.md: `camera` (left optical centre, z forward), `torso` (x forward,
    /// z up), the arm bases and the hands (palm, z along the approach).
    pub enum FrameId {
        /// Left optical centre, z forward.
        Camera = 0,
        /// The paper's G: x forward, z up.
        Torso = 1,
        /// Base of the right arm.
        ArmBaseRight = 2,
        /// Base of the left arm.
        ArmBaseLeft = 3,
        /// Right palm.
        HandRight = 4,
        /// Left palm.
        HandLeft = 5,
    }
}

impl FrameId {
    /// The snake_case name.
    pub fn name(self) -> &'static str {
        match self {
            FrameId::Camera => "camera",
            FrameId::Torso => "torso",
            FrameId::ArmBaseRight => "arm_base_right",
            FrameId::ArmBaseLeft => "arm_base_left",
            FrameId::HandRight => "hand_right",
            FrameId::HandLeft => "hand_left",
        }
    }
}

/// A rigid transform `parent <- child`: `p_parent = rotation * p_child + translation`.
/// `rotation` is row-major 3x3; metres.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("regrasp::Pose")]
pub struct Pose {
    /// Row-major 3x3 rotation.
    pub rotation: [f64; 9],
    /// Translation (m).
    pub translation: [f64; 3],
}

impl Default for Pose {
    fn default() -> Self {
        Pose::IDENTITY
    }
}

impl Pose {
    /// No rotation, no translation.
    pub const IDENTITY: Pose = Pose {
        rotation: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        translation: [0.0; 3],
    };

    /// Applies the transform to a point.
    pub fn apply(&self, p: [f64; 3]) -> [f64; 3] {
        let r = &self.rotation;
        let t = &self.translation;
        [
            r[0] * p[0] + r[1] * p[1] + r[2] * p[2] + t[0],
            r[3] * p[0] + r[4] * p[1] + r[5] * p[2] + t[1],
            r[6] * p[0] + r[7] * p[1] + r[8] * p[2] + t[2],
        ]
    }

    /// The pose of a camera at `position` looking at `target` (both in the parent frame, z up),
    /// camera axes x right, y down, z forward, the image's up along the parent's +z. `None` when
    /// the view is vertical, zero-length or not finite.
    pub fn look_at(position: [f64; 3], target: [f64; 3]) -> Option<Pose> {
        let sub = |a: [f64; 3], b: [f64; 3]| [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
        let cross = |a: [f64; 3], b: [f64; 3]| {
            [
                a[1] * b[2] - a[2] * b[1],
                a[2] * b[0] - a[0] * b[2],
                a[0] * b[1] - a[1] * b[0],
            ]
        };
        let unit = |a: [f64; 3], eps: f64| {
            let n = (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt();
            (n.is_finite() && n > eps).then(|| [a[0] / n, a[1] / n, a[2] / n])
        };
        let z = unit(sub(target, position), 1e-9)?;
        let x = unit(cross(z, [0.0, 0.0, 1.0]), 1e-6)?;
        let y = cross(z, x);
        position.iter().all(|v| v.is_finite()).then_some(Pose {
            // Columns x, y, z: parent <- camera.
            rotation: [x[0], y[0], z[0], x[1], y[1], z[1], x[2], y[2], z[2]],
            translation: position,
        })
    }

    /// Whether every value is finite.
    pub fn is_finite(&self) -> bool {
        self.rotation
            .iter()
            .chain(self.translation.iter())
            .all(|v| v.is_finite())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn look_at_points_the_optical_axis_at_the_target() {
        let p = Pose::look_at([0.0, 0.0, 1.0], [1.0, 0.0, 0.0]).unwrap();
        // The optical axis (camera z) through the target, image down (camera y) towards -z.
        let on_axis = p.apply([0.0, 0.0, 2f64.sqrt()]);
        for (a, b) in on_axis.iter().zip([1.0, 0.0, 0.0]) {
            assert!((a - b).abs() < 1e-12, "{on_axis:?}");
        }
        assert!(p.apply([0.0, 1.0, 0.0])[2] < 1.0);
        assert!(Pose::look_at([0.0; 3], [0.0, 0.0, -1.0]).is_none());
        assert!(Pose::look_at([0.0; 3], [f64::NAN, 0.0, 0.0]).is_none());
    }

    #[test]
    fn identity_and_translation() {
        let mut p = Pose::IDENTITY;
        assert_eq!(p.apply([1.0, 2.0, 3.0]), [1.0, 2.0, 3.0]);
        p.translation = [0.5, 0.0, -1.0];
        // 90 degrees about z
        p.rotation = [0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0];
        assert_eq!(p.apply([1.0, 0.0, 0.0]), [0.5, 1.0, -1.0]);
        assert!(p.is_finite());
        p.translation[1] = f64::NAN;
        assert!(!p.is_finite());
    }

    #[test]
    fn frame_ids_round_trip() {
        for v in 0..6 {
            assert_eq!(u32::from(FrameId::try_from(v).unwrap()), v);
        }
        let e = FrameId::try_from(6).unwrap_err();
        assert_eq!(e.to_string(), "unknown FrameId value 6");
    }
}
