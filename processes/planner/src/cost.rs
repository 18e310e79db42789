//! The cost of a candidate giver hand pose (paper eqs. 1–5) and the penalties of infeasible
//! vertices.
//!
//! A feasible vertex costs eq. 5 (rad) or the move time (s), both below
//! [`COLLISION_PENALTY`]. Infeasible vertices stay finite and ordered so that the simplex is
//! steered back: a colliding vertex costs `COLLISION_PENALTY + PENETRATION_WEIGHT · depth +
//! motion` (less penetration is better, and among equal penetrations less motion); a vertex
//! some arm cannot reach costs `UNREACHABLE_PENALTY` per arm plus `REACH_WEIGHT ·` the wrist
//! centre's distance outside the arm's reach shell (or, when the wrist is within the shell but
//! the joint limits block, `LIMIT_WEIGHT ·` its distance from the middle of the shell).

use nalgebra::Isometry3;
use robot::collision::{
    Body, CollisionError, CollisionModel, HeldObject, OrientedBox, PosedHand, Proximity, SceneState,
};
use robot::math::Frame;
use robot::timing::max_displacement;
use robot::{IkError, IkSolution, JointVector, Side};

use crate::pose::{PoseVector, isometry_of, position_of, rotation_of};
use crate::problem::{CostMetric, Direction, Problem, ReachShell};

/// Cost of a vertex with NaN or infinite components.
pub const INVALID_VERTEX_COST: f64 = 1e9;
/// Base cost of each arm that cannot reach its pose.
pub const UNREACHABLE_PENALTY: f64 = 1e3;
/// Cost per metre the wrist centre lies outside the reach shell.
pub const REACH_WEIGHT: f64 = 1e2;
/// Cost per metre from the middle of the shell when the joint limits block.
pub const LIMIT_WEIGHT: f64 = 10.0;
/// Cap of the reach term.
pub const MAX_REACH_TERM: f64 = 1e6;
/// Base cost of a colliding vertex (above any feasible cost: eq. 5 is at most 2 × 6 rad, a
/// WAM move at most ~10 s).
pub const COLLISION_PENALTY: f64 = 1e2;
/// Cost per metre of penetration below the clearance.
pub const PENETRATION_WEIGHT: f64 = 1e3;

/// Why a vertex is infeasible.
#[derive(Debug, Clone, PartialEq)]
pub enum Infeasibility {
    /// The vertex has NaN or infinite components.
    InvalidVertex,
    /// IK failed for one or both arms.
    Unreachable {
        /// The giver's IK error, if it failed.
        giver: Option<IkError>,
        /// The taker's.
        taker: Option<IkError>,
    },
    /// The collision model rejected a configuration (not expected: IK solutions are within
    /// the limits).
    Configuration(CollisionError),
    /// Two envelopes are closer than they may be ([`closest_contact`]).
    Collision {
        /// First body.
        a: Body,
        /// Second body.
        b: Body,
        /// Signed distance (m), negative when overlapping.
        distance: f64,
        /// The distance the pair must keep (m): the clearance, or 0 for a holding hand's palm
        /// on the object.
        required: f64,
    },
}

/// A pair of envelopes and the distance they must keep.
#[derive(Debug, Clone, PartialEq)]
pub struct Contact {
    /// First body.
    pub a: Body,
    /// Second body.
    pub b: Body,
    /// Signed distance (m), negative when overlapping.
    pub distance: f64,
    /// The distance the pair must keep (m).
    pub required: f64,
}

impl Contact {
    /// `distance − required`: negative when the pair collides.
    pub fn slack(&self) -> f64 {
        self.distance - self.required
    }

    fn of(p: Proximity, required: f64) -> Self {
        Contact {
            a: p.a,
            b: p.b,
            distance: p.distance,
            required,
        }
    }
}

/// Keeps in `best` the contact of least slack.
fn keep_tightest(best: &mut Option<Contact>, c: Option<Contact>) {
    if let Some(c) = c
        && best.as_ref().is_none_or(|b| c.slack() < b.slack())
    {
        *best = Some(c);
    }
}

/// Result of one evaluation.
#[derive(Debug, Clone, PartialEq)]
pub struct Evaluation {
    /// Cost (finite, see the module docs).
    pub cost: f64,
    /// Giver's configuration at the handover (`q_Ropt`), when its IK succeeded.
    pub q_giver: Option<JointVector>,
    /// Taker's configuration (`q_Lopt`).
    pub q_taker: Option<JointVector>,
    /// Whether both arms reach without collision.
    pub feasible: bool,
    /// Why not, when infeasible.
    pub reason: Option<Infeasibility>,
}

/// The taker's hand pose for the giver's hand pose `giver` (eqs. 2–4).
pub fn taker_pose(problem: &Problem<'_>, giver: &Frame) -> Frame {
    let rel = problem.taker_in_giver();
    let v = giver.r * rel.p; // eq. 2 (rel.p is eq. 1)
    Frame {
        p: giver.p + v,     // eq. 3
        r: giver.r * rel.r, // eq. 4
    }
}

/// The two hand poses of a vertex, as the IK receives them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Vertex {
    /// The giver's hand.
    pub giver: Frame,
    /// The taker's hand (eqs. 2–4).
    pub taker: Frame,
    /// `giver` as the giver's IK target.
    pub giver_target: Isometry3<f64>,
    /// `taker` as the taker's IK target.
    pub taker_target: Isometry3<f64>,
}

impl Vertex {
    /// The poses of the (finite) vertex `x`.
    pub fn of(problem: &Problem<'_>, x: &PoseVector) -> Self {
        let giver = Frame {
            r: rotation_of(x),
            p: position_of(x),
        };
        let taker = taker_pose(problem, &giver);
        Self {
            giver,
            taker,
            giver_target: isometry_of(x),
            taker_target: taker.to_isometry(),
        }
    }

    /// The giver's IK, from its configuration before the handover.
    pub fn solve_giver(&self, problem: &Problem<'_>) -> Result<IkSolution, IkError> {
        problem.giver_ik().solve(
            &self.giver_target,
            &problem.spec().q_giver,
            &problem.options().ik,
        )
    }

    /// The taker's IK, from its configuration before the handover.
    pub fn solve_taker(&self, problem: &Problem<'_>) -> Result<IkSolution, IkError> {
        problem.taker_ik().solve(
            &self.taker_target,
            &problem.spec().q_taker,
            &problem.options().ik,
        )
    }
}

/// Evaluate the cost of the giver hand pose `x` (never panics, never NaN).
pub fn evaluate(problem: &Problem<'_>, x: &PoseVector) -> Evaluation {
    if !x.iter().all(|v| v.is_finite()) {
        return Evaluation {
            cost: INVALID_VERTEX_COST,
            q_giver: None,
            q_taker: None,
            feasible: false,
            reason: Some(Infeasibility::InvalidVertex),
        };
    }
    let v = Vertex::of(problem, x);
    let (qg, qt) = match (v.solve_giver(problem), v.solve_taker(problem)) {
        (Ok(g), Ok(t)) => (g.q, t.q),
        (g, t) => {
            let mut cost = 0.0;
            if g.is_err() {
                cost += unreachable_cost(problem.giver_shell(), &v.giver);
            }
            if t.is_err() {
                cost += unreachable_cost(problem.taker_shell(), &v.taker);
            }
            return Evaluation {
                cost,
                q_giver: g.as_ref().ok().map(|s| s.q),
                q_taker: t.as_ref().ok().map(|s| s.q),
                feasible: false,
                reason: Some(Infeasibility::Unreachable {
                    giver: g.err(),
                    taker: t.err(),
                }),
            };
        }
    };
    let motion = motion_cost(problem, &qg, &qt);
    with_contacts(problem, qg, qt, motion)
}

/// The evaluation of two reaching configurations whose motion costs `motion`: feasible unless
/// some pair of envelopes is closer than it may be ([`closest_contact`]).
pub fn with_contacts(
    problem: &Problem<'_>,
    qg: JointVector,
    qt: JointVector,
    motion: f64,
) -> Evaluation {
    match closest_contact(problem, &qg, &qt) {
        Err(e) => Evaluation {
            cost: UNREACHABLE_PENALTY,
            q_giver: Some(qg),
            q_taker: Some(qt),
            feasible: false,
            reason: Some(Infeasibility::Configuration(e)),
        },
        Ok(Some(c)) if c.slack() < 0.0 => Evaluation {
            cost: COLLISION_PENALTY + PENETRATION_WEIGHT * -c.slack() + motion,
            q_giver: Some(qg),
            q_taker: Some(qt),
            feasible: false,
            reason: Some(Infeasibility::Collision {
                a: c.a,
                b: c.b,
                distance: c.distance,
                required: c.required,
            }),
        },
        _ => Evaluation {
            cost: motion,
            q_giver: Some(qg),
            q_taker: Some(qt),
            feasible: true,
            reason: None,
        },
    }
}

/// Just the cost, for the optimisers.
pub fn cost(problem: &Problem<'_>, x: &PoseVector) -> f64 {
    evaluate(problem, x).cost
}

fn unreachable_cost(shell: &ReachShell, hand: &Frame) -> f64 {
    let outside = shell.violation(hand);
    let term = if outside > 0.0 {
        REACH_WEIGHT * outside
    } else {
        LIMIT_WEIGHT * (shell.wrist_distance(hand) - 0.5 * (shell.min + shell.max)).abs()
    };
    // capped: a vertex at 1e300 m must stay finite and below an invalid one
    UNREACHABLE_PENALTY + term.min(MAX_REACH_TERM)
}

/// Eq. 5, or the dual move time, from the configurations before to those at the handover.
pub fn motion_cost(problem: &Problem<'_>, qg: &JointVector, qt: &JointVector) -> f64 {
    let spec = problem.spec();
    match problem.options().metric {
        CostMetric::MaxDisplacement => {
            max_displacement(&spec.q_giver, qg) + max_displacement(&spec.q_taker, qt)
        }
        CostMetric::MoveTime => {
            let (g, t) = (
                Side::from(spec.direction.giver()),
                Side::from(spec.direction.taker()),
            );
            let m = problem.model();
            let tg = robot::timing::move_time(m.arm(g), &spec.q_giver, qg);
            let tt = robot::timing::move_time(m.arm(t), &spec.q_taker, qt);
            match (tg, tt) {
                (Ok(a), Ok(b)) => a.max(b),
                // IK solutions are within the limits; keep the cost finite regardless
                _ => COLLISION_PENALTY,
            }
        }
    }
}

/// The tightest pair of envelopes at the handover: the pair of least slack (distance less
/// the distance it must keep), or `None` when no pair applies.
///
/// The rule, for the capsules of `robot::collision` (arm links on DH frames 0–7, hand shapes
/// on the hand frame, the torso, the table, the held object's capsule):
///
/// * Every arm link keeps the clearance from the torso, the table, the non-adjacent links of
///   its own arm, the other arm (links and hand) and the object.
/// * Every hand shape keeps the clearance from the torso, the table, its own arm's
///   non-adjacent links and the other arm's links; the two hands keep it from each other,
///   every shape against every shape, fingers included: two hands on one object must not
///   touch each other.
/// * A hand and the object: both hands hold it. A hand's *grip shapes*, the shapes whose
///   envelope holds its grasp centre (the finger envelope, [`CollisionModel::is_grip_shape`]),
///   close on the object at that hand's grasp and are not checked against it. Its other shapes
///   (the palm) may touch the object but not enter it: they must keep 0, not the clearance,
///   from the object's bounding box ([`Problem::object_box`]; the capsule around the box
///   bulges past its faces, by its whole radius at its ends, where a palm rests by design).
/// * The object keeps the clearance from the torso and the table.
///
/// The hand–hand and hand–object pairs, and those of the wrists (the arm shapes that move
/// rigidly with a hand: wrist centre, flange), are the same at every vertex: the grasps fix
/// the hands' and the object's relative pose. A grasp pair that fails them fails everywhere;
/// [`Problem::grasp_contact`] gives them without IK.
pub fn closest_contact(
    problem: &Problem<'_>,
    qg: &JointVector,
    qt: &JointVector,
) -> Result<Option<Contact>, CollisionError> {
    let m = problem.model();
    let col = m.collision();
    let clearance = problem.options().clearance;
    let (g, t) = (
        Side::from(problem.spec().direction.giver()),
        Side::from(problem.spec().direction.taker()),
    );
    let giver_only = match g {
        Side::Right => SceneState {
            right: Some(qg),
            left: None,
            object: Some(problem.object()),
        },
        Side::Left => SceneState {
            right: None,
            left: Some(qg),
            object: Some(problem.object()),
        },
    };
    // the giver with the object it holds: arm–torso, –table, –object (hand excluded), self,
    // object–torso and –table
    let report = col.distances(m, &giver_only)?;
    let mut best = report.min().map(|p| Contact::of(p.clone(), clearance));
    let posed_g = col.pose_arm(m.arm(g), qg)?;
    let posed_t = col.pose_arm(m.arm(t), qt)?;
    let object = problem.object().capsule.transformed(&posed_g.hand);
    for p in [
        col.arm_torso(&posed_t),
        col.arm_table(&posed_t),
        col.self_collision(&posed_t),
        col.arm_object(&posed_t, &object, true),
        // links and hands of both arms, the two hands included
        col.arm_arm(&posed_g, &posed_t),
    ] {
        keep_tightest(&mut best, p.map(|p| Contact::of(p, clearance)));
    }
    let hands = [col.hand_of(&posed_g), col.hand_of(&posed_t)];
    let object_box = problem.object_box().transformed(&posed_g.hand);
    keep_tightest(&mut best, hand_object(col, &hands, &object_box));
    Ok(best)
}

/// The palm of each holding hand against the object's box: it must not enter it (required 0).
fn hand_object(
    col: &CollisionModel,
    hands: &[PosedHand; 2],
    object: &OrientedBox,
) -> Option<Contact> {
    let mut best = None;
    for h in hands {
        keep_tightest(
            &mut best,
            col.holding_hand_object(h, object)
                .map(|p| Contact::of(p, 0.0)),
        );
    }
    best
}

/// The pairs of [`closest_contact`] fixed by the grasps, for hands posed at `giver` and
/// `taker` (torso frame) with the object held by the giver: hand and wrist vs. hand and wrist
/// (the clearance), each palm vs. the object's box (0), each wrist vs. the object's envelope
/// (the clearance).
pub fn grasp_contact(problem: &Problem<'_>, giver: &Frame, taker: &Frame) -> Option<Contact> {
    let held = GraspShapes {
        direction: problem.spec().direction,
        object: problem.object(),
        object_box: problem.object_box(),
        clearance: problem.options().clearance,
    };
    held.contact(problem.model().collision(), giver, taker)
}

/// What [`grasp_contact`] checks two grasps against, without a problem (no IK): the object
/// in the giver's hand frame ([`crate::ObjectBox::shapes`]) and the clearance.
#[derive(Debug, Clone, Copy)]
pub struct GraspShapes<'a> {
    /// Who gives.
    pub direction: Direction,
    /// The object's envelope.
    pub object: &'a HeldObject,
    /// The object's box.
    pub object_box: &'a OrientedBox,
    /// Clearance between the hands and between wrists and object (m).
    pub clearance: f64,
}

impl GraspShapes<'_> {
    /// The tightest contact of the hands posed at `giver` and `taker` (torso frame).
    pub fn contact(&self, col: &CollisionModel, giver: &Frame, taker: &Frame) -> Option<Contact> {
        let (g, t) = (
            Side::from(self.direction.giver()),
            Side::from(self.direction.taker()),
        );
        let gi = giver.to_isometry();
        let hands = [
            col.pose_hand(g, &gi),
            col.pose_hand(t, &taker.to_isometry()),
        ];
        let object = self.object_box.transformed(&gi);
        let mut best = col
            .hand_hand(&hands[0], &hands[1])
            .map(|p| Contact::of(p, self.clearance));
        keep_tightest(&mut best, hand_object(col, &hands, &object));
        // the wrists (wrist centre, flange) against the object's envelope, as `arm_object` in
        // `closest_contact` checks them
        let envelope = self.object.capsule.transformed(&gi);
        for h in &hands {
            keep_tightest(
                &mut best,
                col.wrist_object(h, &envelope)
                    .map(|p| Contact::of(p, self.clearance)),
            );
        }
        best
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::problem::{CostOptions, Direction};
    use robot::RobotModel;

    #[test]
    fn taker_pose_follows_eqs_1_to_4() {
        let m = RobotModel::default_herb();
        let p = Problem::example(&m).unwrap();
        let s = p.spec();
        // at the initial grasp the taker's pose is its initial grasp
        let t = taker_pose(&p, &s.giver_grasp.frame());
        assert!((t.p - s.taker_grasp.position).norm() < 1e-12);
        assert!((t.r - s.taker_grasp.rotation).norm() < 1e-12);
        // a rigid motion of the giver moves the taker with it: the relative pose is kept
        let x = [0.4, -0.3, 1.2, 0.6, 0.0, 0.8];
        let g = Frame {
            r: rotation_of(&x),
            p: position_of(&x),
        };
        let t = taker_pose(&p, &g);
        let rel = g.inverse().mul(&t);
        assert!((rel.p - p.taker_in_giver().p).norm() < 1e-12);
        // distances between the grasp points are preserved
        let d0 = (s.taker_grasp.position - s.giver_grasp.position).norm();
        assert!(((t.p - g.p).norm() - d0).abs() < 1e-12);
    }

    #[test]
    fn feasible_vertex_costs_eq_5_with_the_ik_configurations() {
        let m = RobotModel::default_herb();
        let p = Problem::example(&m).unwrap();
        let x = p.default_guess();
        let e = evaluate(&p, &x);
        assert!(e.feasible, "{:?}", e.reason);
        let (qg, qt) = (e.q_giver.unwrap(), e.q_taker.unwrap());
        let s = p.spec();
        let f = max_displacement(&s.q_giver, &qg) + max_displacement(&s.q_taker, &qt);
        assert_eq!(e.cost, f);
        // the configurations reach the poses of eqs. 2-4
        let hg = m.arm(Side::Right).hand_frame_unchecked(&qg);
        let ht = m.arm(Side::Left).hand_frame_unchecked(&qt);
        assert!((hg.p - position_of(&x)).norm() < 1e-6);
        let t = taker_pose(&p, &hg);
        assert!((ht.p - t.p).norm() < 1e-6 && (ht.r - t.r).norm() < 1e-6);
        // at the giver's own grasp the giver does not move
        let e0 = evaluate(&p, &p.initial_pose());
        assert!(e0.q_giver.is_some());
        assert!(max_displacement(&s.q_giver, &e0.q_giver.unwrap()) < 1e-6);
    }

    #[test]
    fn move_time_metric_is_the_dual_move_time() {
        let m = RobotModel::default_herb();
        let p = Problem::example(&m).unwrap();
        let opts = CostOptions {
            metric: CostMetric::MoveTime,
            ..CostOptions::default()
        };
        let p = p.with_cost_options(opts).unwrap();
        let e = evaluate(&p, &p.default_guess());
        assert!(e.feasible);
        let s = p.spec();
        let t = m
            .dual_move_time(
                (&s.q_giver, &e.q_giver.unwrap()),
                (&s.q_taker, &e.q_taker.unwrap()),
            )
            .unwrap();
        assert_eq!(e.cost, t);
        assert!(t > 0.0);
    }

    #[test]
    fn unreachable_vertices_are_penalised_toward_the_reach() {
        let m = RobotModel::default_herb();
        let p = Problem::example(&m).unwrap();
        let mut x = p.default_guess();
        x[3] += 3.0; // both hands 3 m in front of the robot
        let far = evaluate(&p, &x);
        assert!(!far.feasible);
        assert!(matches!(
            far.reason,
            Some(Infeasibility::Unreachable {
                giver: Some(_),
                taker: Some(_)
            })
        ));
        assert!(far.cost >= 2.0 * UNREACHABLE_PENALTY && far.cost.is_finite());
        x[3] -= 1.0;
        let nearer = evaluate(&p, &x);
        assert!(!nearer.feasible && nearer.cost < far.cost);
        for k in [0, 2, 4] {
            // far away, or angles whose rotation must still come out orthonormal
            let mut huge = p.default_guess();
            huge[k] = 1e300;
            let e = evaluate(&p, &huge);
            assert!(
                e.cost.is_finite() && e.cost < INVALID_VERTEX_COST,
                "{k}: {e:?}"
            );
            let (dev, det) = crate::problem::rotation_deviation(&rotation_of(&huge));
            assert!(dev < 1e-9 && (det - 1.0).abs() < 1e-9);
        }
        for bad in [f64::NAN, f64::INFINITY] {
            let mut x = p.default_guess();
            x[1] = bad;
            let e = evaluate(&p, &x);
            assert_eq!(e.reason, Some(Infeasibility::InvalidVertex));
            assert_eq!(e.cost, INVALID_VERTEX_COST);
        }
    }

    #[test]
    fn colliding_vertices_are_penalised_by_penetration() {
        let m = RobotModel::default_herb();
        let p = Problem::example(&m).unwrap();
        // pull the hands back toward the torso until something collides (the taker's elbow
        // folds onto its wrist first)
        let mut x = p.default_guess();
        let x0 = x[3];
        let mut found = None;
        for k in 0..40 {
            x[3] = x0 - 0.02 * k as f64;
            let e = evaluate(&p, &x);
            if let Some(Infeasibility::Collision {
                distance, required, ..
            }) = e.reason
            {
                found = Some((e, distance, required));
                break;
            }
        }
        let (e, distance, required) = found.expect("moving the hands back into the torso collides");
        assert!(e.cost >= COLLISION_PENALTY && e.cost < UNREACHABLE_PENALTY);
        assert_eq!(
            required,
            p.options().clearance,
            "an arm link, not a palm on the object"
        );
        assert!(distance < required);
        let motion = {
            let s = p.spec();
            max_displacement(&s.q_giver, &e.q_giver.unwrap())
                + max_displacement(&s.q_taker, &e.q_taker.unwrap())
        };
        let expect = COLLISION_PENALTY + PENETRATION_WEIGHT * (p.options().clearance - distance);
        assert!((e.cost - expect - motion).abs() < 1e-9);
    }

    /// The example with the taker's grasp moved by `dp` (torso frame).
    fn with_taker_moved(m: &RobotModel, dp: nalgebra::Vector3<f64>) -> Problem<'_> {
        let mut s = Problem::example(m).unwrap().spec().clone();
        s.taker_grasp.position += dp;
        Problem::new(m, s).unwrap()
    }

    #[test]
    fn the_example_hands_keep_clear_of_each_other_and_their_palms_out_of_the_object() {
        let m = RobotModel::default_herb();
        let p = Problem::example(&m).unwrap();
        let clearance = p.options().clearance;
        let c = p.grasp_contact().unwrap();
        assert!(c.slack() >= 0.0, "{c:?}");
        // at a feasible vertex the posed hands give the same pairs as the grasps
        let e = evaluate(&p, &p.default_guess());
        assert!(e.feasible, "{:?}", e.reason);
        let (qg, qt) = (e.q_giver.unwrap(), e.q_taker.unwrap());
        let col = m.collision();
        let hg = m.arm(Side::Right).hand_frame_unchecked(&qg);
        let ht = m.arm(Side::Left).hand_frame_unchecked(&qt);
        let at_vertex = grasp_contact(&p, &hg, &ht).unwrap();
        assert!(
            (at_vertex.slack() - c.slack()).abs() < 1e-5,
            "{at_vertex:?} {c:?}"
        );
        // every hand shape of one hand against every one of the other: the fingers
        let (pg, pt) = (
            col.pose_arm(m.arm(Side::Right), &qg).unwrap(),
            col.pose_arm(m.arm(Side::Left), &qt).unwrap(),
        );
        let hh = col.hand_hand(&col.hand_of(&pg), &col.hand_of(&pt)).unwrap();
        assert!(hh.distance >= clearance, "{hh:?}");
        assert!(closest_contact(&p, &qg, &qt).unwrap().unwrap().slack() >= 0.0);
    }

    #[test]
    fn hands_too_close_on_the_object_collide_at_every_vertex() {
        let m = RobotModel::default_herb();
        // the taker's grasp 16 cm lower, level with the giver's: both finger envelopes around the
        // same part of the can
        let p = with_taker_moved(&m, nalgebra::Vector3::new(0.0, 0.0, -0.16));
        let c = p.grasp_contact().unwrap();
        assert!(c.slack() < 0.0, "{c:?}");
        let fingers = |b: &Body, side| matches!(b, Body::Arm { side: s, name } if *s == side && name == "fingers");
        assert!(
            fingers(&c.a, Side::Right) && fingers(&c.b, Side::Left),
            "{c:?}"
        );
        assert_eq!(c.required, p.options().clearance);
        let mut x = p.default_guess();
        for k in 0..5 {
            x[3] += 0.02 * k as f64;
            let e = evaluate(&p, &x);
            assert!(!e.feasible);
            if let Some(Infeasibility::Collision {
                a,
                b,
                distance,
                required,
            }) = &e.reason
            {
                // the constant pair, unless an arm collides deeper
                assert!(distance - required <= c.slack() + 1e-5, "{a} {b}");
            } else {
                assert!(matches!(e.reason, Some(Infeasibility::Unreachable { .. })));
            }
        }
        let e = evaluate(&p, &p.default_guess());
        let Some(Infeasibility::Collision { a, b, .. }) = e.reason else {
            panic!("{:?}", e.reason);
        };
        assert!(fingers(&a, Side::Right) && fingers(&b, Side::Left));
    }

    #[test]
    fn a_palm_may_touch_the_object_but_not_enter_it() {
        let m = RobotModel::default_herb();
        let p = Problem::example(&m).unwrap();
        let col = m.collision();
        let s = p.spec();
        let object = p
            .object_box()
            .transformed(&s.giver_grasp.frame().to_isometry());
        let palm = |g: &crate::problem::Grasp, side| {
            col.holding_hand_object(&col.pose_hand(side, &g.frame().to_isometry()), &object)
                .unwrap()
        };
        // the example's palms end 2.5 cm before the can's box (the grasp points are on it)
        for (g, side) in [(&s.giver_grasp, Side::Right), (&s.taker_grasp, Side::Left)] {
            let d = palm(g, side);
            assert!(
                matches!(&d.a, Body::Arm { name, .. } if name == "palm") && d.b == Body::Object,
                "{d:?}"
            );
            assert!((d.distance - 0.025).abs() < 1e-6, "{d:?}");
        }
        // the taker's grasp 3 cm deeper into the can: its palm enters the object
        let p = with_taker_moved(&m, nalgebra::Vector3::new(0.0, -0.03, 0.0));
        let c = p.grasp_contact().unwrap();
        assert!(c.slack() < 0.0 && c.required == 0.0, "{c:?}");
        assert_eq!(c.b, Body::Object);
        assert!(matches!(&c.a, Body::Arm { side: Side::Left, name } if name == "palm"));
        // where the example is feasible, this one is not: the palm, or an arm deeper in
        let e = evaluate(&p, &Problem::example(&m).unwrap().default_guess());
        let Some(Infeasibility::Collision {
            distance, required, ..
        }) = e.reason
        else {
            panic!("{:?}", e.reason);
        };
        assert!(distance - required <= c.slack() + 1e-5);
        assert!(e.cost >= COLLISION_PENALTY + PENETRATION_WEIGHT * -c.slack() - 1e-2);
    }

    #[test]
    fn left_to_right_swaps_the_roles() {
        let m = RobotModel::default_herb();
        let p = Problem::example(&m).unwrap();
        // the mirrored problem: the left hand holds the mirrored can
        let spec = p.spec().mirrored(&m).unwrap();
        assert_eq!(spec.direction, Direction::LeftToRight);
        let lp = Problem::new(&m, spec).unwrap();
        let e = evaluate(&lp, &lp.default_guess());
        assert!(e.feasible, "{:?}", e.reason);
        let (qg, qt) = (e.q_giver.unwrap(), e.q_taker.unwrap());
        // the giver's configuration is a left-arm one that reaches the guess
        let h = m.arm(Side::Left).hand_frame_unchecked(&qg);
        assert!((h.p - position_of(&lp.default_guess())).norm() < 1e-6);
        let t = m.arm(Side::Right).hand_frame_unchecked(&qt);
        assert!((t.p - taker_pose(&lp, &h).p).norm() < 1e-6);
    }
}
