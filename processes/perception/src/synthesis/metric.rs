//! The hand-orientation error of a predicted rotation at a grasp point: the smallest rotation
//! angle from the prediction to any annotated orientation of the grasp region that contains the
//! point.
//!
//! Symmetry: the object files list symmetric variants explicitly (the water bottle's body has
//! roll 0 and roll π), so by default ([`HandSymmetry::None`]) the minimum over the list already
//! respects them. [`HandSymmetry::RollPi`] additionally counts each annotation turned by π
//! about its approach as equivalent, for a hand whose fingers are symmetric under that turn.

use glam::{Quat, Vec3};

/// Which turns of the hand leave a grasp unchanged.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
pub enum HandSymmetry {
    /// None: only the annotations as listed.
    #[default]
    None,
    /// A half turn about the approach (hand z) gives the same grasp.
    RollPi,
}

/// The angle (rad, 0..=π) of the rotation taking `a` to `b`.
pub fn rotation_angle(a: Quat, b: Quat) -> f32 {
    let d = a.normalize().dot(b.normalize()).abs().min(1.0);
    2.0 * d.acos()
}

/// The smallest angle (rad) from `predicted` to any of `annotated` (all `frame <- hand` in one
/// frame), under `symmetry`; `None` when there is no annotation.
pub fn orientation_error(
    predicted: Quat,
    annotated: &[Quat],
    symmetry: HandSymmetry,
) -> Option<f32> {
    let flip = Quat::from_axis_angle(Vec3::Z, std::f32::consts::PI);
    annotated
        .iter()
        .flat_map(|&q| {
            let turned = match symmetry {
                HandSymmetry::None => None,
                HandSymmetry::RollPi => Some(q * flip),
            };
            std::iter::once(q).chain(turned)
        })
        .map(|q| rotation_angle(predicted, q))
        .min_by(f32::total_cmp)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn error_is_the_smallest_angle_and_respects_roll_symmetry() {
        let a = Quat::from_rotation_x(0.3);
        let b = Quat::from_rotation_y(1.2);
        let p = a * Quat::from_rotation_z(0.1);
        let e = orientation_error(p, &[b, a], HandSymmetry::None).unwrap();
        assert!((e - 0.1).abs() < 1e-4, "{e}");
        let p = a * Quat::from_rotation_z(std::f32::consts::PI - 0.05);
        let none = orientation_error(p, &[a], HandSymmetry::None).unwrap();
        let sym = orientation_error(p, &[a], HandSymmetry::RollPi).unwrap();
        assert!(none > 3.0 && (sym - 0.05).abs() < 1e-3, "{none} {sym}");
        assert!(orientation_error(p, &[], HandSymmetry::None).is_none());
    }
}
