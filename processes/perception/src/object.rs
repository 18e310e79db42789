//! What object isolation hands to the rest of perception: the table plane and the object's
//! cloud C^G with the pixels it came from.

use glam::Vec3;

/// A plane `normal · p + offset = 0`, `normal` a unit vector pointing up from the table (to the
/// side the camera is on).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plane {
    /// Unit normal, pointing up out of the table.
    pub normal: Vec3,
    /// Signed offset: `normal · p + offset` is the height of `p` above the plane.
    pub offset: f32,
}

impl Default for Plane {
    /// The torso's z = 0 plane.
    fn default() -> Self {
        Plane {
            normal: Vec3::Z,
            offset: 0.0,
        }
    }
}

impl Plane {
    /// Signed height of `p` above the plane (m).
    #[inline]
    pub fn height(&self, p: Vec3) -> f32 {
        self.normal.dot(p) + self.offset
    }
}

/// The isolated object, the paper's C^G: its points in the torso frame and, for each, the
/// left-image pixel (row-major index) it came from.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ObjectCloud {
    /// Points in the torso frame (m).
    pub points: Vec<Vec3>,
    /// `pixels[k]` is the row-major left-image index of `points[k]`.
    pub pixels: Vec<u32>,
    /// Image width and height the pixel indices refer to.
    pub width: u32,
    /// Image height.
    pub height: u32,
    /// The table the object stands on (torso frame).
    pub table: Plane,
}

#[cfg(test)]
impl ObjectCloud {
    /// A whole organised `width` × `height` cloud as the object (tests' fixtures), over the
    /// table `z = -offset`.
    pub(crate) fn organised(cloud: &[Vec3], width: usize, height: usize, offset: f32) -> Self {
        ObjectCloud {
            points: cloud.to_vec(),
            pixels: (0..(width * height) as u32).collect(),
            width: width as u32,
            height: height as u32,
            table: Plane {
                normal: Vec3::Z,
                offset,
            },
        }
    }
}
