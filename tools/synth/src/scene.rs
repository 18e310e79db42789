//! The world (robot table, floor, camera) and random scenes in it: one object on the table
//! within reach of the arm that picks it up and out of reach of the other arm, at a random
//! position and yaw, upright or lying where the object allows, with optional clutter.
//!
//! Reach: an arm reaches a point when it is within `reach_m` of its shoulder; the default is
//! the WAM's largest shoulder–wrist distance from the robot model (about 0.85 m). The object's
//! centre must be within the reach of the picking arm and more than `reach_m + reach_margin_m`
//! from the other shoulder. The object must also be wholly in view of both eyes.

use crate::camera::{StereoCamera, iso_to_pose, pose_to_iso};
use crate::error::{Result, SynthError, invalid};
use crate::mesh::Mesh;
use crate::objects::{ObjectLibrary, ObjectModel, Placement};
use crate::render::{Instance, RenderInput, RenderOptions, RenderedPair, Renderer, instance};
use crate::shape::{Axis, Part, cuboid};
use crate::texture::{Material, MaterialSpec, TextureSpec};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use robot::RobotConfig;
use serde::{Deserialize, Serialize};
use shared_types::Pose;
use std::path::Path;

/// Which arm picks the object up (it ends in the other hand): right-to-left puts the object
/// within the right arm's reach only (camera as configured), left-to-right is the mirror image.
pub use shared_types::Direction;

/// Scene sampling parameters.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneParams {
    pub direction: Direction,
    /// Extra boxes and cylinders on the table.
    pub clutter: usize,
    /// Reach of an arm (m); `None` = the robot model's largest shoulder–wrist distance.
    pub reach_m: Option<f64>,
    /// Extra distance from the other shoulder (m).
    pub reach_margin_m: f64,
    /// Distance from the object's footprint to the table edge (m).
    pub edge_margin_m: f64,
    /// Forced placement (must be allowed by the object), or random among the allowed.
    pub placement: Option<Placement>,
}

impl Default for SceneParams {
    fn default() -> Self {
        SceneParams {
            direction: Direction::RightToLeft,
            clutter: 0,
            reach_m: None,
            reach_margin_m: 0.02,
            edge_margin_m: 0.03,
            placement: None,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase")]
pub enum ClutterShape {
    Box { size: [f64; 3] },
    Cylinder { radius: f64, height: f64 },
}

/// A clutter item: shape, material (index into the world's clutter materials), pose.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Clutter {
    pub shape: ClutterShape,
    pub material: usize,
    /// `torso <- item` (item origin at the centre of its base).
    #[serde(with = "crate::camera::pose_serde")]
    pub pose: Pose,
}

/// One sampled scene; everything needed to render it again from the library and the world.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Scene {
    pub index: u32,
    /// Seed of this scene (derived from the run's seed and the index).
    pub seed: u64,
    pub object: String,
    pub object_index: usize,
    pub class: String,
    pub class_index: usize,
    pub placement: Placement,
    /// Rotation about the torso z axis (rad).
    pub yaw: f64,
    pub direction: Direction,
    /// `torso <- object`.
    #[serde(with = "crate::camera::pose_serde")]
    pub object_to_torso: Pose,
    pub clutter: Vec<Clutter>,
}

/// Table, floor, camera and reach: what stays the same between scenes.
#[derive(Debug, Clone)]
pub struct World {
    pub robot: RobotConfig,
    pub camera: StereoCamera,
    pub table_top_z: f64,
    /// Default reach (m): the robot model's largest shoulder–wrist distance.
    pub model_reach_m: f64,
    table_mesh: Mesh,
    table_pose: Isometry3<f64>,
    table_material: Vec<Material>,
    floor_mesh: Mesh,
    floor_material: Vec<Material>,
    clutter_materials: Vec<Material>,
}

fn material(name: &str, color: [f64; 3], feature_m: f64, contrast: f64) -> Material {
    Material::new(&MaterialSpec {
        name: name.into(),
        color,
        texture: TextureSpec {
            feature_m,
            contrast,
            seed: 0,
        },
    })
}

/// Mixes a run seed and a scene index into a scene seed.
pub fn scene_seed(seed: u64, index: u32) -> u64 {
    let mut x = seed ^ (index as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    x = (x ^ (x >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    x = (x ^ (x >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    x ^ (x >> 31)
}

fn yaw_iso(x: f64, y: f64, z: f64, yaw: f64) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(x, y, z),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw),
    )
}

impl World {
    /// A world from the robot's table and a camera; `camera_path` names the camera file in
    /// errors (the camera must see the table).
    pub fn new(robot: RobotConfig, camera: StereoCamera, camera_path: &Path) -> Result<World> {
        let t = &robot.table;
        if !t.enabled {
            return Err(invalid(
                Path::new("config/robot.toml"),
                "table.enabled",
                "synth needs the table",
            ));
        }
        camera.check_sees_table(t, camera_path)?;
        let model = robot::RobotModel::from_config(robot.clone())
            .map_err(|e| SynthError::Usage(format!("robot model: {e}")))?;
        let model_reach_m = robot::ik::IkSolver::new(model.arm(robot::Side::Right))
            .map(|s| s.reach().1)
            .map_err(|e| SynthError::Usage(format!("robot model: {e}")))?;
        let he = t.half_extents;
        let palette = [
            [0.75, 0.25, 0.2],
            [0.2, 0.45, 0.75],
            [0.3, 0.65, 0.3],
            [0.8, 0.7, 0.25],
            [0.6, 0.35, 0.65],
            [0.35, 0.7, 0.7],
            [0.85, 0.5, 0.2],
            [0.5, 0.5, 0.5],
        ];
        Ok(World {
            table_top_z: t.center[2] + he[2],
            table_mesh: cuboid([2.0 * he[0], 2.0 * he[1], 2.0 * he[2]], [0.0; 3], 0),
            table_pose: yaw_iso(t.center[0], t.center[1], t.center[2], t.yaw),
            table_material: vec![material("table", [0.62, 0.48, 0.34], 0.005, 0.7)],
            floor_mesh: cuboid([20.0, 20.0, 0.02], [4.0, 0.0, -0.01], 0),
            floor_material: vec![material("floor", [0.45, 0.45, 0.48], 0.008, 0.6)],
            clutter_materials: palette
                .iter()
                .enumerate()
                .map(|(i, &c)| material(&format!("clutter{i}"), c, 0.004, 0.6))
                .collect(),
            robot,
            camera,
            model_reach_m,
        })
    }

    /// The camera of a direction (mirrored for left-to-right).
    pub fn camera_for(&self, direction: Direction) -> StereoCamera {
        match direction {
            Direction::RightToLeft => self.camera.clone(),
            Direction::LeftToRight => self.camera.mirrored(),
        }
    }

    fn in_table(&self, x: f64, y: f64, r: f64) -> bool {
        let t = &self.robot.table;
        let (s, c) = t.yaw.sin_cos();
        let (dx, dy) = (x - t.center[0], y - t.center[1]);
        let (lx, ly) = (c * dx + s * dy, -s * dx + c * dy);
        lx.abs() + r <= t.half_extents[0] && ly.abs() + r <= t.half_extents[1]
    }

    fn in_view(camera: &StereoCamera, corners: &[[f64; 3]], margin: f64) -> bool {
        let to_cam = camera.camera_to_torso.inverse();
        let b = camera.calibration.baseline_m;
        let (w, h) = (camera.width as f64, camera.height as f64);
        corners.iter().all(|c| {
            let p = to_cam * Point3::from(*c);
            let Some(l) = camera.project(&p) else {
                return false;
            };
            let r = l[0] - camera.calibration.fx * b / p.z - camera.calibration.doffs();
            l[1] >= margin
                && l[1] <= h - 1.0 - margin
                && l[0] >= margin
                && l[0] <= w - 1.0 - margin
                && r >= margin
                && r <= w - 1.0 - margin
        })
    }

    /// Draws scene `index` of a run with `seed`. Deterministic.
    pub fn sample_scene(
        &self,
        lib: &ObjectLibrary,
        params: &SceneParams,
        seed: u64,
        index: u32,
    ) -> Result<Scene> {
        if lib.objects.is_empty() {
            return Err(SynthError::Sampling("no objects".into()));
        }
        let s = scene_seed(seed, index);
        let mut rng = StdRng::seed_from_u64(s);
        let object_index = rng.random_range(0..lib.objects.len());
        let obj = &lib.objects[object_index];
        let placement = match params.placement {
            Some(p) if obj.placements.contains(&p) => p,
            Some(p) => {
                return Err(SynthError::Sampling(format!(
                    "object `{}` does not allow placement {p:?}",
                    obj.name
                )));
            }
            None => obj.placements[rng.random_range(0..obj.placements.len())],
        };
        let camera = self.camera_for(params.direction);
        let reach = params.reach_m.unwrap_or(self.model_reach_m);
        let (active, other) = match params.direction {
            Direction::RightToLeft => (self.robot.right.mount.xyz, self.robot.left.mount.xyz),
            Direction::LeftToRight => (self.robot.left.mount.xyz, self.robot.right.mount.xyz),
        };
        let dist = |a: [f64; 3], p: Vector3<f64>| (Vector3::from(a) - p).norm();
        let t = &self.robot.table;
        let lying =
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_2);
        for _ in 0..20_000 {
            let yaw = rng.random_range(-std::f64::consts::PI..std::f64::consts::PI);
            let x = t.center[0] + rng.random_range(-t.half_extents[0]..t.half_extents[0]);
            let y = t.center[1] + rng.random_range(-t.half_extents[1]..t.half_extents[1]);
            let rot = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw)
                * if placement == Placement::Lying {
                    lying
                } else {
                    UnitQuaternion::identity()
                };
            // Bounding box of the rotated object (over its distinct vertices).
            let mut bb = crate::mesh::Aabb::EMPTY;
            for p in &obj.vertices {
                bb.grow((rot * Vector3::from(*p)).into());
            }
            let c = bb.center();
            let e = bb.extent();
            let pose = Isometry3::from_parts(
                Translation3::new(x - c[0], y - c[1], self.table_top_z - bb.min[2]),
                rot,
            );
            let centre = Vector3::new(x, y, self.table_top_z + 0.5 * e[2]);
            let footprint = 0.5 * (e[0] * e[0] + e[1] * e[1]).sqrt();
            if !self.in_table(x, y, footprint + params.edge_margin_m) {
                continue;
            }
            if dist(active, centre) > reach || dist(other, centre) < reach + params.reach_margin_m {
                continue;
            }
            let tr = pose.translation.vector;
            let world_bb = crate::mesh::Aabb {
                min: std::array::from_fn(|k| bb.min[k] + tr[k]),
                max: std::array::from_fn(|k| bb.max[k] + tr[k]),
            };
            if !Self::in_view(&camera, &world_bb.corners(), 8.0) {
                continue;
            }
            let clutter = self.sample_clutter(&mut rng, params.clutter, &camera, [x, y], footprint);
            return Ok(Scene {
                index,
                seed: s,
                object: obj.name.clone(),
                object_index,
                class: obj.class.clone(),
                class_index: lib.class_index(&obj.class),
                placement,
                yaw,
                direction: params.direction,
                object_to_torso: iso_to_pose(&pose),
                clutter,
            });
        }
        Err(SynthError::Sampling(format!(
            "no placement of `{}` ({placement:?}) on the table is within {reach:.3} m of the picking shoulder, beyond {:.3} m of the other and in view of the camera",
            obj.name,
            reach + params.reach_margin_m
        )))
    }

    fn sample_clutter(
        &self,
        rng: &mut StdRng,
        k: usize,
        camera: &StereoCamera,
        obj_xy: [f64; 2],
        obj_r: f64,
    ) -> Vec<Clutter> {
        let mut placed: Vec<([f64; 2], f64)> = vec![(obj_xy, obj_r)];
        let mut items = Vec::new();
        for _ in 0..k {
            for _attempt in 0..200 {
                let shape = if rng.random_bool(0.5) {
                    ClutterShape::Box {
                        size: [
                            rng.random_range(0.03..0.09),
                            rng.random_range(0.03..0.09),
                            rng.random_range(0.02..0.12),
                        ],
                    }
                } else {
                    ClutterShape::Cylinder {
                        radius: rng.random_range(0.015..0.045),
                        height: rng.random_range(0.03..0.15),
                    }
                };
                let r = match &shape {
                    ClutterShape::Box { size } => {
                        0.5 * (size[0] * size[0] + size[1] * size[1]).sqrt()
                    }
                    ClutterShape::Cylinder { radius, .. } => *radius,
                };
                let t = &self.robot.table;
                let x = t.center[0] + rng.random_range(-t.half_extents[0]..t.half_extents[0]);
                let y = t.center[1] + rng.random_range(-t.half_extents[1]..t.half_extents[1]);
                let yaw = rng.random_range(-std::f64::consts::PI..std::f64::consts::PI);
                let free = placed.iter().all(|(p, pr)| {
                    ((p[0] - x).powi(2) + (p[1] - y).powi(2)).sqrt() > pr + r + 0.02
                });
                let on_table = self.in_table(x, y, r + 0.01);
                let centre = [x, y, self.table_top_z + 0.01];
                if !(free && on_table && Self::in_view(camera, &[centre], 0.0)) {
                    continue;
                }
                placed.push(([x, y], r));
                items.push(Clutter {
                    shape,
                    material: rng.random_range(0..self.clutter_materials.len()),
                    pose: iso_to_pose(&yaw_iso(x, y, self.table_top_z, yaw)),
                });
                break;
            }
        }
        items
    }

    /// The object of a scene in `lib` (by name, falling back to the stored index).
    pub fn scene_object<'l>(
        &self,
        lib: &'l ObjectLibrary,
        scene: &Scene,
    ) -> Result<&'l ObjectModel> {
        lib.objects
            .iter()
            .find(|o| o.name == scene.object)
            .ok_or_else(|| {
                SynthError::Usage(format!(
                    "scene {} needs object `{}`, not in the library",
                    scene.index, scene.object
                ))
            })
    }

    /// Renders a scene with the camera of its direction.
    pub fn render(
        &self,
        renderer: &mut Renderer,
        lib: &ObjectLibrary,
        scene: &Scene,
        opts: &RenderOptions,
    ) -> Result<RenderedPair> {
        let obj = self.scene_object(lib, scene)?;
        let clutter_meshes: Vec<Mesh> = scene
            .clutter
            .iter()
            .map(|c| match c.shape {
                ClutterShape::Box { size } => cuboid(size, [0.0, 0.0, size[2] / 2.0], 0),
                ClutterShape::Cylinder { radius, height } => Part::Cylinder {
                    material: String::new(),
                    radius,
                    height,
                    center: [0.0, 0.0, height / 2.0],
                    axis: Axis::Z,
                }
                .tessellate(0),
            })
            .collect();
        let mut instances = vec![
            Instance {
                mesh: &self.floor_mesh,
                materials: &self.floor_material,
                pose: Isometry3::identity(),
                id: instance::FLOOR,
            },
            Instance {
                mesh: &self.table_mesh,
                materials: &self.table_material,
                pose: self.table_pose,
                id: instance::TABLE,
            },
            Instance {
                mesh: &obj.mesh,
                materials: &obj.materials,
                pose: pose_to_iso(&scene.object_to_torso),
                id: instance::OBJECT,
            },
        ];
        for (k, (c, m)) in scene.clutter.iter().zip(&clutter_meshes).enumerate() {
            let mi = c.material.min(self.clutter_materials.len() - 1);
            instances.push(Instance {
                mesh: m,
                materials: &self.clutter_materials[mi..mi + 1],
                pose: pose_to_iso(&c.pose),
                id: instance::CLUTTER.saturating_add(k.min(250) as u8),
            });
        }
        let input = RenderInput {
            instances,
            target: Some(obj),
            table_top_z: self.table_top_z,
        };
        let camera = self.camera_for(scene.direction);
        Ok(renderer.render(&camera, &input, opts))
    }
}
