//! Collision envelopes and distances: capsules (spheres are capsules with equal end points)
//! for the links, hands, torso and a held object, an oriented box for the table.
//!
//! Distances are signed: positive clearance, negative when envelopes overlap (for capsules the
//! overlap depth along the closest points).

use std::fmt;

use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Vector3};
use serde::Serialize;

use crate::arm::{ArmModel, JointVector, Side};
use crate::config::RobotConfig;
use crate::error::{JointError, ModelError};

/// A capsule: the set of points within `radius` of the segment `a`–`b`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Capsule {
    /// Segment start (m).
    pub a: Vector3<f64>,
    /// Segment end (m).
    pub b: Vector3<f64>,
    /// Radius (m).
    pub radius: f64,
}

impl Capsule {
    /// A sphere.
    pub fn sphere(center: Vector3<f64>, radius: f64) -> Self {
        Self {
            a: center,
            b: center,
            radius,
        }
    }

    /// The sphere around the capsule: centre at the segment's middle, radius half the length
    /// plus the capsule's radius.
    pub fn bounding_sphere(&self) -> BoundingSphere {
        BoundingSphere {
            center: (self.a + self.b) * 0.5,
            radius: 0.5 * (self.b - self.a).norm() + self.radius,
        }
    }

    /// Transformed by a rigid motion.
    pub fn transformed(&self, t: &Isometry3<f64>) -> Self {
        Self {
            a: t.transform_point(&Point3::from(self.a)).coords,
            b: t.transform_point(&Point3::from(self.b)).coords,
            radius: self.radius,
        }
    }
}

/// A sphere enclosing a capsule, for skipping exact distances that cannot be the smallest.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoundingSphere {
    /// Centre (m).
    pub center: Vector3<f64>,
    /// Radius (m).
    pub radius: f64,
}

impl BoundingSphere {
    /// Whether the capsules inside `self` and `other` may be nearer than `best` (m): false
    /// when the spheres alone are at least `best` apart.
    #[inline]
    pub fn may_be_nearer(&self, other: &BoundingSphere, best: f64) -> bool {
        let reach = best + self.radius + other.radius;
        reach > 0.0 && (self.center - other.center).norm_squared() < reach * reach
    }
}

/// The smallest distance so far, or infinity.
fn best_distance(best: &Option<Proximity>) -> f64 {
    best.as_ref().map_or(f64::INFINITY, |p| p.distance)
}

/// An oriented box.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct OrientedBox {
    /// Centre (m).
    pub center: Vector3<f64>,
    /// Box axes as columns.
    pub rotation: Matrix3<f64>,
    /// Half extents along the box axes (m).
    pub half_extents: Vector3<f64>,
}

impl OrientedBox {
    /// Transformed by a rigid motion.
    pub fn transformed(&self, t: &Isometry3<f64>) -> Self {
        Self {
            center: t.transform_point(&Point3::from(self.center)).coords,
            rotation: *t.rotation.to_rotation_matrix().matrix() * self.rotation,
            half_extents: self.half_extents,
        }
    }
}

/// Closest points of segments `p1 q1` and `p2 q2`: parameters `(s, t)` in [0, 1].
/// After Ericson, *Real-Time Collision Detection*, §5.1.9.
pub fn segment_segment_params(
    p1: &Vector3<f64>,
    q1: &Vector3<f64>,
    p2: &Vector3<f64>,
    q2: &Vector3<f64>,
) -> (f64, f64) {
    const EPS: f64 = 1e-14;
    let d1 = q1 - p1;
    let d2 = q2 - p2;
    let r = p1 - p2;
    let a = d1.dot(&d1);
    let e = d2.dot(&d2);
    let f = d2.dot(&r);
    if a <= EPS && e <= EPS {
        return (0.0, 0.0);
    }
    if a <= EPS {
        return (0.0, (f / e).clamp(0.0, 1.0));
    }
    let c = d1.dot(&r);
    if e <= EPS {
        return ((-c / a).clamp(0.0, 1.0), 0.0);
    }
    let b = d1.dot(&d2);
    let denom = a * e - b * b;
    let mut s = if denom > EPS * a * e {
        ((b * f - c * e) / denom).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let mut t = (b * s + f) / e;
    if t < 0.0 {
        t = 0.0;
        s = (-c / a).clamp(0.0, 1.0);
    } else if t > 1.0 {
        t = 1.0;
        s = ((b - c) / a).clamp(0.0, 1.0);
    }
    (s, t)
}

/// Distance from a point to the segment of a capsule (m), ignoring its radius.
pub fn point_segment_distance(p: &Vector3<f64>, c: &Capsule) -> f64 {
    let d = c.b - c.a;
    let len2 = d.norm_squared();
    let t = if len2 > 0.0 {
        ((p - c.a).dot(&d) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (c.a + d * t - p).norm()
}

/// Signed distance between two capsules (m).
pub fn capsule_capsule_distance(x: &Capsule, y: &Capsule) -> f64 {
    let (s, t) = segment_segment_params(&x.a, &x.b, &y.a, &y.b);
    let cx = x.a + (x.b - x.a) * s;
    let cy = y.a + (y.b - y.a) * t;
    (cx - cy).norm() - x.radius - y.radius
}

/// Signed distance from a point to a box (negative inside).
pub fn point_box_signed_distance(p: &Vector3<f64>, b: &OrientedBox) -> f64 {
    local_box_signed_distance(&(b.rotation.transpose() * (p - b.center)), &b.half_extents)
}

/// Signed distance from a point in the box frame to the box of `half` extents.
#[inline(always)]
fn local_box_signed_distance(local: &Vector3<f64>, half: &Vector3<f64>) -> f64 {
    let q = local.abs() - half;
    let outside = q.map(|v| v.max(0.0)).norm();
    let inside = q.x.max(q.y).max(q.z).min(0.0);
    outside + inside
}

/// A lower bound of [`capsule_box_distance`] from one point evaluation: the signed distance is
/// 1-Lipschitz, so no point of the segment is nearer than the midpoint less half the length.
pub fn capsule_box_lower_bound(c: &Capsule, b: &OrientedBox) -> f64 {
    let mid = (c.a + c.b) * 0.5;
    point_box_signed_distance(&mid, b) - 0.5 * (c.b - c.a).norm() - c.radius
}

/// Signed distance between a capsule and a box (m). The signed distance of a convex set is
/// convex, so its minimum along the segment is found by golden-section search, in the box
/// frame, to 1e-7 of the segment (sub-micrometre for the arm's links).
pub fn capsule_box_distance(c: &Capsule, b: &OrientedBox) -> f64 {
    let rt = b.rotation.transpose();
    let la = rt * (c.a - b.center);
    let d = rt * (c.b - c.a);
    let half = b.half_extents;
    let f = |t: f64| local_box_signed_distance(&(la + d * t), &half);
    let g = 0.5 * (5f64.sqrt() - 1.0);
    let (mut lo, mut hi) = (0.0f64, 1.0f64);
    let mut x1 = hi - g * (hi - lo);
    let mut x2 = lo + g * (hi - lo);
    let mut f1 = f(x1);
    let mut f2 = f(x2);
    while hi - lo > 1e-7 {
        if f1 <= f2 {
            hi = x2;
            x2 = x1;
            f2 = f1;
            x1 = hi - g * (hi - lo);
            f1 = f(x1);
        } else {
            lo = x1;
            x1 = x2;
            f1 = f2;
            x2 = lo + g * (hi - lo);
            f2 = f(x2);
        }
    }
    f1.min(f2).min(f(0.0)).min(f(1.0)) - c.radius
}

/// A body of the scene, for reports.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub enum Body {
    /// An arm or hand capsule (name from the config, e.g. `forearm`, `fingers`).
    Arm {
        /// Arm.
        side: Side,
        /// Capsule name.
        name: String,
    },
    /// A torso capsule.
    Torso {
        /// Capsule name.
        name: String,
    },
    /// The table.
    Table,
    /// The held object.
    Object,
}

impl fmt::Display for Body {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Body::Arm { side, name } => write!(f, "{side} {name}"),
            Body::Torso { name } => write!(f, "torso {name}"),
            Body::Table => f.write_str("table"),
            Body::Object => f.write_str("object"),
        }
    }
}

/// The closest pair of one check.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Proximity {
    /// First body.
    pub a: Body,
    /// Second body.
    pub b: Body,
    /// Signed distance (m), negative when overlapping.
    pub distance: f64,
}

/// One arm shape, attached to a frame (0..=7 DH frames, 8 the hand frame).
#[derive(Debug, Clone, PartialEq)]
pub struct LinkShape {
    /// Name.
    pub name: String,
    /// Frame index.
    pub frame: usize,
    /// Capsule in that frame.
    pub capsule: Capsule,
}

const HAND_FRAME: usize = 8;

fn side_index(side: Side) -> usize {
    match side {
        Side::Right => 0,
        Side::Left => 1,
    }
}

/// Where the held object is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ObjectPlacement {
    /// Rigidly held by a hand: the capsule is given in that hand frame.
    InHand(Side),
    /// Free in the torso frame (e.g. on the table before the grasp).
    World,
}

/// An object, enveloped by a capsule of its bounding geometry.
#[derive(Debug, Clone, PartialEq)]
pub struct HeldObject {
    /// Envelope, in the frame given by `placement`.
    pub capsule: Capsule,
    /// Frame of the envelope.
    pub placement: ObjectPlacement,
    /// Hands in contact with the object whose hand shapes are not checked against it
    /// (the holding hand is always excluded).
    pub grasped_by: Vec<Side>,
    /// Whether the object stands on the table (not checked against it): true for an object
    /// placed in the world, and for a held one being set down.
    pub on_table: bool,
}

impl HeldObject {
    /// The capsule enclosing a box with `half_extents` posed at `pose` (in the placement frame):
    /// axis along the longest box axis, radius the half-diagonal of the other two.
    pub fn from_bounding_box(
        half_extents: Vector3<f64>,
        pose: Isometry3<f64>,
        placement: ObjectPlacement,
    ) -> Result<Self, ModelError> {
        for i in 0..3 {
            if !(half_extents[i].is_finite() && half_extents[i] > 0.0) {
                return Err(ModelError::new(
                    format!("object.half_extents[{i}]"),
                    format!(
                        "expected a positive finite half extent, got {}",
                        half_extents[i]
                    ),
                ));
            }
        }
        crate::math::pose_is_valid(&pose).map_err(|m| ModelError::new("object.pose", m))?;
        let k = half_extents.imax();
        let mut axis = Vector3::zeros();
        axis[k] = half_extents[k];
        let others: Vec<f64> = (0..3)
            .filter(|&i| i != k)
            .map(|i| half_extents[i])
            .collect();
        // every box corner (±h_k, ±h_i, ±h_j) lies hypot(h_i, h_j) from the axis segment
        let radius = others[0].hypot(others[1]);
        let seg = Capsule {
            a: -axis,
            b: axis,
            radius,
        };
        let grasped_by = match placement {
            ObjectPlacement::InHand(s) => vec![s],
            ObjectPlacement::World => Vec::new(),
        };
        Ok(Self {
            capsule: seg.transformed(&pose),
            placement,
            grasped_by,
            on_table: placement == ObjectPlacement::World,
        })
    }

    /// The envelope in the torso frame, given the holding arm's hand pose.
    fn world_capsule(&self, hand_of: impl Fn(Side) -> Option<Isometry3<f64>>) -> Option<Capsule> {
        match self.placement {
            ObjectPlacement::World => Some(self.capsule),
            ObjectPlacement::InHand(s) => hand_of(s).map(|t| self.capsule.transformed(&t)),
        }
    }
}

/// Collision envelopes of the robot and its surroundings.
#[derive(Debug, Clone)]
pub struct CollisionModel {
    arm_shapes: Vec<LinkShape>,
    /// Indices of the hand shapes (on the hand frame), and whether each is a grip shape.
    hand_shapes: Vec<(usize, bool)>,
    /// Per arm (right, left): the shapes on other links that move rigidly with the hand
    /// whatever the joints (the wrist centre, the flange on the J7 axis), each with its
    /// capsule in the hand frame. Set by [`CollisionModel::attach_wrist_shapes`].
    wrist_shapes: [Vec<(usize, Capsule)>; 2],
    self_pairs: Vec<(usize, usize)>,
    torso: Vec<(String, Capsule)>,
    table: Option<OrientedBox>,
}

/// The shapes of one hand in the torso frame (from [`CollisionModel::pose_hand`] or
/// [`CollisionModel::hand_of`]): the hand's own, then the arm shapes that move rigidly with it
/// (wrist and flange), all fixed by the hand pose alone.
#[derive(Debug, Clone)]
pub struct PosedHand {
    /// Arm.
    pub side: Side,
    /// `(index into the arm shapes, capsule in the torso frame, grip shape)` of each shape.
    pub shapes: Vec<(usize, Capsule, bool)>,
}

/// The arm capsules of one arm in the torso frame.
#[derive(Debug, Clone)]
pub struct PosedArm {
    /// Arm.
    pub side: Side,
    /// Capsules in the torso frame, in the order of the model's arm shapes.
    pub capsules: Vec<Capsule>,
    /// Hand pose in the torso frame.
    pub hand: Isometry3<f64>,
}

/// The state to check: configurations of the arms that take part, and the object.
#[derive(Debug, Clone, Copy, Default)]
pub struct SceneState<'a> {
    /// Right arm configuration (absent: the arm is not checked).
    pub right: Option<&'a JointVector>,
    /// Left arm configuration.
    pub left: Option<&'a JointVector>,
    /// The object, if any.
    pub object: Option<&'a HeldObject>,
}

/// Result of all checks: the closest pair of each category (None when the category has no
/// pair in this state).
#[derive(Debug, Clone, PartialEq, Serialize, Default)]
pub struct DistanceReport {
    /// Right arm vs. left arm.
    pub arm_arm: Option<Proximity>,
    /// Arms vs. torso.
    pub arm_torso: Option<Proximity>,
    /// Arms vs. table.
    pub arm_table: Option<Proximity>,
    /// Arms vs. object.
    pub arm_object: Option<Proximity>,
    /// Object vs. torso, and vs. table when held (an object placed in the world is taken to
    /// rest on the table).
    pub object_environment: Option<Proximity>,
    /// Within one arm (non-adjacent links).
    pub self_collision: Option<Proximity>,
}

impl DistanceReport {
    /// The closest pair over all categories.
    pub fn min(&self) -> Option<&Proximity> {
        [
            &self.arm_arm,
            &self.arm_torso,
            &self.arm_table,
            &self.arm_object,
            &self.object_environment,
            &self.self_collision,
        ]
        .into_iter()
        .flatten()
        .min_by(|a, b| a.distance.total_cmp(&b.distance))
    }

    /// Whether any pair is closer than `margin` (m).
    pub fn in_collision(&self, margin: f64) -> bool {
        self.min().is_some_and(|p| p.distance < margin)
    }
}

fn keep_min(
    slot: &mut Option<Proximity>,
    a: impl FnOnce() -> Body,
    b: impl FnOnce() -> Body,
    d: f64,
) {
    if slot.as_ref().is_none_or(|p| d < p.distance) {
        *slot = Some(Proximity {
            a: a(),
            b: b(),
            distance: d,
        });
    }
}

fn frame_index(name: &str) -> Option<usize> {
    if name == "hand" {
        return Some(HAND_FRAME);
    }
    name.strip_prefix("link")?
        .parse::<usize>()
        .ok()
        .filter(|i| *i <= 7)
}

impl CollisionModel {
    /// Build from the (validated) config.
    pub fn from_config(cfg: &RobotConfig) -> Result<Self, ModelError> {
        let mut arm_shapes = Vec::new();
        for (i, c) in cfg.arm_collision.capsules.iter().enumerate() {
            let frame = frame_index(&c.frame).ok_or_else(|| {
                ModelError::new(
                    format!("arm_collision.capsules[{i}].frame"),
                    format!("expected link0..link7 or hand, got `{}`", c.frame),
                )
            })?;
            arm_shapes.push(LinkShape {
                name: c.name.clone(),
                frame,
                capsule: Capsule {
                    a: Vector3::from(c.a),
                    b: Vector3::from(c.b),
                    radius: c.radius,
                },
            });
        }
        // a grip shape holds the grasp centre (the hand frame's origin): the finger envelope
        let hand_shapes = arm_shapes
            .iter()
            .enumerate()
            .filter(|(_, s)| s.frame == HAND_FRAME)
            .map(|(i, s)| {
                (
                    i,
                    point_segment_distance(&Vector3::zeros(), &s.capsule) < s.capsule.radius,
                )
            })
            .collect();
        let allowed = &cfg.arm_collision.allowed_self_contacts;
        let mut self_pairs = Vec::new();
        for i in 0..arm_shapes.len() {
            for j in i + 1..arm_shapes.len() {
                let (a, b) = (&arm_shapes[i], &arm_shapes[j]);
                // the hand frame sits on link 7 for adjacency
                let (fa, fb) = (a.frame.min(7), b.frame.min(7));
                if fa.abs_diff(fb) < 3 {
                    continue;
                }
                let listed = allowed.iter().any(|p| {
                    (p[0] == a.name && p[1] == b.name) || (p[1] == a.name && p[0] == b.name)
                });
                if !listed {
                    self_pairs.push((i, j));
                }
            }
        }
        let torso = cfg
            .torso
            .capsules
            .iter()
            .map(|c| {
                (
                    c.name.clone(),
                    Capsule {
                        a: Vector3::from(c.a),
                        b: Vector3::from(c.b),
                        radius: c.radius,
                    },
                )
            })
            .collect();
        let table = cfg.table.enabled.then(|| OrientedBox {
            center: Vector3::from(cfg.table.center),
            rotation: *Rotation3::from_axis_angle(&Vector3::z_axis(), cfg.table.yaw).matrix(),
            half_extents: Vector3::from(cfg.table.half_extents),
        });
        Ok(Self {
            arm_shapes,
            hand_shapes,
            wrist_shapes: [Vec::new(), Vec::new()],
            self_pairs,
            torso,
            table,
        })
    }

    /// The arm shapes (same for both arms).
    pub fn arm_shapes(&self) -> &[LinkShape] {
        &self.arm_shapes
    }

    /// The table box, if enabled.
    pub fn table(&self) -> Option<&OrientedBox> {
        self.table.as_ref()
    }

    /// The torso capsules, by name, in the order of the config.
    pub fn torso(&self) -> &[(String, Capsule)] {
        &self.torso
    }

    /// Whether arm shape `i` is one of the hand's own (on the hand frame).
    pub fn is_hand_shape(&self, i: usize) -> bool {
        self.arm_shapes
            .get(i)
            .is_some_and(|s| s.frame == HAND_FRAME)
    }

    /// Whether arm shape `i` is a *grip shape*: a hand shape whose envelope holds the grasp
    /// centre (the hand frame's origin), i.e. the envelope of the fingers that close on the
    /// object there. The default hand has one, `fingers`; its `palm` is not.
    pub fn is_grip_shape(&self, i: usize) -> bool {
        self.hand_shapes.iter().any(|&(k, grip)| k == i && grip)
    }

    /// Find, for each arm, the shapes on links 1–7 that keep their pose in the hand frame at
    /// every configuration (a shape on the J7 axis, the wrist centre): posed from the hand
    /// alone, they join the hand in [`PosedHand`]. Checked numerically at a few
    /// configurations (1e-9 m).
    pub fn attach_wrist_shapes(&mut self, arms: &[ArmModel; 2]) {
        for arm in arms {
            let mid: JointVector = std::array::from_fn(|j| 0.5 * (arm.lower[j] + arm.upper[j]));
            let probes: Vec<JointVector> = [0.0, 0.37, -0.61]
                .iter()
                .map(|&t| {
                    std::array::from_fn(|j| {
                        let half = 0.5 * (arm.upper[j] - arm.lower[j]);
                        mid[j] + t * half * (1.0 - 0.1 * j as f64)
                    })
                })
                .collect();
            let in_hand = |q: &JointVector, i: usize| {
                let f = arm.link_frames_unchecked(q);
                let shape = &self.arm_shapes[i];
                let hand = f[HAND_FRAME].to_isometry();
                let link = f[shape.frame].to_isometry();
                shape.capsule.transformed(&(hand.inverse() * link))
            };
            let rigid = (0..self.arm_shapes.len())
                .filter(|&i| (1..HAND_FRAME).contains(&self.arm_shapes[i].frame))
                .filter_map(|i| {
                    let c = in_hand(&probes[0], i);
                    let same = probes[1..].iter().all(|q| {
                        let d = in_hand(q, i);
                        (d.a - c.a).norm() < 1e-9 && (d.b - c.b).norm() < 1e-9
                    });
                    same.then_some((i, c))
                })
                .collect();
            self.wrist_shapes[side_index(arm.side)] = rigid;
        }
    }

    /// The hand's shapes and the wrist shapes of `side` for the hand pose `hand` (torso
    /// frame), without the rest of the arm.
    pub fn pose_hand(&self, side: Side, hand: &Isometry3<f64>) -> PosedHand {
        let own = self
            .hand_shapes
            .iter()
            .map(|&(i, grip)| (i, self.arm_shapes[i].capsule.transformed(hand), grip));
        let wrist = self.wrist_shapes[side_index(side)]
            .iter()
            .map(|(i, c)| (*i, c.transformed(hand), false));
        PosedHand {
            side,
            shapes: own.chain(wrist).collect(),
        }
    }

    /// The hand and wrist shapes of a posed arm.
    pub fn hand_of(&self, p: &PosedArm) -> PosedHand {
        let own = self
            .hand_shapes
            .iter()
            .map(|&(i, grip)| (i, p.capsules[i], grip));
        let wrist = self.wrist_shapes[side_index(p.side)]
            .iter()
            .map(|(i, _)| (*i, p.capsules[*i], false));
        PosedHand {
            side: p.side,
            shapes: own.chain(wrist).collect(),
        }
    }

    /// Closest pair between the wrist shapes of a hand (the arm shapes in [`PosedHand`],
    /// not the hand's own) and the object's envelope (torso frame): the same pairs
    /// [`CollisionModel::arm_object`] checks, fixed by the hand pose.
    pub fn wrist_object(&self, h: &PosedHand, object: &Capsule) -> Option<Proximity> {
        let mut best = None;
        for (i, c, _) in &h.shapes {
            if self.arm_shapes[*i].frame == HAND_FRAME {
                continue;
            }
            let d = capsule_capsule_distance(c, object);
            keep_min(&mut best, || self.arm_body(h.side, *i), || Body::Object, d);
        }
        best
    }

    /// Closest pair between two hands, every hand shape of one against every hand shape of
    /// the other (fingers included: two hands on one object must not touch each other).
    pub fn hand_hand(&self, a: &PosedHand, b: &PosedHand) -> Option<Proximity> {
        let mut best = None;
        for (i, ca, _) in &a.shapes {
            for (j, cb, _) in &b.shapes {
                let d = capsule_capsule_distance(ca, cb);
                keep_min(
                    &mut best,
                    || self.arm_body(a.side, *i),
                    || self.arm_body(b.side, *j),
                    d,
                );
            }
        }
        best
    }

    /// Closest pair between a hand that holds the object and the object's bounding box
    /// (torso frame): its grip shapes wrap the object and are left out; its other own shapes
    /// (the palm; not the wrist shapes, which keep the clearance from the object's envelope:
    /// [`CollisionModel::wrist_object`]) may touch the box but not enter it. The box, not the looser capsule around it: the
    /// palm rests on the object by design, and the capsule bulges past the box's faces (by
    /// the whole radius at its ends). `None` when the hand has no other shape.
    pub fn holding_hand_object(&self, h: &PosedHand, object: &OrientedBox) -> Option<Proximity> {
        let mut best = None;
        for (i, c, grip) in &h.shapes {
            if *grip || self.arm_shapes[*i].frame != HAND_FRAME {
                continue;
            }
            let d = capsule_box_distance(c, object);
            keep_min(&mut best, || self.arm_body(h.side, *i), || Body::Object, d);
        }
        best
    }

    /// Pose the arm capsules for configuration `q` (checked against the limits).
    pub fn pose_arm(&self, arm: &ArmModel, q: &JointVector) -> Result<PosedArm, JointError> {
        let frames = arm.link_frames(q)?;
        let capsules = self
            .arm_shapes
            .iter()
            .map(|s| {
                let f = &frames[s.frame];
                Capsule {
                    a: f.transform_point(&s.capsule.a),
                    b: f.transform_point(&s.capsule.b),
                    radius: s.capsule.radius,
                }
            })
            .collect();
        Ok(PosedArm {
            side: arm.side,
            capsules,
            hand: frames[HAND_FRAME].to_isometry(),
        })
    }

    /// The body of arm shape `i` of arm `side`, for reports.
    pub fn arm_body(&self, side: Side, i: usize) -> Body {
        Body::Arm {
            side,
            name: self.arm_shapes[i].name.clone(),
        }
    }

    /// Closest pair between the two arms.
    pub fn arm_arm(&self, r: &PosedArm, l: &PosedArm) -> Option<Proximity> {
        self.arm_arm_except(r, l, |_, _| false)
    }

    /// Closest pair between the two arms, leaving out the shape pairs `(i, j)` (indices into
    /// [`Self::arm_shapes`]) for which `skip` holds, e.g. two hands that hold one object.
    pub fn arm_arm_except(
        &self,
        r: &PosedArm,
        l: &PosedArm,
        skip: impl Fn(usize, usize) -> bool,
    ) -> Option<Proximity> {
        let mut best = None;
        let spheres_l: Vec<BoundingSphere> =
            l.capsules.iter().map(Capsule::bounding_sphere).collect();
        for (i, a) in r.capsules.iter().enumerate() {
            let sa = a.bounding_sphere();
            for (j, b) in l.capsules.iter().enumerate() {
                if skip(i, j) || !sa.may_be_nearer(&spheres_l[j], best_distance(&best)) {
                    continue;
                }
                let d = capsule_capsule_distance(a, b);
                keep_min(
                    &mut best,
                    || self.arm_body(r.side, i),
                    || self.arm_body(l.side, j),
                    d,
                );
            }
        }
        best
    }

    /// Closest pair between an arm (links from frame 2 on; the base and shoulder housings are
    /// mounted on the torso) and the torso.
    pub fn arm_torso(&self, p: &PosedArm) -> Option<Proximity> {
        let mut best = None;
        for (i, a) in p.capsules.iter().enumerate() {
            if self.arm_shapes[i].frame < 2 {
                continue;
            }
            let sa = a.bounding_sphere();
            for (name, t) in &self.torso {
                if !sa.may_be_nearer(&t.bounding_sphere(), best_distance(&best)) {
                    continue;
                }
                let d = capsule_capsule_distance(a, t);
                keep_min(
                    &mut best,
                    || self.arm_body(p.side, i),
                    || Body::Torso { name: name.clone() },
                    d,
                );
            }
        }
        best
    }

    /// Closest pair between an arm and the table.
    pub fn arm_table(&self, p: &PosedArm) -> Option<Proximity> {
        let table = self.table.as_ref()?;
        let mut best: Option<Proximity> = None;
        // most links are far above the table: visited nearest bound first, one point evaluation
        // each says which cannot be the closest
        let mut order: Vec<(f64, usize)> = p
            .capsules
            .iter()
            .enumerate()
            .map(|(i, a)| (capsule_box_lower_bound(a, table), i))
            .collect();
        order.sort_by(|x, y| x.0.total_cmp(&y.0));
        for (bound, i) in order {
            if best.as_ref().is_some_and(|b| bound >= b.distance) {
                break;
            }
            let d = capsule_box_distance(&p.capsules[i], table);
            keep_min(&mut best, || self.arm_body(p.side, i), || Body::Table, d);
        }
        best
    }

    /// Closest pair between an arm and the object envelope (`object` in the torso frame);
    /// hand shapes of `skip_hand` arms are not checked.
    pub fn arm_object(&self, p: &PosedArm, object: &Capsule, skip_hand: bool) -> Option<Proximity> {
        let mut best = None;
        let so = object.bounding_sphere();
        for (i, a) in p.capsules.iter().enumerate() {
            if skip_hand && self.arm_shapes[i].frame == HAND_FRAME {
                continue;
            }
            if !so.may_be_nearer(&a.bounding_sphere(), best_distance(&best)) {
                continue;
            }
            let d = capsule_capsule_distance(a, object);
            keep_min(&mut best, || self.arm_body(p.side, i), || Body::Object, d);
        }
        best
    }

    /// Closest pair of non-adjacent shapes within one arm.
    pub fn self_collision(&self, p: &PosedArm) -> Option<Proximity> {
        let mut best = None;
        let spheres: Vec<BoundingSphere> =
            p.capsules.iter().map(Capsule::bounding_sphere).collect();
        for &(i, j) in &self.self_pairs {
            if !spheres[i].may_be_nearer(&spheres[j], best_distance(&best)) {
                continue;
            }
            let d = capsule_capsule_distance(&p.capsules[i], &p.capsules[j]);
            keep_min(
                &mut best,
                || self.arm_body(p.side, i),
                || self.arm_body(p.side, j),
                d,
            );
        }
        best
    }

    /// Run every check that applies to `state`.
    pub fn distances(
        &self,
        model: &crate::model::RobotModel,
        state: &SceneState<'_>,
    ) -> Result<DistanceReport, CollisionError> {
        let mut posed: Vec<PosedArm> = Vec::with_capacity(2);
        for (side, q) in [(Side::Right, state.right), (Side::Left, state.left)] {
            if let Some(q) = q {
                posed.push(self.pose_arm(model.arm(side), q)?);
            }
        }
        let mut rep = DistanceReport::default();
        if posed.len() == 2 {
            rep.arm_arm = self.arm_arm(&posed[0], &posed[1]);
        }
        let min_of = |slot: &mut Option<Proximity>, p: Option<Proximity>| {
            if let Some(p) = p
                && slot.as_ref().is_none_or(|s| p.distance < s.distance)
            {
                *slot = Some(p);
            }
        };
        for p in &posed {
            min_of(&mut rep.arm_torso, self.arm_torso(p));
            min_of(&mut rep.arm_table, self.arm_table(p));
            min_of(&mut rep.self_collision, self.self_collision(p));
        }
        if let Some(obj) = state.object {
            let hand_of = |s: Side| posed.iter().find(|p| p.side == s).map(|p| p.hand);
            let world = obj
                .world_capsule(hand_of)
                .ok_or(CollisionError::HolderMissing)?;
            for p in &posed {
                let skip = obj.grasped_by.contains(&p.side);
                min_of(&mut rep.arm_object, self.arm_object(p, &world, skip));
            }
            for (name, t) in &self.torso {
                let d = capsule_capsule_distance(&world, t);
                keep_min(
                    &mut rep.object_environment,
                    || Body::Object,
                    || Body::Torso { name: name.clone() },
                    d,
                );
            }
            if let Some(table) = &self.table
                && !obj.on_table
            {
                let d = capsule_box_distance(&world, table);
                keep_min(
                    &mut rep.object_environment,
                    || Body::Object,
                    || Body::Table,
                    d,
                );
            }
        }
        Ok(rep)
    }
}

/// Errors of the collision checks.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CollisionError {
    /// A configuration is invalid.
    #[error(transparent)]
    Joint(#[from] JointError),
    /// The object is held by an arm whose configuration was not given.
    #[error("the object is held by an arm whose configuration is not in the state")]
    HolderMissing,
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::RobotModel;
    use rand::rngs::StdRng;
    use rand::{RngExt, SeedableRng};

    fn v(x: f64, y: f64, z: f64) -> Vector3<f64> {
        Vector3::new(x, y, z)
    }

    #[test]
    fn segment_distances_match_hand_cases() {
        // parallel offset segments
        let a = Capsule {
            a: v(0.0, 0.0, 0.0),
            b: v(1.0, 0.0, 0.0),
            radius: 0.1,
        };
        let b = Capsule {
            a: v(0.5, 1.0, 0.0),
            b: v(2.0, 1.0, 0.0),
            radius: 0.2,
        };
        assert!((capsule_capsule_distance(&a, &b) - 0.7).abs() < 1e-12);
        // crossing segments, axes 0.5 apart, radii 0.1 + 0
        let c = Capsule {
            a: v(0.5, -1.0, 0.5),
            b: v(0.5, 1.0, 0.5),
            radius: 0.0,
        };
        assert!((capsule_capsule_distance(&a, &c) - 0.4).abs() < 1e-12);
        // end point to end point
        let d = Capsule {
            a: v(2.0, 0.0, 0.0),
            b: v(3.0, 0.0, 0.0),
            radius: 0.0,
        };
        assert!((capsule_capsule_distance(&a, &d) - 0.9).abs() < 1e-12);
        // spheres
        let s1 = Capsule::sphere(v(0.0, 0.0, 0.0), 0.5);
        let s2 = Capsule::sphere(v(0.0, 0.0, 2.0), 0.5);
        assert!((capsule_capsule_distance(&s1, &s2) - 1.0).abs() < 1e-12);
        // overlap is negative
        let s3 = Capsule::sphere(v(0.0, 0.0, 0.8), 0.5);
        assert!((capsule_capsule_distance(&s1, &s3) + 0.2).abs() < 1e-12);
    }

    #[test]
    fn segment_distance_agrees_with_brute_force() {
        use rand::{RngExt, SeedableRng, rngs::StdRng};
        let mut rng = StdRng::seed_from_u64(5);
        let mut r = || {
            v(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
            )
        };
        for _ in 0..200 {
            let (p1, q1, p2, q2) = (r(), r(), r(), r());
            let c1 = Capsule {
                a: p1,
                b: q1,
                radius: 0.0,
            };
            let c2 = Capsule {
                a: p2,
                b: q2,
                radius: 0.0,
            };
            let d = capsule_capsule_distance(&c1, &c2);
            let mut brute = f64::INFINITY;
            for i in 0..=200 {
                let x = p1 + (q1 - p1) * (i as f64 / 200.0);
                for j in 0..=200 {
                    let y = p2 + (q2 - p2) * (j as f64 / 200.0);
                    brute = brute.min((x - y).norm());
                }
            }
            assert!(d <= brute + 1e-12 && d > brute - 0.02, "{d} vs {brute}");
        }
    }

    #[test]
    fn capsule_box_distance_cases() {
        let b = OrientedBox {
            center: v(0.0, 0.0, 0.0),
            rotation: Matrix3::identity(),
            half_extents: v(1.0, 1.0, 0.5),
        };
        // above the top face
        let c = Capsule {
            a: v(-0.5, 0.0, 1.0),
            b: v(0.5, 0.0, 1.2),
            radius: 0.1,
        };
        assert!((capsule_box_distance(&c, &b) - 0.4).abs() < 1e-9);
        // beside a vertical edge, diagonal
        let c = Capsule {
            a: v(2.0, 2.0, -0.2),
            b: v(2.0, 2.0, 0.2),
            radius: 0.0,
        };
        assert!((capsule_box_distance(&c, &b) - 2f64.sqrt()).abs() < 1e-9);
        // penetrating: centre inside, 0.3 below the top face
        let c = Capsule::sphere(v(0.0, 0.0, 0.2), 0.1);
        assert!((capsule_box_distance(&c, &b) + 0.4).abs() < 1e-9);
        // rotated box (45° yaw): corner along x at √2
        let rb = OrientedBox {
            rotation: *Rotation3::from_axis_angle(&Vector3::z_axis(), std::f64::consts::FRAC_PI_4)
                .matrix(),
            ..b
        };
        let c = Capsule::sphere(v(2.0, 0.0, 0.0), 0.0);
        assert!((capsule_box_distance(&c, &rb) - (2.0 - 2f64.sqrt())).abs() < 1e-9);
    }

    #[test]
    fn pruned_checks_find_the_same_closest_pairs_as_every_pair() {
        use rand::{RngExt, SeedableRng, rngs::StdRng};
        let m = RobotModel::default_herb();
        let cm = m.collision();
        let object = HeldObject::from_bounding_box(
            Vector3::new(0.05, 0.05, 0.12),
            Isometry3::translation(0.0, 0.0, 0.05),
            ObjectPlacement::InHand(Side::Right),
        )
        .unwrap();
        let mut rng = StdRng::seed_from_u64(17);
        let min_of = |ds: &mut dyn Iterator<Item = f64>| ds.fold(f64::INFINITY, f64::min);
        for _ in 0..400 {
            let q = |side: Side, rng: &mut StdRng| -> JointVector {
                let a = m.arm(side);
                std::array::from_fn(|i| rng.random_range(a.lower[i]..=a.upper[i]))
            };
            let (qr, ql) = (q(Side::Right, &mut rng), q(Side::Left, &mut rng));
            let (r, l) = (
                cm.pose_arm(m.arm(Side::Right), &qr).unwrap(),
                cm.pose_arm(m.arm(Side::Left), &ql).unwrap(),
            );
            let d = |p: Option<Proximity>| p.map_or(f64::INFINITY, |p| p.distance);
            // every pair, no pruning
            let arm_arm = min_of(&mut r.capsules.iter().flat_map(|a| {
                l.capsules
                    .iter()
                    .map(move |b| capsule_capsule_distance(a, b))
            }));
            assert_eq!(d(cm.arm_arm(&r, &l)), arm_arm);
            for p in [&r, &l] {
                let table = cm.table.as_ref().unwrap();
                let t = min_of(&mut p.capsules.iter().map(|c| capsule_box_distance(c, table)));
                assert_eq!(d(cm.arm_table(p)), t);
                let s = min_of(
                    &mut cm
                        .self_pairs
                        .iter()
                        .map(|&(i, j)| capsule_capsule_distance(&p.capsules[i], &p.capsules[j])),
                );
                assert_eq!(d(cm.self_collision(p)), s);
                let torso = min_of(&mut p.capsules.iter().enumerate().flat_map(|(i, a)| {
                    let skip = cm.arm_shapes[i].frame < 2;
                    cm.torso
                        .iter()
                        .filter(move |_| !skip)
                        .map(move |(_, t)| capsule_capsule_distance(a, t))
                }));
                assert_eq!(d(cm.arm_torso(p)), torso);
                let world = object.capsule.transformed(&r.hand);
                let o = min_of(
                    &mut p
                        .capsules
                        .iter()
                        .map(|c| capsule_capsule_distance(c, &world)),
                );
                assert_eq!(d(cm.arm_object(p, &world, false)), o);
            }
        }
    }

    #[test]
    fn home_is_collision_free() {
        let m = RobotModel::default_herb();
        let (r, l) = (m.arm(Side::Right).home, m.arm(Side::Left).home);
        let rep = m
            .collision()
            .distances(
                &m,
                &SceneState {
                    right: Some(&r),
                    left: Some(&l),
                    object: None,
                },
            )
            .unwrap();
        assert!(!rep.in_collision(0.0), "{:?}", rep.min());
        assert!(rep.arm_arm.is_some() && rep.arm_torso.is_some() && rep.arm_table.is_some());
    }

    #[test]
    fn arms_reaching_into_each_other_and_into_the_table_collide() {
        let m = RobotModel::default_herb();
        let cm = m.collision();
        // both arms straight forward and swung towards the middle (J1 axis forward, J2 about
        // the base y axis: q2 < 0 lifts, rotations of J1 by ±π/2 swing sideways)
        let r = [std::f64::consts::FRAC_PI_2, 0.4, 0.0, 0.0, 0.0, 0.0, 0.0];
        let l = [-std::f64::consts::FRAC_PI_2, 0.4, 0.0, 0.0, 0.0, 0.0, 0.0];
        let pr = cm.pose_arm(m.arm(Side::Right), &r).unwrap();
        let pl = cm.pose_arm(m.arm(Side::Left), &l).unwrap();
        let yr = pr.hand.translation.y;
        let yl = pl.hand.translation.y;
        // the two hands cross the mid plane
        assert!(yr > 0.0 && yl < 0.0, "{yr} {yl}");
        assert!(cm.arm_arm(&pr, &pl).unwrap().distance < 0.0);
        // arm pointing down (q2 = π/2 → along x0 = down) with the hand in the table
        let down = [0.0, 1.2, 0.0, 0.0, 0.0, 0.0, 0.0];
        let pd = cm.pose_arm(m.arm(Side::Right), &down).unwrap();
        let table = cm.arm_table(&pd).unwrap();
        assert!(table.distance < 0.0, "{table:?}");
    }

    #[test]
    fn held_object_moves_with_the_hand_and_is_not_checked_against_its_holder() {
        let m = RobotModel::default_herb();
        let r = m.arm(Side::Right).home;
        let l = m.arm(Side::Left).home;
        let obj = HeldObject::from_bounding_box(
            v(0.05, 0.05, 0.1),
            Isometry3::identity(),
            ObjectPlacement::InHand(Side::Right),
        )
        .unwrap();
        let rep = m
            .collision()
            .distances(
                &m,
                &SceneState {
                    right: Some(&r),
                    left: Some(&l),
                    object: Some(&obj),
                },
            )
            .unwrap();
        let p = rep.arm_object.unwrap();
        // the object sits in the right hand; the closest arm body is not a right-hand shape
        if let Body::Arm {
            side: Side::Right,
            name,
        } = &p.a
        {
            assert!(name != "palm" && name != "fingers", "{p:?}");
        }
        // object held by an arm whose configuration is missing
        let err = m
            .collision()
            .distances(
                &m,
                &SceneState {
                    right: None,
                    left: Some(&l),
                    object: Some(&obj),
                },
            )
            .unwrap_err();
        assert_eq!(err, CollisionError::HolderMissing);
        assert!(
            HeldObject::from_bounding_box(
                v(0.0, 0.1, 0.1),
                Isometry3::identity(),
                ObjectPlacement::World
            )
            .is_err()
        );
    }

    #[test]
    fn handover_object_touches_the_receiving_hand_unless_it_grasps_it() {
        use crate::ik::IkOptions;
        use nalgebra::{Translation3, UnitQuaternion};
        let m = RobotModel::default_herb();
        // hands facing each other across the mid plane, 0.7 m ahead, 0.95 m high; the right
        // hand approaches along +y, the left along −y, grasp centres 8 cm apart
        let mid = Vector3::new(0.7, 0.0125, 0.95);
        let right_pose = Isometry3::from_parts(
            Translation3::from(mid - Vector3::new(0.0, 0.04, 0.0)),
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), -std::f64::consts::FRAC_PI_2),
        );
        let left_pose = Isometry3::from_parts(
            Translation3::from(mid + Vector3::new(0.0, 0.04, 0.0)),
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_2),
        );
        assert!((right_pose.rotation * Vector3::z()).y > 0.99);
        let o = IkOptions::default();
        let qr = m
            .solve_ik(Side::Right, &right_pose, &m.arm(Side::Right).home, &o)
            .unwrap()
            .q;
        let ql = m
            .solve_ik(Side::Left, &left_pose, &m.arm(Side::Left).home, &o)
            .unwrap()
            .q;
        // a 12 cm long object held by the right hand, its axis along the approach, from 3 cm
        // before to 9 cm beyond the grasp centre
        let mut obj = HeldObject::from_bounding_box(
            v(0.03, 0.03, 0.06),
            Isometry3::translation(0.0, 0.0, 0.03),
            ObjectPlacement::InHand(Side::Right),
        )
        .unwrap();
        let state = SceneState {
            right: Some(&qr),
            left: Some(&ql),
            object: Some(&obj),
        };
        let rep = m.collision().distances(&m, &state).unwrap();
        let p = rep.arm_object.clone().unwrap();
        assert!(p.distance < 0.0, "{p:?}");
        assert!(
            matches!(&p.a, Body::Arm { side: Side::Left, name } if name == "fingers" || name == "palm"),
            "{p:?}"
        );
        // the hands themselves are within reach of each other: fingers overlap
        assert!(rep.arm_arm.as_ref().unwrap().distance < 0.0);
        // once the left hand grasps it too, only the rest of the left arm is checked
        obj.grasped_by.push(Side::Left);
        let state = SceneState {
            right: Some(&qr),
            left: Some(&ql),
            object: Some(&obj),
        };
        let rep = m.collision().distances(&m, &state).unwrap();
        let p = rep.arm_object.unwrap();
        assert!(p.distance > 0.0, "{p:?}");
    }

    #[test]
    fn the_finger_envelope_is_the_grip_shape_and_hands_pose_without_the_arm() {
        let m = RobotModel::default_herb();
        let cm = m.collision();
        let name = |i: usize| cm.arm_shapes()[i].name.as_str();
        let grips: Vec<&str> = (0..cm.arm_shapes().len())
            .filter(|&i| cm.is_grip_shape(i))
            .map(name)
            .collect();
        assert_eq!(grips, ["fingers"]);
        // the hand's own shapes, then the wrist centre and the flange (on the J7 axis): posed
        // from the hand alone, they agree with the arm's FK at any configuration
        let mut rng = StdRng::seed_from_u64(5);
        for side in [Side::Right, Side::Left] {
            let arm = m.arm(side);
            for _ in 0..50 {
                let q: JointVector =
                    std::array::from_fn(|j| rng.random_range(arm.lower[j]..=arm.upper[j]));
                let posed = cm.pose_arm(arm, &q).unwrap();
                let (a, b) = (cm.hand_of(&posed), cm.pose_hand(side, &posed.hand));
                let names: Vec<&str> = a.shapes.iter().map(|s| name(s.0)).collect();
                assert_eq!(names, ["palm", "fingers", "wrist", "flange"]);
                for ((i, ca, ga), (j, cb, gb)) in a.shapes.iter().zip(&b.shapes) {
                    assert_eq!((i, ga), (j, gb));
                    assert!((ca.a - cb.a).norm() < 1e-9 && (ca.b - cb.b).norm() < 1e-9);
                }
            }
        }
        assert!(
            (point_segment_distance(&v(0.0, 0.0, 1.0), &cm.arm_shapes()[0].capsule) - 1.14).abs()
                < 1e-12
        );
    }

    #[test]
    fn two_hands_and_a_holding_palm_are_checked_shape_by_shape() {
        let m = RobotModel::default_herb();
        let cm = m.collision();
        let hand = |x: f64, y: f64, z: f64, about_x: f64| {
            Isometry3::from_parts(
                nalgebra::Translation3::new(x, y, z),
                nalgebra::UnitQuaternion::from_axis_angle(&Vector3::x_axis(), about_x),
            )
        };
        // palms facing across y (right approaches +y, left −y), grasp centres 10 cm apart
        let half_pi = std::f64::consts::FRAC_PI_2;
        let r = cm.pose_hand(Side::Right, &hand(0.7, -0.05, 0.9, -half_pi));
        let l = cm.pose_hand(Side::Left, &hand(0.7, 0.05, 0.9, half_pi));
        let p = cm.hand_hand(&r, &l).unwrap();
        // the finger segments (vertical here: the hands' y) lie 0.01 inside each grasp
        // centre, 0.08 apart, radii 0.04 each: just touching
        assert!(p.distance.abs() < 1e-12, "{p:?}");
        assert!(matches!(&p.a, Body::Arm { side: Side::Right, name } if name == "fingers"));
        // 0.35 m higher instead
        let l_far = cm.pose_hand(Side::Left, &hand(0.7, 0.05, 1.25, half_pi));
        // the segments (±0.025 m about their centres) then end 0.30 m apart in height
        let d = 0.08f64.hypot(0.30) - 0.08;
        assert!((cm.hand_hand(&r, &l_far).unwrap().distance - d).abs() < 1e-12);
        // a 10 cm cube whose near face is on the grasp centre: the palm ends 2.5 cm before it
        let cube = |y: f64| OrientedBox {
            center: Vector3::new(0.7, y, 0.9),
            rotation: Matrix3::identity(),
            half_extents: v(0.05, 0.05, 0.05),
        };
        let d = cm.holding_hand_object(&r, &cube(0.0)).unwrap();
        assert!(matches!(&d.a, Body::Arm { name, .. } if name == "palm") && d.b == Body::Object);
        assert!((d.distance - 0.025).abs() < 1e-6, "{d:?}");
        // pushed 4 cm onto the hand, the palm is 1.5 cm inside
        let deeper = cm.holding_hand_object(&r, &cube(-0.04)).unwrap();
        assert!((deeper.distance + 0.015).abs() < 1e-6, "{deeper:?}");
        // a box moves like a capsule
        let t = Isometry3::from_parts(
            nalgebra::Translation3::new(0.1, 0.2, 0.3),
            nalgebra::UnitQuaternion::from_euler_angles(0.3, -0.2, 1.1),
        );
        let moved = cube(0.0).transformed(&t);
        let c = Capsule::sphere(v(0.7, 0.0, 0.9 + 0.08), 0.01);
        let d0 = capsule_box_distance(&c, &cube(0.0));
        assert!((capsule_box_distance(&c.transformed(&t), &moved) - d0).abs() < 1e-6);
    }

    #[test]
    fn out_of_limit_configuration_is_an_error() {
        let m = RobotModel::default_herb();
        let mut q = m.arm(Side::Right).home;
        q[0] = 2.7;
        let err = m
            .collision()
            .distances(
                &m,
                &SceneState {
                    right: Some(&q),
                    ..Default::default()
                },
            )
            .unwrap_err();
        assert!(err.to_string().contains("joint 1"), "{err}");
    }
}
