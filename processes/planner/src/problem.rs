//! The handover problem: the robot, the regrasping phase found by perception (both grasps in
//! the torso frame), the arms' configurations before the handover, the held object, and how
//! the cost is measured.

use nalgebra::{Isometry3, Matrix3, Translation3, UnitQuaternion, Vector3};
use robot::collision::{HeldObject, ObjectPlacement, OrientedBox};
use robot::ik::IkSolver;
use robot::math::{Frame, frame_error};
use robot::{IkError, IkOptions, JointError, JointVector, ModelError, RobotModel, Side};

use crate::cost::Contact;
use crate::pose::{PoseVector, pose_vector};

/// Which arm hands the object to which (the wire type: one definition for every crate).
pub use shared_types::Direction;

/// A hand pose in the torso frame: the grasp point `P` and the hand orientation `R`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Grasp {
    /// Grasp point, the hand frame's origin (m).
    pub position: Vector3<f64>,
    /// Hand orientation (columns: hand axes in the torso frame).
    pub rotation: Matrix3<f64>,
}

impl Grasp {
    /// As a frame.
    pub fn frame(&self) -> Frame {
        Frame {
            r: self.rotation,
            p: self.position,
        }
    }
}

/// Bounding box of the held object, posed in the giving hand's frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObjectBox {
    /// Half extents along the box axes (m).
    pub half_extents: Vector3<f64>,
    /// Box pose in the giver's hand frame.
    pub pose_in_giver_hand: Isometry3<f64>,
}

impl ObjectBox {
    /// The object as the collision checks hold it at the handover, both in the giver's hand
    /// frame: its envelope, held by both hands (so neither hand is checked against it), and
    /// its box (what a holding palm may touch but not enter).
    pub fn shapes(&self, direction: Direction) -> Result<(HeldObject, OrientedBox), ProblemError> {
        let (g, t) = (Side::from(direction.giver()), Side::from(direction.taker()));
        let mut object = HeldObject::from_bounding_box(
            self.half_extents,
            self.pose_in_giver_hand,
            ObjectPlacement::InHand(g),
        )
        .map_err(ProblemError::Object)?;
        object.grasped_by = vec![g, t];
        let object_box = OrientedBox {
            center: self.pose_in_giver_hand.translation.vector,
            rotation: *self
                .pose_in_giver_hand
                .rotation
                .to_rotation_matrix()
                .matrix(),
            half_extents: self.half_extents,
        };
        Ok((object, object_box))
    }
}

/// Everything perception and the arms provide (paper notation for the right-to-left case).
#[derive(Debug, Clone, PartialEq)]
pub struct ProblemSpec {
    /// Who gives, who takes.
    pub direction: Direction,
    /// Giver's grasp before the handover (`P_Rini`, `R_Rini`).
    pub giver_grasp: Grasp,
    /// Taker's grasp on the object where it is now (`P_Lini`, `R_Lini`), usually out of the
    /// taker's reach.
    pub taker_grasp: Grasp,
    /// Giver's configuration at its grasp (`q_Rini`); must reach `giver_grasp`.
    pub q_giver: JointVector,
    /// Taker's configuration before the handover starts (`q_Lstr`).
    pub q_taker: JointVector,
    /// The held object.
    pub object: ObjectBox,
}

impl ProblemSpec {
    /// The same regrasp mirrored across the vertical plane midway between the shoulders, the
    /// other arm giving: grasps and object reflected (each hand's y axis flipped to stay
    /// right-handed), the new giver's configuration the IK solution nearest its home, the new
    /// taker at its home. For the left-to-right counterparts of right-to-left problems (HERB's
    /// arms are mirror images of each other).
    pub fn mirrored(&self, model: &RobotModel) -> Result<ProblemSpec, ProblemError> {
        let y_mid = 0.5
            * (model.arm(Side::Right).mount.translation.y
                + model.arm(Side::Left).mount.translation.y);
        let d = Matrix3::from_diagonal(&Vector3::new(1.0, -1.0, 1.0));
        let mirror = |g: &Grasp| {
            let mut position = g.position;
            position.y = 2.0 * y_mid - position.y;
            Grasp {
                position,
                rotation: d * g.rotation * d,
            }
        };
        let direction = match self.direction {
            Direction::RightToLeft => Direction::LeftToRight,
            Direction::LeftToRight => Direction::RightToLeft,
        };
        let (giver, taker) = (Side::from(direction.giver()), Side::from(direction.taker()));
        let giver_grasp = mirror(&self.giver_grasp);
        let q_giver = model
            .solve_ik(
                giver,
                &giver_grasp.frame().to_isometry(),
                &model.arm(giver).home,
                &IkOptions::default(),
            )
            .map_err(ProblemError::Ik)?
            .q;
        // the box in the new hand frame: R' = D R D and c' − p' = D (c − p), so its rotation
        // is D r D and its offset D t
        let b = &self.object.pose_in_giver_hand;
        let r = d * *b.rotation.to_rotation_matrix().matrix() * d;
        let object = ObjectBox {
            half_extents: self.object.half_extents,
            pose_in_giver_hand: Isometry3::from_parts(
                Translation3::from(d * b.translation.vector),
                UnitQuaternion::from_matrix(&r),
            ),
        };
        Ok(ProblemSpec {
            direction,
            giver_grasp,
            taker_grasp: mirror(&self.taker_grasp),
            q_giver,
            q_taker: model.arm(taker).home,
            object,
        })
    }
}

/// What the cost measures for a feasible vertex (the planner's `metric` setting:
/// `max_displacement` or `move_time`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CostMetric {
    /// Eq. 5: the largest joint displacement of each arm (rad), summed over the arms.
    #[default]
    #[serde(alias = "MaxDisplacement")]
    MaxDisplacement,
    /// Execution time (s) of both arms moving at once to the handover, each on a
    /// phase-synchronised trapezoidal joint move (`RobotModel::dual_move_time`).
    #[serde(alias = "MoveTime")]
    MoveTime,
}

/// How a vertex is evaluated.
#[derive(Debug, Clone, PartialEq)]
pub struct CostOptions {
    /// Eq. 5 or the true move time.
    pub metric: CostMetric,
    /// IK options of both arms (the default finds the solution nearest the reference).
    pub ik: IkOptions,
    /// Clearance (m) below which two envelopes count as colliding.
    pub clearance: f64,
}

impl Default for CostOptions {
    fn default() -> Self {
        Self {
            metric: CostMetric::MaxDisplacement,
            // the IK's nearest solution in eq. 5's terms (the weighted L2 nearest is eq. 5's
            // nearest on 18% of poses, this one on 97%: `regrasp eval ik`)
            ik: IkOptions {
                metric: robot::NearestMetric::MaxDisplacement,
                ..IkOptions::default()
            },
            clearance: 0.01,
        }
    }
}

/// A problem that cannot be evaluated.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ProblemError {
    /// A number is NaN or infinite.
    #[error("{field}: not finite")]
    NotFinite {
        /// Which input.
        field: &'static str,
    },
    /// A rotation matrix is not a proper rotation.
    #[error("{field}: not a rotation (|RᵀR − I| = {deviation:.2e}, det = {det:.6})")]
    NotRotation {
        /// Which input.
        field: &'static str,
        /// Frobenius norm of `RᵀR − I`.
        deviation: f64,
        /// Determinant.
        det: f64,
    },
    /// A configuration is outside the limits.
    #[error("{field}: {source}")]
    Joint {
        /// Which input.
        field: &'static str,
        /// Why.
        source: JointError,
    },
    /// `q_giver` does not hold the object at `giver_grasp`.
    #[error("q_giver reaches {position_error:.4} m, {rotation_error:.4} rad away from giver_grasp")]
    InconsistentGiver {
        /// Position error (m).
        position_error: f64,
        /// Rotation error (rad).
        rotation_error: f64,
    },
    /// The grasp points are farther apart than any pose both arms reach.
    #[error("grasp points {separation:.3} m apart; both hands reach at most {max:.3} m apart")]
    GraspsTooFarApart {
        /// |P_taker − P_giver| (m).
        separation: f64,
        /// Shoulder distance plus both hands' reach (m).
        max: f64,
    },
    /// The object box is not valid.
    #[error("object: {0}")]
    Object(ModelError),
    /// The IK options or kinematics are not usable.
    #[error("ik: {0}")]
    Ik(IkError),
    /// A cost option is not usable.
    #[error("options.{field}: {message}")]
    Options {
        /// Field.
        field: &'static str,
        /// What was expected.
        message: String,
    },
}

/// Tolerances of the `q_giver` ↔ `giver_grasp` consistency check (m, rad): loose enough for
/// measured configurations, tight enough that eq. 5 measures the motion from the real grasp.
pub const GIVER_POSITION_TOLERANCE: f64 = 0.005;
/// See [`GIVER_POSITION_TOLERANCE`].
pub const GIVER_ROTATION_TOLERANCE: f64 = 0.01;

/// The shell a hand's wrist centre must lie in, for penalties that point back into reach.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReachShell {
    /// Shoulder centre in the torso frame (m).
    pub shoulder: Vector3<f64>,
    /// Wrist centre in the hand frame (m): constant, the wrist is spherical.
    pub wrist_in_hand: Vector3<f64>,
    /// Smallest shoulder–wrist distance (m).
    pub min: f64,
    /// Largest shoulder–wrist distance (m).
    pub max: f64,
}

impl ReachShell {
    /// The shell of one arm.
    pub fn of(model: &RobotModel, side: Side) -> Result<Self, IkError> {
        let arm = model.arm(side);
        let (min, max) = IkSolver::new(arm)?.reach();
        let mount = Frame::from_isometry(&arm.mount);
        // hand → flange → DH frame 6 (origin: the wrist centre)
        let hand_to_wrist =
            Frame::from_isometry(&arm.tool.inverse()).mul(&arm.dh[6].static_part().inverse());
        Ok(Self {
            shoulder: mount.transform_point(&Vector3::new(0.0, 0.0, arm.dh[0].d)),
            wrist_in_hand: hand_to_wrist.p,
            min,
            max,
        })
    }

    /// Shoulder–wrist distance of a hand pose (m).
    pub fn wrist_distance(&self, hand: &Frame) -> f64 {
        (hand.transform_point(&self.wrist_in_hand) - self.shoulder).norm()
    }

    /// How far (m) the wrist centre of `hand` lies outside the shell (0 inside).
    pub fn violation(&self, hand: &Frame) -> f64 {
        let d = self.wrist_distance(hand);
        (d - self.max).max(0.0) + (self.min - d).max(0.0)
    }

    /// Largest distance (m) of a hand origin from the shoulder.
    pub fn hand_reach(&self) -> f64 {
        self.max + self.wrist_in_hand.norm()
    }
}

/// Height of the example's grasps below (giver) and above (taker) the can's middle (m).
pub(crate) const EXAMPLE_GRASP_OFFSET: f64 = 0.08;

/// A validated handover problem, ready for [`crate::cost::evaluate`].
#[derive(Debug, Clone)]
pub struct Problem<'m> {
    model: &'m RobotModel,
    spec: ProblemSpec,
    options: CostOptions,
    giver_ik: IkSolver,
    taker_ik: IkSolver,
    giver_shell: ReachShell,
    taker_shell: ReachShell,
    /// Eq. 1 and the bracket of eq. 4: the taker's grasp in the giver's hand frame.
    taker_in_giver: Frame,
    object: HeldObject,
    object_box: OrientedBox,
}

fn check_finite(field: &'static str, v: &[f64]) -> Result<(), ProblemError> {
    if v.iter().all(|x| x.is_finite()) {
        Ok(())
    } else {
        Err(ProblemError::NotFinite { field })
    }
}

/// Largest `|RᵀR − I|` (Frobenius) and `|det R − 1|` of a grasp rotation.
pub const ROTATION_TOLERANCE: f64 = 1e-6;

/// `|RᵀR − I|` (Frobenius norm) and `det R`.
pub fn rotation_deviation(r: &Matrix3<f64>) -> (f64, f64) {
    (
        (r.transpose() * r - Matrix3::identity()).norm(),
        r.determinant(),
    )
}

/// Checks that `r` is finite and a proper rotation (orthonormal, det +1) within
/// [`ROTATION_TOLERANCE`]; `field` names it in the error.
pub fn check_rotation(field: &'static str, r: &Matrix3<f64>) -> Result<(), ProblemError> {
    check_finite(field, r.as_slice())?;
    let (deviation, det) = rotation_deviation(r);
    // written so that a NaN deviation fails too
    if !(deviation <= ROTATION_TOLERANCE && (det - 1.0).abs() <= ROTATION_TOLERANCE) {
        return Err(ProblemError::NotRotation {
            field,
            deviation,
            det,
        });
    }
    Ok(())
}

impl<'m> Problem<'m> {
    /// Validate a problem with the default cost options.
    pub fn new(model: &'m RobotModel, spec: ProblemSpec) -> Result<Self, ProblemError> {
        Self::with_options(model, spec, CostOptions::default())
    }

    /// Validate a problem.
    pub fn with_options(
        model: &'m RobotModel,
        spec: ProblemSpec,
        options: CostOptions,
    ) -> Result<Self, ProblemError> {
        let (g, t) = (
            Side::from(spec.direction.giver()),
            Side::from(spec.direction.taker()),
        );
        check_finite("giver_grasp.position", spec.giver_grasp.position.as_slice())?;
        check_finite("taker_grasp.position", spec.taker_grasp.position.as_slice())?;
        check_rotation("giver_grasp.rotation", &spec.giver_grasp.rotation)?;
        check_rotation("taker_grasp.rotation", &spec.taker_grasp.rotation)?;
        let joint = |field, side, q: &JointVector| {
            model
                .arm(side)
                .check_configuration(q)
                .map_err(|source| ProblemError::Joint { field, source })
        };
        joint("q_giver", g, &spec.q_giver)?;
        joint("q_taker", t, &spec.q_taker)?;
        if !(options.clearance.is_finite() && options.clearance >= 0.0) {
            return Err(ProblemError::Options {
                field: "clearance",
                message: format!("expected a finite distance >= 0, got {}", options.clearance),
            });
        }
        options.ik.validate().map_err(ProblemError::Ik)?;
        let reached = model.arm(g).hand_frame_unchecked(&spec.q_giver);
        let (position_error, rotation_error) = frame_error(&reached, &spec.giver_grasp.frame());
        if position_error > GIVER_POSITION_TOLERANCE || rotation_error > GIVER_ROTATION_TOLERANCE {
            return Err(ProblemError::InconsistentGiver {
                position_error,
                rotation_error,
            });
        }
        let giver_shell = ReachShell::of(model, g).map_err(ProblemError::Ik)?;
        let taker_shell = ReachShell::of(model, t).map_err(ProblemError::Ik)?;
        let separation = (spec.taker_grasp.position - spec.giver_grasp.position).norm();
        let max = (giver_shell.shoulder - taker_shell.shoulder).norm()
            + giver_shell.hand_reach()
            + taker_shell.hand_reach();
        if separation > max {
            return Err(ProblemError::GraspsTooFarApart { separation, max });
        }
        let (object, object_box) = spec.object.shapes(spec.direction)?;
        let taker_in_giver = spec
            .giver_grasp
            .frame()
            .inverse()
            .mul(&spec.taker_grasp.frame());
        Ok(Self {
            model,
            giver_ik: IkSolver::new(model.arm(g)).map_err(ProblemError::Ik)?,
            taker_ik: IkSolver::new(model.arm(t)).map_err(ProblemError::Ik)?,
            giver_shell,
            taker_shell,
            taker_in_giver,
            object,
            object_box,
            spec,
            options,
        })
    }

    /// The robot.
    pub fn model(&self) -> &'m RobotModel {
        self.model
    }

    /// The inputs.
    pub fn spec(&self) -> &ProblemSpec {
        &self.spec
    }

    /// The cost options.
    pub fn options(&self) -> &CostOptions {
        &self.options
    }

    /// The same problem with other cost options.
    pub fn with_cost_options(self, options: CostOptions) -> Result<Self, ProblemError> {
        Self::with_options(self.model, self.spec, options)
    }

    /// IK solver of the giver.
    pub fn giver_ik(&self) -> &IkSolver {
        &self.giver_ik
    }

    /// IK solver of the taker.
    pub fn taker_ik(&self) -> &IkSolver {
        &self.taker_ik
    }

    /// Reach shell of the giver.
    pub fn giver_shell(&self) -> &ReachShell {
        &self.giver_shell
    }

    /// Reach shell of the taker.
    pub fn taker_shell(&self) -> &ReachShell {
        &self.taker_shell
    }

    /// The taker's hand in the giver's hand frame: translation `P_Lini^Rini` (eq. 1),
    /// rotation `R_Rini^T R_Lini` (eq. 4).
    pub fn taker_in_giver(&self) -> &Frame {
        &self.taker_in_giver
    }

    /// The object envelope (in the giver's hand frame; both hands hold it, so neither is in
    /// its arm checks: [`crate::cost::closest_contact`] checks them by its hand rule).
    pub fn object(&self) -> &HeldObject {
        &self.object
    }

    /// The object's bounding box in the giver's hand frame (what a holding hand's palm may
    /// touch but not enter).
    pub fn object_box(&self) -> &OrientedBox {
        &self.object_box
    }

    /// The pairs fixed by the grasps, the same at every handover pose: the two hands vs. each
    /// other and each hand's palm vs. the object, at the initial grasps (no IK). A negative
    /// [`Contact::slack`] means no handover of this grasp pair is feasible.
    pub fn grasp_contact(&self) -> Option<Contact> {
        crate::cost::grasp_contact(
            self,
            &self.spec.giver_grasp.frame(),
            &self.spec.taker_grasp.frame(),
        )
    }

    /// `x` of the giver's current grasp (no giver motion).
    pub fn initial_pose(&self) -> PoseVector {
        pose_vector(
            &self.spec.giver_grasp.rotation,
            &self.spec.giver_grasp.position,
        )
    }

    /// A guess without training data: the object keeps its orientation and the midpoint of
    /// the two grasp points moves to 0.45 m in front of the point between the shoulders,
    /// 0.15 m below them (where both arms work comfortably).
    pub fn default_guess(&self) -> PoseVector {
        let mid = 0.5 * (self.giver_shell.shoulder + self.taker_shell.shoulder);
        let target = mid + Vector3::new(0.45, 0.0, -0.15);
        let r = self.spec.giver_grasp.rotation;
        let half = 0.5 * (r * self.taker_in_giver.p);
        pose_vector(&r, &(target - half))
    }

    /// The example problem of the tests and benches: a chips can (YCB 001: 7.5 cm diameter,
    /// 25 cm high), upright, held by the right hand 0.35 m in front of and 0.35 m to the right
    /// of the right shoulder. The hands grasp it on opposite sides (right from the −y side,
    /// left from the +y side, palms facing, 8 cm below and above its middle: the hands' finger
    /// envelopes keep the clearance from each other, which a shorter can would not allow).
    /// `q_giver` is the IK solution nearest the right arm's home; the left arm starts at its
    /// home.
    pub fn example(model: &'m RobotModel) -> Result<Self, ProblemError> {
        let (radius, half_height, offset) = (0.0375, 0.125, EXAMPLE_GRASP_OFFSET);
        let centre = Vector3::new(0.70, -0.54, 0.85);
        // hand z along the approach, x up
        let right_r = Matrix3::new(0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 1.0, 0.0, 0.0);
        let left_r = Matrix3::new(0.0, -1.0, 0.0, 0.0, 0.0, -1.0, 1.0, 0.0, 0.0);
        let giver = Grasp {
            position: centre + Vector3::new(0.0, -radius, -offset),
            rotation: right_r,
        };
        let taker = Grasp {
            position: centre + Vector3::new(0.0, radius, offset),
            rotation: left_r,
        };
        let hand_pose = Isometry3::from_parts(
            Translation3::from(giver.position),
            UnitQuaternion::from_matrix(&giver.rotation),
        );
        let right = model.arm(Side::Right);
        let q_giver = model
            .solve_ik(Side::Right, &hand_pose, &right.home, &IkOptions::default())
            .map_err(ProblemError::Ik)?
            .q;
        // the can's axes are the torso's: its pose in the hand frame
        let rt = giver.rotation.transpose();
        let object = ObjectBox {
            half_extents: Vector3::new(radius, radius, half_height),
            pose_in_giver_hand: Isometry3::from_parts(
                Translation3::from(rt * (centre - giver.position)),
                UnitQuaternion::from_matrix(&rt),
            ),
        };
        Self::new(
            model,
            ProblemSpec {
                direction: Direction::RightToLeft,
                giver_grasp: giver,
                taker_grasp: taker,
                q_giver,
                q_taker: model.arm(Side::Left).home,
                object,
            },
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_mirrored_problem_swaps_the_arms_and_keeps_the_geometry() {
        let m = RobotModel::default_herb();
        let p = Problem::example(&m).unwrap();
        let s = p.spec();
        let ms = s.mirrored(&m).unwrap();
        assert_eq!(ms.direction, Direction::LeftToRight);
        let mp = Problem::new(&m, ms.clone()).unwrap();
        // the grasps keep their distance and relative orientation (up to the reflection)
        let d0 = (s.taker_grasp.position - s.giver_grasp.position).norm();
        let d1 = (ms.taker_grasp.position - ms.giver_grasp.position).norm();
        assert!((d0 - d1).abs() < 1e-12);
        assert!((mp.taker_in_giver().p.norm() - p.taker_in_giver().p.norm()).abs() < 1e-12);
        // the new giver reaches its grasp with the left arm; mirroring twice is the identity
        let h = m.arm(Side::Left).hand_frame_unchecked(&ms.q_giver);
        assert!((h.p - ms.giver_grasp.position).norm() < 1e-6);
        let back = ms.mirrored(&m).unwrap();
        assert!((back.giver_grasp.position - s.giver_grasp.position).norm() < 1e-9);
        assert!((back.giver_grasp.rotation - s.giver_grasp.rotation).norm() < 1e-9);
        let (a, b) = (back.object.pose_in_giver_hand, s.object.pose_in_giver_hand);
        assert!((a.translation.vector - b.translation.vector).norm() < 1e-9);
        assert!(a.rotation.angle_to(&b.rotation) < 1e-9);
        // and its hands are as clear of each other as the original's
        let (c0, c1) = (p.grasp_contact().unwrap(), mp.grasp_contact().unwrap());
        assert!((c0.slack() - c1.slack()).abs() < 1e-9, "{c0:?} {c1:?}");
    }

    #[test]
    fn example_is_valid_and_consistent() {
        let m = RobotModel::default_herb();
        let p = Problem::example(&m).unwrap();
        let s = p.spec();
        let f = p.taker_in_giver();
        // eq. 1 by hand
        let expect =
            s.giver_grasp.rotation.transpose() * (s.taker_grasp.position - s.giver_grasp.position);
        assert!((f.p - expect).norm() < 1e-12);
        assert!((f.r - s.giver_grasp.rotation.transpose() * s.taker_grasp.rotation).norm() < 1e-12);
        // composing back gives the taker grasp
        let back = s.giver_grasp.frame().mul(f);
        assert!((back.p - s.taker_grasp.position).norm() < 1e-12);
        assert!((back.r - s.taker_grasp.rotation).norm() < 1e-12);
    }

    #[test]
    fn reach_shell_contains_every_configuration_and_finds_the_wrist() {
        let m = RobotModel::default_herb();
        for side in Side::BOTH {
            let arm = m.arm(side);
            let shell = ReachShell::of(&m, side).unwrap();
            for k in 0..50 {
                let q: JointVector = std::array::from_fn(|i| {
                    let t = ((k * 7 + i * 13) % 17) as f64 / 16.0;
                    arm.lower[i] + t * (arm.upper[i] - arm.lower[i])
                });
                let frames = arm.link_frames_unchecked(&q);
                let hand = frames[8];
                let wrist = hand.transform_point(&shell.wrist_in_hand);
                assert!((wrist - frames[6].p).norm() < 1e-12);
                assert!((wrist - frames[5].p).norm() < 1e-12);
                assert_eq!(shell.violation(&hand), 0.0);
            }
            let far = Frame {
                r: Matrix3::identity(),
                p: shell.shoulder + Vector3::new(3.0, 0.0, 0.0),
            };
            assert!(shell.violation(&far) > 1.0);
        }
    }

    fn example_spec(m: &RobotModel) -> ProblemSpec {
        Problem::example(m).unwrap().spec().clone()
    }

    #[test]
    fn bad_inputs_are_typed_errors() {
        let m = RobotModel::default_herb();
        let mut s = example_spec(&m);
        s.giver_grasp.position.x = f64::NAN;
        assert!(matches!(
            Problem::new(&m, s).unwrap_err(),
            ProblemError::NotFinite {
                field: "giver_grasp.position"
            }
        ));
        let mut s = example_spec(&m);
        s.taker_grasp.rotation[(0, 0)] += 0.1;
        assert!(matches!(
            Problem::new(&m, s).unwrap_err(),
            ProblemError::NotRotation {
                field: "taker_grasp.rotation",
                ..
            }
        ));
        let mut s = example_spec(&m);
        s.taker_grasp.rotation = -s.taker_grasp.rotation; // a reflection, det −1
        assert!(matches!(
            Problem::new(&m, s).unwrap_err(),
            ProblemError::NotRotation { .. }
        ));
        let mut s = example_spec(&m);
        s.q_taker[3] = 10.0;
        assert!(matches!(
            Problem::new(&m, s).unwrap_err(),
            ProblemError::Joint {
                field: "q_taker",
                ..
            }
        ));
        let mut s = example_spec(&m);
        s.q_giver[0] += 0.2;
        assert!(matches!(
            Problem::new(&m, s).unwrap_err(),
            ProblemError::InconsistentGiver { .. }
        ));
        let mut s = example_spec(&m);
        s.taker_grasp.position.y += 5.0;
        assert!(matches!(
            Problem::new(&m, s).unwrap_err(),
            ProblemError::GraspsTooFarApart { .. }
        ));
        let mut s = example_spec(&m);
        s.object.half_extents.z = 0.0;
        assert!(matches!(
            Problem::new(&m, s).unwrap_err(),
            ProblemError::Object(_)
        ));
        let s = example_spec(&m);
        let opts = CostOptions {
            clearance: -1.0,
            ..CostOptions::default()
        };
        assert!(matches!(
            Problem::with_options(&m, s, opts).unwrap_err(),
            ProblemError::Options {
                field: "clearance",
                ..
            }
        ));
    }

    #[test]
    fn a_grasp_rotation_must_be_orthonormal_within_the_tolerance() {
        let m = RobotModel::default_herb();
        let shear = Matrix3::new(1.0, 1e-3, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0); // det 1
        let scaled = Matrix3::identity() * 1.001; // orthogonal axes, not unit
        for (which, r, det_ok) in [("giver", shear, true), ("taker", scaled, false)] {
            let mut s = example_spec(&m);
            let g = if which == "giver" {
                &mut s.giver_grasp
            } else {
                &mut s.taker_grasp
            };
            g.rotation *= r;
            let expect = rotation_deviation(&g.rotation);
            let e = Problem::new(&m, s).unwrap_err();
            let ProblemError::NotRotation {
                field,
                deviation,
                det,
            } = e
            else {
                panic!("{e:?}");
            };
            assert_eq!(field, format!("{which}_grasp.rotation"));
            assert_eq!((deviation, det), expect);
            assert!(deviation > ROTATION_TOLERANCE);
            assert_eq!((det - 1.0).abs() < 1e-9, det_ok, "{det}");
            assert!(e.to_string().contains(which) && e.to_string().contains("det"));
        }
        // within the tolerance: accepted (a rotation written out to ~9 digits)
        let mut s = example_spec(&m);
        s.taker_grasp.rotation *= Matrix3::new(1.0, 1e-9, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0);
        assert!(Problem::new(&m, s).is_ok());
        // NaN entries are not finite, not a NaN deviation that passes
        let mut s = example_spec(&m);
        s.giver_grasp.rotation[(1, 2)] = f64::NAN;
        assert!(matches!(
            Problem::new(&m, s).unwrap_err(),
            ProblemError::NotFinite {
                field: "giver_grasp.rotation"
            }
        ));
        assert!(check_rotation("r", &Matrix3::from_element(f64::NAN)).is_err());
    }

    #[test]
    fn direction_names_the_arms() {
        assert_eq!(Side::from(Direction::RightToLeft.giver()), Side::Right);
        assert_eq!(Side::from(Direction::RightToLeft.taker()), Side::Left);
        assert_eq!(Side::from(Direction::LeftToRight.giver()), Side::Left);
        assert_eq!(Side::from(Direction::LeftToRight.taker()), Side::Right);
    }
}
