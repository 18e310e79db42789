//! A fixed table of example regrasping phases for the paper's four objects (water bottle, spray
//! bottle, coffee can, drill): the training data of the seeds (paper IV-C) and the problems of
//! experiment V-A, until the object library of another crate replaces it.
//!
//! An object stands upright on the table; its frame has the origin at the centre of its base,
//! z up. A grasp is a point on its surface with the hand's approach (hand z, into the object)
//! and finger line (hand x), as the grasp synthesis would give. A phase places the object at a
//! table position and yaw; of a grasp pair, the grasp farther from the taker's shoulder goes to
//! the giver (paper IV-A: the point farther from the left arm to the right arm).

use std::f64::consts::PI;

use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use robot::{IkError, IkOptions, RobotModel, Side};
use serde::{Deserialize, Serialize};

use planner::{Direction, Grasp, ObjectBox, Problem, ProblemError, ProblemSpec};

/// The paper's objects.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum ObjectKind {
    /// A 0.5 l water bottle.
    WaterBottle,
    /// A trigger spray bottle.
    SprayBottle,
    /// YCB 002, the master chef coffee can.
    CoffeeCan,
    /// YCB 035, the power drill, standing on its battery.
    Drill,
}

impl ObjectKind {
    /// All four, in the paper's order.
    pub const ALL: [ObjectKind; 4] = [
        ObjectKind::WaterBottle,
        ObjectKind::SprayBottle,
        ObjectKind::CoffeeCan,
        ObjectKind::Drill,
    ];

    /// Short name for reports.
    pub fn name(self) -> &'static str {
        match self {
            ObjectKind::WaterBottle => "water bottle",
            ObjectKind::SprayBottle => "spray bottle",
            ObjectKind::CoffeeCan => "coffee can",
            ObjectKind::Drill => "drill",
        }
    }

    /// The object's entry in the table.
    pub fn example(self) -> ExampleObject {
        example_object(self)
    }
}

/// A grasp in the object frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ExampleGrasp {
    /// Grasp point on the surface (m).
    pub point: [f64; 3],
    /// Approach direction, hand z (unit, pointing into the object).
    pub approach: [f64; 3],
    /// Finger line, hand x (unit, orthogonal to the approach).
    pub fingers: [f64; 3],
}

impl ExampleGrasp {
    /// Hand rotation in the object frame (columns x, y = z × x, z).
    pub fn rotation(&self) -> Matrix3<f64> {
        let z = Vector3::from(self.approach).normalize();
        let x = Vector3::from(self.fingers).normalize();
        Matrix3::from_columns(&[x, z.cross(&x), z])
    }
}

/// An object of the table: its bounding box and the grasp pairs the examples use.
#[derive(Debug, Clone, PartialEq)]
pub struct ExampleObject {
    /// Which.
    pub kind: ObjectKind,
    /// Bounding box size (m): x, y (horizontal), z (height).
    pub size: [f64; 3],
    /// Grasp pairs (two hands on the object at once).
    pub pairs: Vec<[ExampleGrasp; 2]>,
}

const UP: [f64; 3] = [0.0, 0.0, 1.0];

/// Objects shorter than this (m) get no side-and-top pair: two BarrettHands' finger envelopes
/// (0.06 m capsules about the grasp centres) cannot both fit.
const SHORTEST_FOR_TOP_GRASP: f64 = 0.18;

/// Four pairs on a box of size `[sx, sy, h]` standing on its base: opposite sides across y at
/// two heights, opposite sides across x, a side with the top (two adjacent sides when the box
/// is short), two adjacent sides. The heights are far apart: both hands must fit on the
/// object at once, clear of each other.
fn box_pairs(size: [f64; 3], low: f64, high: f64) -> Vec<[ExampleGrasp; 2]> {
    let (a, b, h) = (0.5 * size[0], 0.5 * size[1], size[2]);
    let side = |point: [f64; 3], approach: [f64; 3]| ExampleGrasp {
        point,
        approach,
        fingers: UP,
    };
    vec![
        [
            side([0.0, -b, low * h], [0.0, 1.0, 0.0]),
            side([0.0, b, high * h], [0.0, -1.0, 0.0]),
        ],
        [
            side([-a, 0.0, low * h], [1.0, 0.0, 0.0]),
            side([a, 0.0, high * h], [-1.0, 0.0, 0.0]),
        ],
        if h >= SHORTEST_FOR_TOP_GRASP {
            [
                side([0.0, -b, low * h], [0.0, 1.0, 0.0]),
                ExampleGrasp {
                    point: [0.0, 0.0, h],
                    approach: [0.0, 0.0, -1.0],
                    fingers: [1.0, 0.0, 0.0],
                },
            ]
        } else {
            // too short for a hand on the side and one on top (their envelopes meet): two
            // adjacent sides, the other way round from the last pair
            [
                side([0.0, -b, low * h], [0.0, 1.0, 0.0]),
                side([a, 0.0, high * h], [-1.0, 0.0, 0.0]),
            ]
        },
        [
            side([-a, 0.0, low * h], [1.0, 0.0, 0.0]),
            side([0.0, b, high * h], [0.0, -1.0, 0.0]),
        ],
    ]
}

fn example_object(kind: ObjectKind) -> ExampleObject {
    // sizes: the YCB objects' bounding boxes (coffee can 002, drill 035) and common products
    let (size, low, high) = match kind {
        ObjectKind::WaterBottle => ([0.065, 0.065, 0.215], 0.10, 0.90),
        ObjectKind::SprayBottle => ([0.095, 0.060, 0.250], 0.10, 0.90),
        ObjectKind::CoffeeCan => ([0.102, 0.102, 0.140], 0.02, 0.98),
        ObjectKind::Drill => ([0.185, 0.060, 0.200], 0.05, 0.95),
    };
    ExampleObject {
        kind,
        size,
        pairs: box_pairs(size, low, high),
    }
}

/// One regrasping phase of the table: an object, a grasp pair, where it stands.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ExamplePhase {
    /// Which object.
    pub object: ObjectKind,
    /// Index into its grasp pairs.
    pub pair: usize,
    /// Position of the base centre on the table top (torso x, y; m).
    pub position: [f64; 2],
    /// Rotation about the vertical (rad).
    pub yaw: f64,
}

/// A phase that cannot become a problem.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PhaseError {
    /// The grasp pair index is out of range.
    #[error("{object:?} has {count} grasp pairs, not {pair}")]
    NoSuchPair {
        /// Object.
        object: ObjectKind,
        /// Index asked.
        pair: usize,
        /// Pairs available.
        count: usize,
    },
    /// The robot has no table to stand the object on.
    #[error("the robot model has no table")]
    NoTable,
    /// The giver cannot reach its grasp.
    #[error("the giver cannot reach its grasp: {0}")]
    Unreachable(IkError),
    /// The two hands (or a palm and the object) collide at the grasps, so no handover of
    /// this pair is feasible.
    #[error("the grasps collide: the hands' slack is {slack:.3} m")]
    GraspsCollide {
        /// Distance less the distance the pair must keep (m, negative).
        slack: f64,
    },
    /// The problem is not valid.
    #[error(transparent)]
    Problem(#[from] ProblemError),
}

/// Height of the table top (m), from the robot's collision model.
pub fn table_top(model: &RobotModel) -> Option<f64> {
    let t = model.collision().table()?;
    Some(
        t.center.z
            + (0..3)
                .map(|k| t.rotation[(2, k)].abs() * t.half_extents[k])
                .sum::<f64>(),
    )
}

impl ExamplePhase {
    /// The problem of this phase, the right arm giving: the giver's configuration is the IK
    /// solution nearest its home, the taker starts at its home.
    pub fn spec(&self, model: &RobotModel) -> Result<ProblemSpec, PhaseError> {
        let obj = self.object.example();
        let pair = obj.pairs.get(self.pair).ok_or(PhaseError::NoSuchPair {
            object: self.object,
            pair: self.pair,
            count: obj.pairs.len(),
        })?;
        let top = table_top(model).ok_or(PhaseError::NoTable)?;
        let r_obj = *Rotation3::from_axis_angle(&Vector3::z_axis(), self.yaw).matrix();
        let base = Vector3::new(self.position[0], self.position[1], top);
        let world = |g: &ExampleGrasp| Grasp {
            position: base + r_obj * Vector3::from(g.point),
            rotation: r_obj * g.rotation(),
        };
        let (a, b) = (world(&pair[0]), world(&pair[1]));
        let direction = Direction::RightToLeft;
        let taker_shoulder = model.arm(direction.taker()).mount.translation.vector;
        let far = |g: &Grasp| (g.position - taker_shoulder).norm();
        let (giver, taker) = if far(&a) >= far(&b) { (a, b) } else { (b, a) };
        let hand = Isometry3::from_parts(
            Translation3::from(giver.position),
            UnitQuaternion::from_matrix(&giver.rotation),
        );
        let right = model.arm(Side::Right);
        let q_giver = model
            .solve_ik(Side::Right, &hand, &right.home, &IkOptions::default())
            .map_err(PhaseError::Unreachable)?
            .q;
        // the object's box in the giver's hand frame
        let half = Vector3::from(obj.size) * 0.5;
        let centre = base + r_obj * Vector3::new(0.0, 0.0, half.z);
        let rt = giver.rotation.transpose();
        let object = ObjectBox {
            half_extents: half,
            pose_in_giver_hand: Isometry3::from_parts(
                Translation3::from(rt * (centre - giver.position)),
                UnitQuaternion::from_matrix(&(rt * r_obj)),
            ),
        };
        let spec = ProblemSpec {
            direction,
            giver_grasp: giver,
            taker_grasp: taker,
            q_giver,
            q_taker: model.arm(Side::Left).home,
            object,
        };
        // validate here, so that callers only get usable phases
        let problem = Problem::new(model, spec.clone())?;
        if let Some(c) = problem.grasp_contact()
            && c.slack() < 0.0
        {
            return Err(PhaseError::GraspsCollide { slack: c.slack() });
        }
        Ok(spec)
    }
}

/// Where phases are sampled: object positions on the table in front of the giver (the right
/// arm), to the right of the torso's middle, so the handover has to move them left.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PhaseRegion {
    /// Torso x range (m).
    pub x: (f64, f64),
    /// Torso y range (m).
    pub y: (f64, f64),
}

impl Default for PhaseRegion {
    /// 0.65–0.90 m forward (the table's front edge is at 0.6 m), 0.30–0.70 m to the right.
    fn default() -> Self {
        Self {
            x: (0.65, 0.90),
            y: (-0.70, -0.30),
        }
    }
}

/// `count` phases drawn uniformly (object, pair, position in `region`, yaw in [−π, π)),
/// reproducible from `seed`, each with its problem; draws the giver cannot reach are skipped
/// (at most `20 count` draws are made, so an unreachable region returns fewer phases).
pub fn sample_phases(
    model: &RobotModel,
    objects: &[ObjectKind],
    region: &PhaseRegion,
    count: usize,
    seed: u64,
) -> Vec<(ExamplePhase, ProblemSpec)> {
    let mut rng = StdRng::seed_from_u64(seed);
    let mut out = Vec::with_capacity(count);
    if objects.is_empty() {
        return out;
    }
    for _ in 0..count.saturating_mul(20) {
        if out.len() == count {
            break;
        }
        let object = objects[rng.random_range(0..objects.len())];
        let pairs = object.example().pairs.len();
        let phase = ExamplePhase {
            object,
            pair: rng.random_range(0..pairs),
            position: [
                rng.random_range(region.x.0..=region.x.1),
                rng.random_range(region.y.0..=region.y.1),
            ],
            yaw: rng.random_range(-PI..PI),
        };
        if let Ok(spec) = phase.spec(model) {
            out.push((phase, spec));
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn table_grasps_lie_on_their_boxes_and_face_into_them() {
        for kind in ObjectKind::ALL {
            let o = kind.example();
            assert_eq!(o.pairs.len(), 4);
            let half = Vector3::from(o.size) * 0.5;
            let centre = Vector3::new(0.0, 0.0, half.z);
            for g in o.pairs.iter().flatten() {
                let p = Vector3::from(g.point) - centre;
                // on the surface: within the box, on at least one face
                let on_face = (0..3).any(|i| (p[i].abs() - half[i]).abs() < 1e-12);
                assert!(on_face && (0..3).all(|i| p[i].abs() <= half[i] + 1e-12));
                // the approach points inward: from the point toward the box
                assert!(Vector3::from(g.approach).dot(&p) < 0.0, "{kind:?} {g:?}");
                let r = g.rotation();
                assert!((r.transpose() * r - Matrix3::identity()).norm() < 1e-12);
                assert!((r.determinant() - 1.0).abs() < 1e-12);
            }
        }
        let can = ObjectKind::CoffeeCan.example();
        assert_eq!(can.size, [0.102, 0.102, 0.140]);
    }

    #[test]
    fn every_grasp_pair_leaves_the_two_hands_clear() {
        let m = RobotModel::default_herb();
        let mut report = String::new();
        let mut bad = 0;
        for kind in ObjectKind::ALL {
            for pair in 0..kind.example().pairs.len() {
                // the first placement the giver reaches (the slack does not depend on it)
                let slack = (0..64)
                    .find_map(|k| {
                        let phase = ExamplePhase {
                            object: kind,
                            pair,
                            position: [0.7 + 0.05 * (k % 4) as f64, -0.35 - 0.1 * (k / 16) as f64],
                            yaw: -PI + PI / 2.0 * ((k / 4) % 4) as f64,
                        };
                        match phase.spec(&m) {
                            Ok(spec) => Some(
                                Problem::new(&m, spec)
                                    .unwrap()
                                    .grasp_contact()
                                    .map_or(f64::INFINITY, |c| c.slack()),
                            ),
                            Err(PhaseError::GraspsCollide { slack }) => Some(slack),
                            Err(_) => None,
                        }
                    })
                    .unwrap_or_else(|| panic!("{kind:?} {pair}: no placement reaches it"));
                report += &format!("{kind:?} {pair}: {slack:.3}\n");
                bad += usize::from(slack < 0.0);
            }
        }
        assert_eq!(bad, 0, "{report}");
    }

    #[test]
    fn phases_become_valid_problems_with_the_far_grasp_on_the_giver() {
        let m = RobotModel::default_herb();
        let phases = sample_phases(&m, &ObjectKind::ALL, &PhaseRegion::default(), 6, 1);
        assert_eq!(phases.len(), 6);
        let left = m.arm(Side::Left).mount.translation.vector;
        for (phase, spec) in &phases {
            let far = |p: &Vector3<f64>| (p - left).norm();
            assert!(far(&spec.giver_grasp.position) >= far(&spec.taker_grasp.position));
            let again = phase.spec(&m).unwrap();
            assert_eq!(&again, spec, "deterministic");
            // the grasps stand above the table
            let top = table_top(&m).unwrap();
            assert!(spec.giver_grasp.position.z > top);
        }
        let again = sample_phases(&m, &ObjectKind::ALL, &PhaseRegion::default(), 6, 1);
        assert_eq!(again, phases);
        let bad = ExamplePhase {
            pair: 9,
            ..phases[0].0
        };
        assert!(matches!(
            bad.spec(&m),
            Err(PhaseError::NoSuchPair { pair: 9, .. })
        ));
        let far = ExamplePhase {
            position: [3.0, -2.0],
            ..phases[0].0
        };
        assert!(matches!(far.spec(&m), Err(PhaseError::Unreachable(_))));
    }
}
