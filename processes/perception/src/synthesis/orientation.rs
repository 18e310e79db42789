//! The object's frame from C^G (paper IV-B, second stage): orthogonal distance regression of
//! the points with the table normal as the vertical, and the mask's image moments.
//!
//! The estimated frame (`torso <- object`):
//!
//! * **z** is the table normal (objects stand or lie on the table, so one axis of every
//!   trained pose is vertical);
//! * **x** is the major principal axis of the footprint, the points projected on the table
//!   (the 2-D orthogonal-distance-regression line of the occupied 5 mm cells, so that dense
//!   side faces do not tilt it), **y** = z × x;
//! * the **sign** of x: towards the longer tail of the points along x (positive third moment:
//!   away from where the points pile up) when the distribution is clearly skewed (normalised skewness above [`SKEW_THRESHOLD`]);
//!   otherwise (mirror-symmetric footprints: upright cylinders, whose visible arc has no
//!   skew) such that y points towards the viewpoint (the camera): a rule on the view that the
//!   training scenes share, so train and test frames agree;
//! * the **origin** is the centroid of C^G.
//!
//! The frame is what indexes the grasp database, so it need only be *repeatable* for an
//! object pose and view: the database is built with this same estimate on training clouds.
//! The mask's image moments ([`ImageMoments`]) enter the descriptor (its eccentricity) and are
//! reported with the frame for comparison with the training data.

use super::cloud::{ImageMoments, PreparedCloud};
use crate::geometry::quantile;
use glam::{Mat3, Quat, Vec3};
use serde::{Deserialize, Serialize};

/// Normalised skewness of the points along x above which its sign decides x's direction.
pub const SKEW_THRESHOLD: f32 = 0.25;

/// Cell size of the footprint whose covariance gives the major axis (m).
const FOOTPRINT_CELL_M: f32 = 0.005;

/// How the sign of the frame's x axis was chosen.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum SignRule {
    /// Towards the positive third moment of the footprint.
    Skewness,
    /// y towards the viewpoint.
    Viewpoint,
}

/// The estimated object frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObjectFrame {
    /// `torso <- object`: columns are the object's x, y, z axes in the torso frame.
    pub rotation: Mat3,
    /// The object origin (centroid of C^G), torso frame.
    pub origin: Vec3,
    /// `(λ1 - λ2) / (λ1 + λ2)` of the footprint's covariance: 0 round, → 1 elongated.
    pub anisotropy: f32,
    /// Normalised third moment of the footprint along x (after the sign choice, ≥ 0 when
    /// [`SignRule::Skewness`] decided).
    pub skewness: f32,
    /// Which rule chose the sign of x.
    pub sign_rule: SignRule,
    /// The pixel mask's moments.
    pub moments: ImageMoments,
}

impl ObjectFrame {
    /// `p` (torso) in object coordinates.
    #[inline]
    pub fn to_object(&self, p: Vec3) -> Vec3 {
        self.rotation.transpose() * (p - self.origin)
    }

    /// `p` (object coordinates) in the torso frame.
    #[inline]
    pub fn to_torso(&self, p: Vec3) -> Vec3 {
        self.rotation * p + self.origin
    }

    /// `torso <- object` as a quaternion.
    pub fn quat(&self) -> Quat {
        Quat::from_mat3(&self.rotation).normalize()
    }

    /// The `object <- torso` transform: rotation and translation with
    /// `p_object = rotation * p_torso + translation`.
    pub fn object_from_torso(&self) -> (Quat, Vec3) {
        let r = self.quat().conjugate();
        (r, -(r * self.origin))
    }
}

/// An oriented box around the object, for the wire message.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObjectBox {
    /// Centre (torso frame, m).
    pub center: Vec3,
    /// Box axes (columns: the frame's x, y, z) in the torso frame.
    pub axes: Mat3,
    /// Half extents along the axes (m).
    pub half_extents: Vec3,
}

/// A right-handed unit basis of the plane at right angles to `up`.
pub(crate) fn plane_basis(up: Vec3) -> (Vec3, Vec3) {
    let e1 = [Vec3::X, Vec3::Y]
        .into_iter()
        .map(|r| r - up * r.dot(up))
        .find(|v| v.length() > 0.3)
        .unwrap_or(Vec3::X)
        .normalize();
    (e1, up.cross(e1))
}

/// The object frame of a prepared C^G seen from `viewpoint` (torso frame).
pub fn estimate_frame(cloud: &PreparedCloud, viewpoint: Vec3) -> ObjectFrame {
    let up = cloud.table.normal;
    let pts = &cloud.points;
    let n = pts.len().max(1) as f64;
    let centroid = (pts.iter().map(|p| p.as_dvec3()).sum::<glam::DVec3>() / n).as_vec3();
    let (e1, e2) = plane_basis(up);
    // The footprint's covariance over occupied cells (each counted once), so the dense lines
    // that side faces project to do not tilt the axis.
    let mut cells: Vec<(i32, i32)> = pts
        .iter()
        .map(|p| {
            let d = *p - centroid;
            (
                (d.dot(e1) / FOOTPRINT_CELL_M).floor() as i32,
                (d.dot(e2) / FOOTPRINT_CELL_M).floor() as i32,
            )
        })
        .collect();
    cells.sort_unstable();
    cells.dedup();
    let nc = cells.len().max(1) as f64;
    let (mut cu, mut cv) = (0.0f64, 0.0f64);
    for &(i, j) in &cells {
        cu += i as f64 + 0.5;
        cv += j as f64 + 0.5;
    }
    let (cu, cv) = (cu / nc, cv / nc);
    let (mut sxx, mut sxy, mut syy) = (0.0f64, 0.0f64, 0.0f64);
    for &(i, j) in &cells {
        let (u, v) = (i as f64 + 0.5 - cu, j as f64 + 0.5 - cv);
        sxx += u * u;
        sxy += u * v;
        syy += v * v;
    }
    let (sxx, sxy, syy) = (sxx / nc, sxy / nc, syy / nc);
    let theta = 0.5 * (2.0 * sxy).atan2(sxx - syy);
    let mut x = (e1 * theta.cos() as f32 + e2 * theta.sin() as f32).normalize();
    let half_trace = 0.5 * (sxx + syy);
    let disc = (0.25 * (sxx - syy).powi(2) + sxy * sxy).sqrt();
    let anisotropy = if half_trace > 0.0 {
        (disc / half_trace) as f32
    } else {
        0.0
    };
    let (mut m2, mut m3) = (0.0f64, 0.0f64);
    for p in pts {
        let u = (*p - centroid).dot(x) as f64;
        m2 += u * u;
        m3 += u * u * u;
    }
    let (m2, m3) = (m2 / n, m3 / n);
    let mut skewness = if m2 > 0.0 {
        (m3 / m2.powf(1.5)) as f32
    } else {
        0.0
    };
    let sign_rule = if skewness.abs() > SKEW_THRESHOLD {
        if skewness < 0.0 {
            x = -x;
            skewness = -skewness;
        }
        SignRule::Skewness
    } else {
        let to_view = viewpoint - centroid;
        if up.cross(x).dot(to_view) < 0.0 {
            x = -x;
            skewness = -skewness;
        }
        SignRule::Viewpoint
    };
    let y = up.cross(x);
    ObjectFrame {
        rotation: Mat3::from_cols(x, y, up),
        origin: centroid,
        anisotropy,
        skewness,
        sign_rule,
        moments: cloud.moments,
    }
}

/// The box of the points in `frame`: 2nd–98th percentile along x and y, from the table up to
/// the 98th percentile of height along z.
pub fn object_box(cloud: &PreparedCloud, frame: &ObjectFrame) -> ObjectBox {
    let local: Vec<Vec3> = cloud.points.iter().map(|&p| frame.to_object(p)).collect();
    let mut xs: Vec<f32> = local.iter().map(|p| p.x).collect();
    let mut ys: Vec<f32> = local.iter().map(|p| p.y).collect();
    let mut hs: Vec<f32> = cloud
        .points
        .iter()
        .map(|&p| cloud.table.height(p))
        .collect();
    let (x0, x1) = (quantile(&mut xs, 0.02), quantile(&mut xs, 0.98));
    let (y0, y1) = (quantile(&mut ys, 0.02), quantile(&mut ys, 0.98));
    let top = quantile(&mut hs, 0.98).max(0.0);
    // The origin's height above the table, so the box's bottom is on the table.
    let h0 = cloud.table.height(frame.origin);
    let local_center = Vec3::new(0.5 * (x0 + x1), 0.5 * (y0 + y1), 0.5 * top - h0);
    ObjectBox {
        center: frame.to_torso(local_center),
        axes: frame.rotation,
        half_extents: Vec3::new(0.5 * (x1 - x0), 0.5 * (y1 - y0), 0.5 * top),
    }
}
