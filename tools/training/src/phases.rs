//! Regrasping phases from the scene generator: the training phases of the seeds (paper IV-C)
//! and the problems of experiment V-A (`regrasp eval optimizer`).
//!
//! The object stands (or lies) on the robot's table where `synth` samples its scenes, at a
//! random position and yaw. Two grasps are drawn from its annotations: a point on the mesh
//! surface inside a grasp region, with one of the region's hand orientations (or the same
//! turned half a turn about the approach, an equivalent BarrettHand grasp), on a face the
//! hand can approach (the outward normal within 60° of the approach, reversed). A draw becomes
//! a phase when
//! * both grasp points are at least 5 cm above the table (the paper's rule for grasp points),
//! * the giver's IK reaches its grasp with the arm clear of the table, the torso and itself,
//! * the two hands and the object fit together (`Problem::grasp_contact`).
//!
//! Of the two grasps, the one farther from the taker's shoulder goes to the giver (paper IV-A:
//! the point farther from the left arm goes to the right one). A scene where no draw succeeds
//! is replaced by the next one, so objects end up where the giver can reach an annotated grasp.

use std::f64::consts::PI;

use nalgebra::{Isometry3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use robot::{IkOptions, RobotModel};
use serde::{Deserialize, Serialize};
use synth::objects::{ObjectModel, Placement};
use synth::scene::scene_seed;
use synth::{Direction, ObjectLibrary, SceneParams, StereoCamera, World};

use planner::{Grasp, ObjectBox, Problem, ProblemError, ProblemSpec};

/// Grasp points must stand this high above the table (m).
pub const MIN_GRASP_HEIGHT: f64 = 0.05;

/// Grasp draws tried per scene before the object is placed elsewhere.
const DRAWS_PER_SCENE: usize = 100;

/// Scenes tried per phase asked before giving up. Two BarrettHands fit together on few grasp
/// pairs of a small object (a water bottle: about one scene in a hundred), and a failed scene
/// costs about a millisecond.
const SCENES_PER_PHASE: u32 = 5000;

/// One phase as drawn: enough to find it again and to say what it is.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WorldPhase {
    /// Object name (its file's `name`).
    pub object: String,
    /// Who gives.
    pub direction: Direction,
    /// How it rests on the table.
    pub placement: Placement,
    /// Scene index in the sampling run.
    pub scene: u32,
    /// Object origin in the torso frame (m).
    pub position: [f64; 3],
    /// Rotation about the vertical (rad).
    pub yaw: f64,
    /// Grasp region of the giver's grasp.
    pub giver_region: String,
    /// Grasp region of the taker's grasp.
    pub taker_region: String,
}

/// Phases that cannot be drawn.
#[derive(Debug, thiserror::Error)]
pub enum PhaseError {
    /// The object has no grasp annotations.
    #[error("object `{0}` has no [[grasps]] annotations")]
    NoGrasps(String),
    /// No part of the object's surface lies in its grasp regions.
    #[error("object `{0}`: no part of its surface lies in its grasp regions")]
    NoGraspSurface(String),
    /// The scene generator cannot place the object.
    #[error("placing `{object}`")]
    Scene {
        /// Object.
        object: String,
        /// Why.
        source: Box<synth::SynthError>,
    },
    /// Too few draws succeeded.
    #[error(
        "`{object}` {direction}: only {found} of {asked} phases in {scenes} scenes (no placement where the giver reaches an annotated grasp the other hand can share)"
    )]
    TooFew {
        /// Object.
        object: String,
        /// Direction.
        direction: &'static str,
        /// Phases found.
        found: usize,
        /// Phases asked.
        asked: usize,
        /// Scenes tried.
        scenes: u32,
    },
    /// A drawn phase is not a valid problem (a bug: the draw validates).
    #[error(transparent)]
    Problem(#[from] ProblemError),
}

/// The generator's world for the robot model: its table, and the built-in camera (equal to
/// `config/camera.toml`) for the in-view test of the placements.
pub fn default_world(model: &RobotModel) -> anyhow::Result<World> {
    Ok(World::new(
        model.config().clone(),
        StereoCamera::default_bumblebee(),
        std::path::Path::new("<built-in camera>"),
    )?)
}

/// The four trained objects of `config/objects/` (water bottle, spray bottle, coffee can,
/// drill), procedural, so no data root is needed.
pub fn default_objects() -> anyhow::Result<ObjectLibrary> {
    Ok(ObjectLibrary::load(
        &[synth::config_dir().join("objects")],
        None,
    )?)
}

/// An annotated grasp on the placed object.
#[derive(Debug, Clone)]
struct Draw {
    region: usize,
    grasp: Grasp,
}

/// Draws phases of one object.
pub struct PhaseSampler<'a> {
    model: &'a RobotModel,
    world: &'a World,
    object: &'a ObjectModel,
    single: ObjectLibrary,
    /// The triangles that touch a grasp region, and their cumulative areas (for surface
    /// points uniform over them).
    triangles: Vec<usize>,
    area_cdf: Vec<f64>,
}

impl<'a> PhaseSampler<'a> {
    /// A sampler of `object` in `world`.
    pub fn new(
        model: &'a RobotModel,
        world: &'a World,
        object: &'a ObjectModel,
    ) -> Result<Self, PhaseError> {
        if object.grasps.is_empty() {
            return Err(PhaseError::NoGrasps(object.name.clone()));
        }
        let (mut total, mut triangles, mut area_cdf) = (0.0, Vec::new(), Vec::new());
        for (i, t) in object.mesh.triangles.iter().enumerate() {
            // a triangle with no corner and no centroid in a region is skipped (a region
            // smaller than one triangle is then missed: the object's tessellation is fine)
            let in_region =
                t.p.iter()
                    .copied()
                    .chain([t.centroid()])
                    .any(|p| object.grasp_label(p) > 0);
            if in_region {
                let [a, b, c] = t.p.map(Vector3::from);
                total += 0.5 * (b - a).cross(&(c - a)).norm();
                triangles.push(i);
                area_cdf.push(total);
            }
        }
        if triangles.is_empty() {
            return Err(PhaseError::NoGraspSurface(object.name.clone()));
        }
        Ok(Self {
            model,
            world,
            object,
            single: ObjectLibrary::from_objects(vec![object.clone()]),
            triangles,
            area_cdf,
        })
    }

    /// `count` phases, the k-th giving in `directions[k % len]`, reproducible from `seed`.
    pub fn sample(
        &self,
        directions: &[Direction],
        count: usize,
        seed: u64,
    ) -> Result<Vec<(WorldPhase, ProblemSpec)>, PhaseError> {
        let mut out = Vec::with_capacity(count);
        let mut scene = 0u32;
        for k in 0..count {
            let direction = directions[k % directions.len().max(1)];
            let limit = scene + SCENES_PER_PHASE;
            let found = loop {
                if scene >= limit {
                    break None;
                }
                let s = scene;
                scene += 1;
                if let Some(p) = self.phase_in_scene(direction, seed, s)? {
                    break Some(p);
                }
            };
            match found {
                Some(p) => out.push(p),
                None => {
                    return Err(PhaseError::TooFew {
                        object: self.object.name.clone(),
                        direction: direction.name(),
                        found: out.len(),
                        asked: count,
                        scenes: scene,
                    });
                }
            }
        }
        Ok(out)
    }

    /// The first good grasp pair of scene `index`, if any draw gives one.
    fn phase_in_scene(
        &self,
        direction: Direction,
        seed: u64,
        index: u32,
    ) -> Result<Option<(WorldPhase, ProblemSpec)>, PhaseError> {
        let params = SceneParams {
            direction,
            ..SceneParams::default()
        };
        let scene = self
            .world
            .sample_scene(&self.single, &params, seed, index)
            .map_err(|source| PhaseError::Scene {
                object: self.object.name.clone(),
                source: Box::new(source),
            })?;
        let pose = synth::camera::pose_to_iso(&scene.object_to_torso);
        let mut rng = StdRng::seed_from_u64(scene_seed(scene.seed, 0x6772_6173));
        let taker_shoulder = self.model.arm(direction.taker()).mount.translation.vector;
        for _ in 0..DRAWS_PER_SCENE {
            let (Some(a), Some(b)) = (self.draw(&mut rng, &pose), self.draw(&mut rng, &pose))
            else {
                continue;
            };
            // of the pair, the grasp farther from the taker's shoulder is the giver's (IV-A)
            let far = |d: &Draw| (d.grasp.position - taker_shoulder).norm();
            let (giver, taker) = if far(&a) >= far(&b) { (a, b) } else { (b, a) };
            if let Some(spec) = self.spec(direction, &pose, &giver, &taker)? {
                let t = pose.translation.vector;
                let phase = WorldPhase {
                    object: self.object.name.clone(),
                    direction,
                    placement: scene.placement,
                    scene: index,
                    position: [t.x, t.y, t.z],
                    yaw: scene.yaw,
                    giver_region: self.object.grasps[giver.region].name.clone(),
                    taker_region: self.object.grasps[taker.region].name.clone(),
                };
                return Ok(Some((phase, spec)));
            }
        }
        Ok(None)
    }

    /// An annotated grasp at a random surface point of the object posed at `pose`
    /// (`torso <- object`), or `None` when the point is in no region, the hand would not come
    /// at its face, or it is too low.
    fn draw(&self, rng: &mut StdRng, pose: &Isometry3<f64>) -> Option<Draw> {
        let total = *self.area_cdf.last()?;
        let u = rng.random_range(0.0..total);
        let i = self.area_cdf.partition_point(|&c| c < u);
        let t = &self.object.mesh.triangles[*self.triangles.get(i)?];
        // uniform on the triangle
        let (mut r1, mut r2) = (rng.random_range(0.0..1.0), rng.random_range(0.0..1.0));
        if r1 + r2 > 1.0 {
            (r1, r2) = (1.0 - r1, 1.0 - r2);
        }
        let [a, b, c] = t.p.map(Vector3::from);
        let p = a + r1 * (b - a) + r2 * (c - a);
        let region = self.object.grasp_label(p.into()).checked_sub(1)? as usize;
        let g = &self.object.grasps[region];
        let o = &g.orientations[rng.random_range(0..g.orientations.len().max(1))];
        // a BarrettHand grasp turned half a turn about its approach is the same grasp (the
        // thumb and fingers 1-2 swap sides; the envelope is symmetric), and often the only one
        // the other arm can take: either is drawn
        let mut r_obj = g.hand_rotation(o, p.into());
        if rng.random_bool(0.5) {
            r_obj *= Rotation3::from_axis_angle(&Vector3::z_axis(), PI);
        }
        let normal: Vector3<f64> = t.n.iter().map(|n| Vector3::from(n.map(f64::from))).sum();
        let approach = r_obj * Vector3::z();
        if normal.try_normalize(1e-9)?.dot(&approach) > -0.5 {
            return None;
        }
        let position = pose * Point3::from(p);
        if position.z < self.world.table_top_z + MIN_GRASP_HEIGHT {
            return None;
        }
        Some(Draw {
            region,
            grasp: Grasp {
                position: position.coords,
                rotation: pose.rotation.to_rotation_matrix().matrix() * r_obj.matrix(),
            },
        })
    }

    /// The problem of a grasp pair (the giver's first), or `None` when the giver cannot take
    /// its grasp or the hands do not fit.
    fn spec(
        &self,
        direction: Direction,
        pose: &Isometry3<f64>,
        giver: &Draw,
        taker: &Draw,
    ) -> Result<Option<ProblemSpec>, PhaseError> {
        let m = self.model;
        let (giver, taker) = (giver.grasp, taker.grasp);
        let arm = m.arm(direction.giver());
        let hand = Isometry3::from_parts(
            Translation3::from(giver.position),
            UnitQuaternion::from_matrix(&giver.rotation),
        );
        let Ok(sol) = m.solve_ik(
            direction.giver().into(),
            &hand,
            &arm.home,
            &IkOptions::default(),
        ) else {
            return Ok(None);
        };
        let col = m.collision();
        let Ok(posed) = col.pose_arm(arm, &sol.q) else {
            return Ok(None);
        };
        let clear = |p: Option<robot::collision::Proximity>| p.is_none_or(|p| p.distance > 0.0);
        if !(clear(col.arm_table(&posed))
            && clear(col.arm_torso(&posed))
            && clear(col.self_collision(&posed)))
        {
            return Ok(None);
        }
        // the object's bounding box in the giver's hand frame
        let bb = &self.object.bbox;
        let centre = Vector3::from(bb.center());
        let half = Vector3::from(bb.extent()) * 0.5;
        let in_hand = hand.inverse() * pose * Translation3::from(centre);
        let spec = ProblemSpec {
            direction,
            giver_grasp: giver,
            taker_grasp: taker,
            q_giver: sol.q,
            q_taker: m.arm(direction.taker()).home,
            object: ObjectBox {
                half_extents: half,
                pose_in_giver_hand: in_hand,
            },
        };
        let problem = Problem::new(m, spec.clone())?;
        if problem.grasp_contact().is_some_and(|c| c.slack() < 0.0) {
            return Ok(None);
        }
        Ok(Some(spec))
    }
}

/// `per_object` phases of every object of `lib`, directions alternating (right-to-left
/// first), reproducible from `seed` (each object's sampling uses its own seed from it).
pub fn sample_phases(
    model: &RobotModel,
    world: &World,
    lib: &ObjectLibrary,
    per_object: usize,
    seed: u64,
) -> Result<Vec<(WorldPhase, ProblemSpec)>, PhaseError> {
    let both = [Direction::RightToLeft, Direction::LeftToRight];
    let mut out = Vec::with_capacity(per_object * lib.objects.len());
    for (k, object) in lib.objects.iter().enumerate() {
        let s = scene_seed(seed, k as u32);
        out.extend(PhaseSampler::new(model, world, object)?.sample(&both, per_object, s)?);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use robot::Side;

    #[test]
    fn phases_are_valid_problems_on_the_table_in_both_directions() {
        let m = RobotModel::default_herb();
        let world = default_world(&m).unwrap();
        let lib = default_objects().unwrap();
        assert_eq!(lib.objects.len(), 4);
        let phases = sample_phases(&m, &world, &lib, 2, 7).unwrap();
        assert_eq!(phases.len(), 8);
        let top = world.table_top_z;
        for (i, (phase, spec)) in phases.iter().enumerate() {
            let want = if i % 2 == 0 {
                Direction::RightToLeft
            } else {
                Direction::LeftToRight
            };
            assert_eq!((phase.direction, spec.direction), (want, want));
            // the far grasp is the giver's, both above the table
            let taker = m.arm(Side::from(want.taker())).mount.translation.vector;
            let far = |g: &Grasp| (g.position - taker).norm();
            assert!(
                far(&spec.giver_grasp) >= far(&spec.taker_grasp),
                "{phase:?}"
            );
            for g in [&spec.giver_grasp, &spec.taker_grasp] {
                assert!(g.position.z >= top + MIN_GRASP_HEIGHT, "{phase:?}");
            }
            // the giver holds it: its configuration reaches the grasp
            let p = Problem::new(&m, spec.clone()).unwrap();
            assert!(p.grasp_contact().is_none_or(|c| c.slack() >= 0.0));
            let obj = lib.objects.iter().find(|o| o.name == phase.object).unwrap();
            assert!(obj.grasps.iter().any(|g| g.name == phase.giver_region));
        }
        // reproducible, and another seed gives other placements
        let again = sample_phases(&m, &world, &lib, 2, 7).unwrap();
        assert_eq!(again, phases);
        let other = sample_phases(&m, &world, &lib, 2, 8).unwrap();
        assert_ne!(other[0].0.position, phases[0].0.position);
    }

    #[test]
    fn an_object_without_annotations_is_an_error_naming_it() {
        let m = RobotModel::default_herb();
        let world = default_world(&m).unwrap();
        let mut obj = default_objects().unwrap().objects.remove(0);
        obj.grasps.clear();
        let e = PhaseSampler::new(&m, &world, &obj).err().unwrap();
        assert!(e.to_string().contains(&obj.name), "{e}");
    }
}
