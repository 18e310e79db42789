//! What a move of the regrasp sequence must keep clear of: the other arm, the torso, the
//! table, the arm itself and the object, wherever the object is at that step.
//!
//! The arms' links keep the margin from the object's envelope (the capsule around its box,
//! `robot::collision`). The hands are checked against the box itself: the capsule bulges past
//! the box's faces, and an open hand approaching a grasp comes closer than that. A hand
//! *touching* the object (grasping it, holding it or letting go) has its fingers (grip shapes)
//! around the box, so they are not checked, and its palm may touch the box but not enter it.
//! The object keeps the margin from the table by its box's corners (the envelope would bulge
//! into the table while the object still stands on it), except while it is lifted off or set
//! down, straight up or down.
//!
//! A path keeps the margin, or the clearance of its ends where that is smaller (a grasp
//! chosen by the plan may sit closer than the margin to something, and the path must be able
//! to leave it), and never less than zero; kind of pair by kind, so a hand ending against the
//! object does not let the rest of the arm come as close to the table or the other arm.

use nalgebra::{Isometry3, Vector3};
use robot::collision::{
    Body, HeldObject, ObjectPlacement, OrientedBox, Proximity, SceneState, capsule_box_distance,
    point_box_signed_distance,
};
use robot::motion::{self, MotionError, MotionOptions};
use robot::{JointVector, ModelError, RobotModel, Side};

/// How far (m) a touching hand's palm may be inside the box: rounding, not contact depth.
const CONTACT_TOLERANCE: f64 = 1e-3;

/// How far (m) an object being lifted off or set down may dip into the table top: rounding,
/// half of what the arm adapter's check of an executed run allows (1 mm).
const SETTLING_TOLERANCE: f64 = 5e-4;

/// Where the object is during one move.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ObjectAt {
    /// Standing on the table, posed `torso <- box`.
    Table(Isometry3<f64>),
    /// Held rigidly by a hand, posed `hand <- box`.
    InHand(Side, Isometry3<f64>),
}

/// The collision world of one move (see the module docs).
#[derive(Debug, Clone)]
pub struct Scene<'m> {
    model: &'m RobotModel,
    /// The envelope, with both hands left out of its arm checks (they are checked against
    /// `object_box`).
    object: HeldObject,
    /// The box, in the frame of `holder` (the torso when `None`).
    object_box: OrientedBox,
    holder: Option<Side>,
    /// Hands touching the object (right, left).
    touching: [bool; 2],
    margin: f64,
    /// The object is being lifted off or set down: the box–table distance it may come down to
    /// (it may touch the table, not enter it).
    near_table: Option<f64>,
}

impl<'m> Scene<'m> {
    /// A scene whose configurations keep `margin` (m) from every obstacle; `touching` are the
    /// hands in contact with the object besides its holder (grasping or letting go of it).
    pub fn new(
        model: &'m RobotModel,
        half_extents: &Vector3<f64>,
        at: ObjectAt,
        touching: &[Side],
        margin: f64,
    ) -> Result<Self, ModelError> {
        let (pose, placement, holder) = match at {
            ObjectAt::Table(p) => (p, ObjectPlacement::World, None),
            ObjectAt::InHand(s, p) => (p, ObjectPlacement::InHand(s), Some(s)),
        };
        let mut object = HeldObject::from_bounding_box(*half_extents, pose, placement)?;
        object.grasped_by = vec![Side::Right, Side::Left];
        // the table is checked against the box (`clearance`)
        object.on_table = true;
        let mut touch = [false; 2];
        for s in touching.iter().chain(holder.as_ref()) {
            touch[s.index()] = true;
        }
        Ok(Scene {
            model,
            object,
            object_box: OrientedBox {
                center: pose.translation.vector,
                rotation: *pose.rotation.to_rotation_matrix().matrix(),
                half_extents: *half_extents,
            },
            holder,
            touching: touch,
            margin,
            near_table: None,
        })
    }

    /// The same scene with the held object being lifted off the table or set down on it,
    /// straight up or down, from or to a rest where its box is `rest` (m) from the table: the
    /// object may touch the table but not go deeper than at rest (by more than
    /// `SETTLING_TOLERANCE`; a perceived box can sit in the table a little), and the margin is
    /// zero (the fingers of a hand holding an object low work just above the table top).
    pub fn setting_down(mut self, rest: f64) -> Self {
        self.near_table = Some(rest.min(0.0) - SETTLING_TOLERANCE);
        self.margin = self.margin.min(0.0);
        self
    }

    /// The held object's box against the table with both arms at `q` (m), as a rest for
    /// [`Scene::setting_down`]; `None` outside the limits or with nothing held.
    pub fn object_table_distance(&self, q: &[JointVector; 2]) -> Option<f64> {
        let plain = Scene {
            near_table: None,
            ..self.clone()
        };
        plain.closest_by_kind(q)?[OBJECT_TABLE]
            .as_ref()
            .map(|p| p.distance)
    }

    /// The smallest signed distance (m) with both arms at `q` (right, left), the touching
    /// palms' contact counted as none; `None` for a configuration outside the limits.
    pub fn clearance(&self, q: &[JointVector; 2]) -> Option<f64> {
        self.closest(q).map(|p| p.distance)
    }

    /// The closest pair of bodies with both arms at `q` (see [`Scene::clearance`]).
    pub fn closest(&self, q: &[JointVector; 2]) -> Option<Proximity> {
        self.closest_by_kind(q)?
            .into_iter()
            .flatten()
            .min_by(|a, b| a.distance.total_cmp(&b.distance))
            .or(Some(Proximity {
                a: Body::Object,
                b: Body::Table,
                distance: f64::INFINITY,
            }))
    }

    /// The closest pair of each of the [`KINDS`] with both arms at `q`; `None` outside the
    /// limits.
    fn closest_by_kind(&self, q: &[JointVector; 2]) -> Option<[Option<Proximity>; KINDS]> {
        let col = self.model.collision();
        let state = SceneState {
            right: Some(&q[0]),
            left: Some(&q[1]),
            object: Some(&self.object),
        };
        let report = col.distances(self.model, &state).ok()?;
        let mut out: [Option<Proximity>; KINDS] = [
            report.arm_arm,
            report.arm_torso,
            report.arm_table,
            report.arm_object,
            report.object_environment,
            report.self_collision,
            None,
            None,
        ];
        let mut keep = |k: usize, a: Body, b: Body, distance: f64| {
            let slot = &mut out[k];
            if slot.as_ref().is_none_or(|p| distance < p.distance) {
                *slot = Some(Proximity { a, b, distance });
            }
        };
        let posed = [
            col.pose_arm(self.model.arm(Side::Right), &q[0]).ok()?,
            col.pose_arm(self.model.arm(Side::Left), &q[1]).ok()?,
        ];
        let object_box = match self.holder {
            None => self.object_box,
            Some(s) => self.object_box.transformed(&posed[s.index()].hand),
        };
        // a held object keeps clear of the table; one being lifted off or set down may touch
        // it, not sink into it (a joint-space lift of an object held at one end tilts it, and
        // its far end dips in); one standing on it is where it rests
        if let Some(table) = col.table()
            && self.holder.is_some()
        {
            keep(
                OBJECT_TABLE,
                Body::Object,
                Body::Table,
                box_table_distance(&object_box, table) - self.near_table.unwrap_or(0.0),
            );
        }
        for p in &posed {
            let touching = self.touching[p.side.index()];
            for (i, c, grip) in col.hand_of(p).shapes {
                if !col.is_hand_shape(i) || (touching && grip) {
                    continue;
                }
                let d = capsule_box_distance(&c, &object_box);
                // a touching palm may rest on the box, not enter it
                if !touching || d < -CONTACT_TOLERANCE {
                    keep(HAND_OBJECT, col.arm_body(p.side, i), Body::Object, d);
                }
            }
        }
        Some(out)
    }

    /// The closest distance of each kind (infinite where there is no such pair).
    fn clearance_by_kind(&self, q: &[JointVector; 2]) -> Option<[f64; KINDS]> {
        let c = self.closest_by_kind(q)?;
        Some(std::array::from_fn(|k| {
            c[k].as_ref().map_or(f64::INFINITY, |p| p.distance)
        }))
    }

    /// Whether both arms at `q` (right, left) keep the margin.
    pub fn valid(&self, q: &[JointVector; 2]) -> bool {
        self.clearance(q).is_some_and(|d| d >= self.margin)
    }

    /// Whether arm `side` at `q`, the other at `other`, keeps the margin.
    pub fn valid_one(&self, side: Side, q: &JointVector, other: &JointVector) -> bool {
        self.clearance_one(side, q, other)
            .is_some_and(|d| d >= self.margin)
    }

    /// [`Scene::clearance`] with arm `side` at `q` and the other at `other`.
    pub fn clearance_one(&self, side: Side, q: &JointVector, other: &JointVector) -> Option<f64> {
        self.clearance(&both(side, q, other))
    }

    /// The distance a path between configurations of clearance `a` and `b` must keep: the
    /// margin, or less where an end is closer, never below zero (`None`: an end collides).
    pub fn threshold(&self, a: Option<f64>, b: Option<f64>) -> Option<f64> {
        let (a, b) = (a?, b?);
        (a >= 0.0 && b >= 0.0).then(|| self.margin.min(a).min(b))
    }

    /// A path for arm `side` through `via` in order (the other arm still at `other`): each
    /// leg straight when free, else found by RRT-Connect.
    ///
    /// A leg keeps the margin, or less where an end is closer, kind of pair by kind: a
    /// hand that ends against the object lets the path come that close to the object, not
    /// to the table or the other arm as well.
    pub fn path(
        &self,
        side: Side,
        via: &[JointVector],
        other: &JointVector,
        opts: &MotionOptions,
    ) -> Result<Vec<JointVector>, PathError> {
        let mut out: Vec<JointVector> = via.first().copied().into_iter().collect();
        let arm = self.model.arm(side);
        for leg in via.windows(2) {
            let ends = (
                self.clearance_by_kind(&both(side, &leg[0], other)),
                self.clearance_by_kind(&both(side, &leg[1], other)),
            );
            let Some(keep) = leg_thresholds(self.margin, ends.0.as_ref(), ends.1.as_ref()) else {
                let collides =
                    |e: &Option<[f64; KINDS]>| e.is_none_or(|c| c.iter().any(|d| *d < 0.0));
                let (source, q) = if collides(&ends.0) {
                    (MotionError::StartInvalid, &leg[0])
                } else {
                    (MotionError::GoalInvalid, &leg[1])
                };
                return Err(PathError {
                    source,
                    closest: self.closest(&both(side, q, other)),
                });
            };
            let mut valid = |q: &JointVector| {
                self.clearance_by_kind(&both(side, q, other))
                    .is_some_and(|c| c.iter().zip(&keep).all(|(d, k)| d >= k))
            };
            let (path, _) =
                motion::plan_path(arm, &leg[0], &leg[1], opts, &mut valid).map_err(|source| {
                    PathError {
                        source,
                        closest: None,
                    }
                })?;
            out.extend(path.into_iter().skip(1));
        }
        Ok(out)
    }
}

/// What a leg between ends of clearances `a` and `b` (by kind) keeps of each kind: `margin`,
/// or less where an end is closer; `None` when an end collides or is outside the limits.
fn leg_thresholds(
    margin: f64,
    a: Option<&[f64; KINDS]>,
    b: Option<&[f64; KINDS]>,
) -> Option<[f64; KINDS]> {
    let (a, b) = (a?, b?);
    if a.iter().chain(b).any(|d| *d < 0.0) {
        return None;
    }
    Some(std::array::from_fn(|k| margin.min(a[k]).min(b[k])))
}

/// The kinds of pairs a path keeps its distance from separately (see [`Scene::path`]), in
/// this order: the collision report's categories (arm–arm, arm–torso, arm–table, arm–object
/// envelope, object–environment, self-collision), then the scene's own checks of the box.
const KINDS: usize = 8;
/// A held object and the table.
const OBJECT_TABLE: usize = 6;
/// A hand and the object's box.
const HAND_OBJECT: usize = 7;

/// Why a path was not found, with the closest pair at an end that collides.
#[derive(Debug, Clone, PartialEq)]
pub struct PathError {
    pub source: MotionError,
    pub closest: Option<Proximity>,
}

impl std::fmt::Display for PathError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}", self.source)?;
        if let Some(p) = &self.closest {
            write!(f, " ({} and {} at {:.3} m)", p.a, p.b, p.distance)?;
        }
        Ok(())
    }
}

impl std::error::Error for PathError {}

/// Both arms' configurations (right, left) with `side` at `q`.
pub fn both(side: Side, q: &JointVector, other: &JointVector) -> [JointVector; 2] {
    match side {
        Side::Right => [*q, *other],
        Side::Left => [*other, *q],
    }
}

/// The signed distance of the object's box from the table, by the box's corners: exact while
/// the object is above the table top, which is where it goes.
fn box_table_distance(object: &OrientedBox, table: &OrientedBox) -> f64 {
    let mut least = f64::INFINITY;
    for k in 0..8 {
        let sign = |bit: usize| if k & (1 << bit) == 0 { -1.0 } else { 1.0 };
        let local = Vector3::new(
            sign(0) * object.half_extents.x,
            sign(1) * object.half_extents.y,
            sign(2) * object.half_extents.z,
        );
        let corner = object.center + object.rotation * local;
        least = least.min(point_box_signed_distance(&corner, table));
    }
    least
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_leg_is_let_closer_only_in_the_kind_an_end_is_close_in() {
        let far = [0.5; KINDS];
        let mut tight = far;
        tight[HAND_OBJECT] = 0.002;
        let keep = leg_thresholds(0.01, Some(&far), Some(&tight)).unwrap();
        assert_eq!(keep[HAND_OBJECT], 0.002);
        for k in (0..KINDS).filter(|&k| k != HAND_OBJECT) {
            assert_eq!(keep[k], 0.01, "kind {k}");
        }
        // an end in collision, or outside the limits, has no leg
        let mut hit = far;
        hit[OBJECT_TABLE] = -1e-3;
        assert_eq!(leg_thresholds(0.01, Some(&hit), Some(&far)), None);
        assert_eq!(leg_thresholds(0.01, None, Some(&far)), None);
    }

    #[test]
    fn the_arms_at_home_are_clear_of_each_other() {
        let m = RobotModel::default_herb();
        let s = Scene::new(
            &m,
            &Vector3::new(0.03, 0.03, 0.06),
            ObjectAt::Table(Isometry3::translation(1.2, 0.0, 0.61)),
            &[],
            0.01,
        )
        .unwrap();
        let homes = [m.arm(Side::Right).home, m.arm(Side::Left).home];
        let p = s.closest(&homes).unwrap();
        assert!(p.distance >= 0.05, "{p:?}");
    }
}
