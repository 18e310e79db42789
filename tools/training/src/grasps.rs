//! Grasp-synthesis training (paper IV-B), behind `regrasp train grasps`: generator scenes of
//! the trained objects (both directions, random placements, varied lighting and sensor noise)
//! are rendered, each object's cloud C^G is built, and from them the object classifier (a
//! one-against-one SVM on the descriptor) and the per-class grasp databases (annotated hand
//! rotations at labelled grasp points, in the estimated object frame). Held-out scenes of a
//! different seed measure the class accuracy and the hand-orientation error; the model file
//! (`config/models/grasps.json`) records both with the data seeds and counts.
//!
//! Where C^G comes from is a parameter ([`CloudSource`]): [`GroundTruthCloud`] builds it from
//! the renderer's ground truth (depth and object mask, Gaussian depth noise growing with depth
//! so it resembles stereo); [`StereoCloud`] (the default) runs the stereo stage and the
//! perception stage's isolation on the rendered pair, so the models learn, and the held-out
//! figures measure, the clouds the deployed stage sees.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, bail};
use glam::{Quat, Vec3};
use nalgebra::{Point3, Vector3};
use perception::ObjectCloud;
use perception::Plane;
use perception::synthesis::classify::OneVsOneSvm;
use perception::synthesis::cloud::PreparedCloud;
use perception::synthesis::database::{GraspDatabase, GraspSample};
use perception::synthesis::descriptor::{DESCRIPTOR_FIELDS, describe};
use perception::synthesis::metric::{HandSymmetry, orientation_error};
use perception::synthesis::orientation::estimate_frame;
use perception::synthesis::{
    ClassReport, DEFAULT_MODEL_PATH, GraspSynthesis, Hand, ModelMetadata, SynthesisParams,
};
use rayon::prelude::*;
use synth::dataset::{OrientationEntry, OrientationLabel};
use synth::render::instance;
use synth::{Direction, ObjectLibrary, RenderOptions, RenderedPair, Renderer, Scene, World};

/// The SVM hyper-parameters (re-exported for the command line).
pub use perception::synthesis::classify::SvmParams;

/// The default output, relative to the workspace root.
pub const DEFAULT_GRASPS_PATH: &str = DEFAULT_MODEL_PATH;

/// How to get the object's cloud C^G from a rendered pair: the seam where the perception
/// stage's stereo isolation plugs in. `Ok(None)` skips the scene (nothing isolated).
pub trait CloudSource: Sync {
    /// C^G of `pair`, a rendering of `scene` in `world`.
    fn object_cloud(
        &self,
        world: &World,
        scene: &Scene,
        pair: &RenderedPair,
    ) -> anyhow::Result<Option<ObjectCloud>>;
}

impl<F> CloudSource for F
where
    F: Fn(&World, &Scene, &RenderedPair) -> anyhow::Result<Option<ObjectCloud>> + Sync,
{
    fn object_cloud(
        &self,
        world: &World,
        scene: &Scene,
        pair: &RenderedPair,
    ) -> anyhow::Result<Option<ObjectCloud>> {
        self(world, scene, pair)
    }
}

/// Depth noise of [`GroundTruthCloud`]: σ(z) = `sigma0_m + sigma_per_m2 · z²` along the ray (z
/// in m), the quadratic growth of stereo depth error.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DepthNoise {
    /// σ at zero depth (m).
    pub sigma0_m: f64,
    /// Growth with the square of the depth (m per m²).
    pub sigma_per_m2: f64,
}

impl Default for DepthNoise {
    /// About 2 mm at 0.5 m and 4 mm at 1 m.
    fn default() -> Self {
        DepthNoise {
            sigma0_m: 0.0015,
            sigma_per_m2: 0.0025,
        }
    }
}

impl DepthNoise {
    /// σ at depth `z` (m).
    pub fn sigma(&self, z: f64) -> f64 {
        self.sigma0_m + self.sigma_per_m2 * z * z
    }
}

/// C^G from the ground truth: the object's pixels (instance mask) at their true depth plus
/// [`DepthNoise`], moved to the torso with `camera_to_torso`, the table at `world.table_top_z`.
/// The noise is seeded by the scene's seed: deterministic.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct GroundTruthCloud {
    /// Depth noise.
    pub noise: DepthNoise,
}

/// C^G as the perception stage builds it: the stereo stage on the pair, then isolation. What
/// the deployed models meet, so held-out figures measured with it are the honest ones.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct StereoCloud {
    /// Table removal and clustering.
    pub isolation: perception::isolate::IsolationParams,
}

impl CloudSource for StereoCloud {
    fn object_cloud(
        &self,
        world: &World,
        scene: &Scene,
        pair: &RenderedPair,
    ) -> anyhow::Result<Option<ObjectCloud>> {
        use perception::isolate::{IsolationScratch, isolate};
        let camera = world.camera_for(scene.direction);
        // A matcher per call: sources run on several threads at once.
        let mut stereo = crate::scenes::stereo_stage()?;
        let cloud = crate::scenes::stereo_cloud(&mut stereo, pair, &camera.calibration)?;
        Ok(isolate(
            &cloud,
            pair.width,
            pair.height,
            crate::scenes::viewpoint(pair),
            &self.isolation,
            &mut IsolationScratch::default(),
        )
        .ok()
        .map(|i| i.object))
    }
}

/// Where the training and held-out clouds come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum CloudChoice {
    /// Stereo and isolation, as deployed ([`StereoCloud`]).
    #[default]
    Stereo,
    /// The renderer's depth and object mask with stereo-like noise ([`GroundTruthCloud`]).
    GroundTruth,
}

/// SplitMix64 step.
fn splitmix(x: &mut u64) -> u64 {
    *x = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *x;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

fn uniform(state: &mut u64) -> f64 {
    ((splitmix(state) >> 11) as f64 + 0.5) / (1u64 << 53) as f64
}

fn gaussian(state: &mut u64) -> f64 {
    let (u, v) = (uniform(state), uniform(state));
    (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
}

impl CloudSource for GroundTruthCloud {
    fn object_cloud(
        &self,
        world: &World,
        scene: &Scene,
        pair: &RenderedPair,
    ) -> anyhow::Result<Option<ObjectCloud>> {
        let camera = world.camera_for(scene.direction);
        let c = &camera.calibration;
        let g = &pair.gt;
        let w = g.width;
        let mut state = scene.seed ^ 0xC10D_5EED_0000_0001;
        let mut points = Vec::new();
        let mut pixels = Vec::new();
        for k in 0..g.width * g.height {
            if g.instance[k] != instance::OBJECT || !g.depth[k].is_finite() {
                continue;
            }
            let z0 = g.depth[k] as f64;
            let z = z0 + self.noise.sigma(z0) * gaussian(&mut state);
            let (x, y) = ((k % w) as f64, (k / w) as f64);
            let p = Point3::new((x - c.cx_left) / c.fx * z, (y - c.cy) / c.fy * z, z);
            let t = pair.camera_to_torso * p;
            points.push(Vec3::new(t.x as f32, t.y as f32, t.z as f32));
            pixels.push(k as u32);
        }
        if points.is_empty() {
            return Ok(None);
        }
        Ok(Some(ObjectCloud {
            points,
            pixels,
            width: pair.width as u32,
            height: pair.height as u32,
            table: Plane {
                normal: Vec3::Z,
                offset: -(world.table_top_z as f32),
            },
        }))
    }
}

/// A labelled grasp point of a rendered scene, torso frame.
#[derive(Debug, Clone, PartialEq)]
pub struct GraspLabel {
    /// The point as C^G has it (torso frame): what the image processing would hand over.
    pub point: Vec3,
    /// Name of the grasp region containing it.
    pub region: String,
    /// The region's annotated hand rotations at the point, `torso <- hand`.
    pub annotated: Vec<Quat>,
}

/// The annotated orientations at up to `count` labelled grasp pixels of a scene, evenly spaced
/// over them: the generator's orientation-database entries (`synth::dataset`), camera frame.
pub fn orientation_entries(
    world: &World,
    lib: &ObjectLibrary,
    scene: &Scene,
    pair: &RenderedPair,
    count: usize,
) -> anyhow::Result<Vec<OrientationEntry>> {
    let obj = world.scene_object(lib, scene)?;
    let camera = world.camera_for(scene.direction);
    let g = &pair.gt;
    let Some(cam_obj) = pair.object_to_camera else {
        return Ok(Vec::new());
    };
    let labelled: Vec<usize> = (0..g.width * g.height)
        .filter(|&k| g.grasp[k] > 0 && g.depth[k].is_finite())
        .collect();
    let take = count.min(labelled.len());
    let mut out = Vec::with_capacity(take);
    for s in 0..take {
        let k = labelled[s * labelled.len() / take];
        if let Some(e) = orientation_entry(obj, scene, &camera.calibration, &cam_obj, g, k) {
            out.push(e);
        }
    }
    Ok(out)
}

/// The annotated orientations (camera frame) at left-image pixel `k` (row-major index) of a
/// rendering of `scene`: the grasp region the ground truth labels there, at the surface point
/// of the true depth. `None` when the pixel is not graspable (label 0, no depth, or a label
/// `obj` has no region for). `cam_obj` is `camera <- object`.
pub fn orientation_entry(
    obj: &synth::ObjectModel,
    scene: &Scene,
    calibration: &shared_types::StereoCalibration,
    cam_obj: &nalgebra::Isometry3<f64>,
    gt: &synth::GroundTruth,
    k: usize,
) -> Option<OrientationEntry> {
    let c = calibration;
    let w = gt.width;
    let label = *gt.grasp.get(k)?;
    let z = *gt.depth.get(k)? as f64;
    if label == 0 || !z.is_finite() {
        return None;
    }
    let (x, y) = ((k % w) as f64, (k / w) as f64);
    let pc = [(x - c.cx_left) / c.fx * z, (y - c.cy) / c.fy * z, z];
    let po = cam_obj.inverse() * Point3::from(pc);
    let region = obj.grasps.get((label - 1) as usize)?;
    let orientations = region
        .orientations
        .iter()
        .map(|o| {
            let r =
                cam_obj.rotation.to_rotation_matrix() * region.hand_rotation(o, po.coords.into());
            let m = r.matrix();
            OrientationLabel {
                approach: (r * Vector3::z()).into(),
                rotation: std::array::from_fn(|j| m[(j / 3, j % 3)]),
                roll: o.roll,
            }
        })
        .collect();
    Some(OrientationEntry {
        scene: scene.index,
        object: scene.object.clone(),
        class: scene.class.clone(),
        region: region.name.clone(),
        pixel: [(k % w) as u32, (k / w) as u32],
        point_camera: pc,
        point_object: po.coords.into(),
        normal_camera: gt.normal.get(k).copied().unwrap_or_default(),
        orientations,
    })
}

/// An entry's annotated hand rotations in the torso frame (`torso <- hand`), given the
/// camera's rotation `torso <- camera`.
pub fn annotated_in_torso(
    entry: &OrientationEntry,
    torso_cam: &nalgebra::UnitQuaternion<f64>,
) -> Vec<Quat> {
    entry
        .orientations
        .iter()
        .map(|o| {
            let m = nalgebra::Matrix3::from_row_slice(&o.rotation);
            let r = torso_cam.to_rotation_matrix() * nalgebra::Rotation3::from_matrix_unchecked(m);
            let q = nalgebra::UnitQuaternion::from_rotation_matrix(&r);
            Quat::from_xyzw(q.i as f32, q.j as f32, q.k as f32, q.w as f32).normalize()
        })
        .collect()
}

/// The grasp labels of a scene in the torso frame, each at the C^G point of its pixel (pixels
/// C^G lacks are skipped).
pub fn grasp_labels(
    entries: &[OrientationEntry],
    pair: &RenderedPair,
    cloud: &ObjectCloud,
) -> Vec<GraspLabel> {
    let torso_cam = pair.camera_to_torso.rotation;
    let w = pair.width as u32;
    let sorted = cloud.pixels.is_sorted();
    entries
        .iter()
        .filter_map(|e| {
            let pixel = e.pixel[1] * w + e.pixel[0];
            let at = if sorted {
                cloud.pixels.binary_search(&pixel).ok()
            } else {
                cloud.pixels.iter().position(|&p| p == pixel)
            }?;
            Some(GraspLabel {
                point: cloud.points[at],
                region: e.region.clone(),
                annotated: annotated_in_torso(e, &torso_cam),
            })
        })
        .collect()
}

/// Generator scenes and how to render them.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneSet {
    /// Scene-sampling seed.
    pub seed: u64,
    /// Number of scenes; scene i uses direction right-to-left for even i, left-to-right for odd.
    pub scenes: u32,
    /// Labelled grasp points per scene.
    pub points_per_scene: usize,
}

/// What one scene gave.
#[derive(Debug, Clone)]
pub struct SceneItem<T> {
    /// The scene.
    pub scene: Scene,
    /// What the per-scene function returned.
    pub value: T,
}

/// Varied lighting and sensor noise for a scene, from its seed.
pub fn render_options(world: &World, scene: &Scene) -> RenderOptions {
    let camera = world.camera_for(scene.direction);
    let mut ro = RenderOptions::for_camera(&camera);
    let mut s = scene.seed ^ 0x11_6417;
    ro.light_dir = [
        -0.6 + 1.2 * uniform(&mut s),
        -0.6 + 1.2 * uniform(&mut s),
        0.6 + 0.6 * uniform(&mut s),
    ];
    ro.ambient = (0.25 + 0.2 * uniform(&mut s)) as f32;
    ro.diffuse = (0.55 + 0.2 * uniform(&mut s)) as f32;
    ro.noise_sigma = (0.5 + 2.5 * uniform(&mut s)) as f32;
    ro.noise_seed = scene.seed;
    ro
}

/// What [`map_scenes`] does with each scene: its C^G and grasp labels to a value.
pub type SceneFn<'a, T> =
    dyn Fn(&Scene, &ObjectCloud, Vec<GraspLabel>) -> anyhow::Result<T> + Sync + 'a;

/// Renders the scenes of `set` in parallel, builds C^G with `source` and the grasp labels, and
/// maps each scene with `f` (scenes without a cloud are skipped). Deterministic: results in
/// scene order.
pub fn map_scenes<T: Send>(
    world: &World,
    lib: &ObjectLibrary,
    set: &SceneSet,
    source: &dyn CloudSource,
    progress: &(dyn Fn() + Sync),
    f: &SceneFn<'_, T>,
) -> anyhow::Result<Vec<SceneItem<T>>> {
    let out: Vec<anyhow::Result<Option<SceneItem<T>>>> = (0..set.scenes)
        .into_par_iter()
        .map_init(Renderer::new, |renderer, i| {
            let direction = if i % 2 == 0 {
                Direction::RightToLeft
            } else {
                Direction::LeftToRight
            };
            let params = synth::SceneParams {
                direction,
                ..synth::SceneParams::default()
            };
            let scene = world
                .sample_scene(lib, &params, set.seed, i)
                .with_context(|| format!("sampling scene {i} of seed {}", set.seed))?;
            let pair = world.render(renderer, lib, &scene, &render_options(world, &scene))?;
            let r = match source.object_cloud(world, &scene, &pair)? {
                Some(cloud) => {
                    let entries =
                        orientation_entries(world, lib, &scene, &pair, set.points_per_scene)?;
                    let labels = grasp_labels(&entries, &pair, &cloud);
                    let value = f(&scene, &cloud, labels)
                        .with_context(|| format!("scene {i} ({})", scene.object))?;
                    Some(SceneItem { scene, value })
                }
                None => None,
            };
            progress();
            Ok(r)
        })
        .collect();
    let mut items = Vec::with_capacity(out.len());
    for r in out {
        if let Some(item) = r? {
            items.push(item);
        }
    }
    Ok(items)
}

/// What a training scene contributes.
#[derive(Debug, Clone)]
struct TrainItem {
    descriptor: Vec<f64>,
    samples: Vec<GraspSample>,
}

fn round4(v: f32) -> f32 {
    (v * 1e4).round() / 1e4
}

/// Trains a synthesis on the scenes of `set` (classes: the library's).
pub fn fit(
    world: &World,
    lib: &ObjectLibrary,
    set: &SceneSet,
    source: &dyn CloudSource,
    svm: SvmParams,
    params: SynthesisParams,
    progress: &(dyn Fn() + Sync),
) -> anyhow::Result<GraspSynthesis> {
    let viewpoint = viewpoint(world);
    let items = map_scenes(
        world,
        lib,
        set,
        source,
        progress,
        &|_scene, cloud, labels| {
            let prepared = PreparedCloud::new(cloud, params.max_points)?;
            let frame = estimate_frame(&prepared, viewpoint);
            let d = describe(&prepared, &frame, viewpoint);
            let to_object = frame.quat().conjugate();
            let samples = labels
                .iter()
                .map(|l| GraspSample {
                    point: frame.to_object(l.point).to_array().map(round4),
                    rotations: l
                        .annotated
                        .iter()
                        .map(|q| (to_object * *q).normalize().to_array().map(round4))
                        .collect(),
                })
                .collect();
            Ok(TrainItem {
                descriptor: d.to_f64().to_vec(),
                samples,
            })
        },
    )?;
    let classes = lib.classes.clone();
    let mut per_class: Vec<Vec<GraspSample>> = vec![Vec::new(); classes.len()];
    let mut x = Vec::new();
    let mut y = Vec::new();
    for it in items {
        let k = lib.class_index(&it.scene.class);
        x.push(it.value.descriptor);
        y.push(k);
        per_class[k].extend(it.value.samples);
    }
    if x.is_empty() {
        bail!("no training scene gave an object cloud");
    }
    let classifier = OneVsOneSvm::fit(&x, &y, classes, svm)?;
    let databases = per_class
        .into_iter()
        .map(GraspDatabase::new)
        .collect::<Result<Vec<_>, _>>()?;
    let metadata = ModelMetadata {
        data_seed: set.seed,
        train_scenes: x.len(),
        train_grasp_points: databases.iter().map(GraspDatabase::len).sum(),
        descriptor_fields: DESCRIPTOR_FIELDS.iter().map(|s| s.to_string()).collect(),
        ..ModelMetadata::default()
    };
    Ok(GraspSynthesis::new(
        classifier, databases, viewpoint, params, metadata,
    )?)
}

/// The camera position the frame-sign rule refers to: the middle of the two directions'
/// cameras (they mirror each other across the torso's x–z plane).
pub fn viewpoint(world: &World) -> Vec3 {
    let a = world
        .camera_for(Direction::RightToLeft)
        .camera_to_torso
        .translation
        .vector;
    let b = world
        .camera_for(Direction::LeftToRight)
        .camera_to_torso
        .translation
        .vector;
    let m = 0.5 * (a + b);
    Vec3::new(m.x as f32, m.y as f32, m.z as f32)
}

/// The outcome on one held-out scene.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneOutcome {
    /// True class name (the object file's).
    pub class: String,
    /// Predicted class name.
    pub predicted: String,
    /// Direction of the scene.
    pub direction: Direction,
    /// Hand-orientation errors at its grasp points (deg), predicted class's database.
    pub errors_deg: Vec<f32>,
}

/// Figures over held-out scenes.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Evaluation {
    /// Every scene.
    pub scenes: Vec<SceneOutcome>,
}

/// Median of `v` (NaN when empty).
pub fn median(v: &mut [f32]) -> f32 {
    if v.is_empty() {
        return f32::NAN;
    }
    v.sort_by(f32::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

impl Evaluation {
    /// Scenes passing `keep`.
    fn select(&self, keep: impl Fn(&SceneOutcome) -> bool) -> Vec<&SceneOutcome> {
        self.scenes.iter().filter(|s| keep(s)).collect()
    }

    /// Fraction classified as their class (among `keep`).
    pub fn accuracy_of(&self, keep: impl Fn(&SceneOutcome) -> bool) -> f64 {
        let s = self.select(keep);
        if s.is_empty() {
            return f64::NAN;
        }
        s.iter().filter(|o| o.class == o.predicted).count() as f64 / s.len() as f64
    }

    /// Median orientation error (deg) over the grasp points of `keep`.
    pub fn median_error_of(&self, keep: impl Fn(&SceneOutcome) -> bool) -> f32 {
        let mut e: Vec<f32> = self
            .select(keep)
            .iter()
            .flat_map(|o| o.errors_deg.iter().copied())
            .collect();
        median(&mut e)
    }

    /// Class accuracy over all scenes.
    pub fn accuracy(&self) -> f64 {
        self.accuracy_of(|_| true)
    }

    /// Median orientation error over all grasp points (deg).
    pub fn median_error_deg(&self) -> f32 {
        self.median_error_of(|_| true)
    }

    /// Grasp points evaluated.
    pub fn grasp_points(&self) -> usize {
        self.scenes.iter().map(|s| s.errors_deg.len()).sum()
    }

    /// Per-class figures, in the order of `classes`.
    pub fn per_class(&self, classes: &[String]) -> Vec<ClassReport> {
        classes
            .iter()
            .map(|c| ClassReport {
                class: c.clone(),
                test_scenes: self.select(|o| &o.class == c).len(),
                accuracy: self.accuracy_of(|o| &o.class == c),
                median_orientation_error_deg: self.median_error_of(|o| &o.class == c) as f64,
            })
            .collect()
    }
}

/// Runs `model` on the scenes of `set` (objects of `lib`, classes matched by name; a class the
/// model lacks counts as misclassified) and measures class and orientation errors.
pub fn evaluate(
    model: &GraspSynthesis,
    world: &World,
    lib: &ObjectLibrary,
    set: &SceneSet,
    source: &dyn CloudSource,
    progress: &(dyn Fn() + Sync),
) -> anyhow::Result<Evaluation> {
    let items = map_scenes(
        world,
        lib,
        set,
        source,
        progress,
        &|scene, cloud, labels| {
            let a = model.analyse(cloud)?;
            let mut errors = Vec::with_capacity(labels.len());
            for l in &labels {
                let o = model.orient(&a, l.point, Hand::Right)?;
                if let Some(e) = orientation_error(o.rotation, &l.annotated, HandSymmetry::None) {
                    errors.push(e.to_degrees());
                }
            }
            Ok(SceneOutcome {
                class: scene.class.clone(),
                predicted: a.class_name.clone(),
                direction: scene.direction,
                errors_deg: errors,
            })
        },
    )?;
    Ok(Evaluation {
        scenes: items.into_iter().map(|i| i.value).collect(),
    })
}

/// Options of `regrasp train grasps`.
#[derive(Debug, Clone, PartialEq)]
pub struct TrainGraspsOptions {
    /// Training scenes.
    pub scenes: u32,
    /// Held-out scenes.
    pub test_scenes: u32,
    /// Seed of the training scenes.
    pub seed: u64,
    /// Seed of the held-out scenes (default: a function of `seed`, never equal to it).
    pub test_seed: Option<u64>,
    /// Labelled grasp points per training scene.
    pub points_per_scene: usize,
    /// Labelled grasp points per held-out scene.
    pub test_points_per_scene: usize,
    /// Render at this fraction of the camera's resolution.
    pub scale: f64,
    /// Object files or folders (the trained objects).
    pub objects: Vec<PathBuf>,
    /// Root of mesh paths (YCB).
    pub data_root: PathBuf,
    /// Also evaluate on these objects (never trained on), if their files load.
    pub unseen_objects: Vec<PathBuf>,
    /// Held-out scenes of the unseen objects.
    pub unseen_scenes: u32,
    /// Output model file.
    pub output: PathBuf,
    /// Worker threads (0: one per core).
    pub threads: usize,
    /// SVM hyper-parameters.
    pub svm: SvmParams,
    /// Where C^G comes from.
    pub clouds: CloudChoice,
    /// No progress bars.
    pub quiet: bool,
}

impl Default for TrainGraspsOptions {
    fn default() -> Self {
        TrainGraspsOptions {
            scenes: 400,
            test_scenes: 120,
            seed: 1,
            test_seed: None,
            points_per_scene: 24,
            test_points_per_scene: 8,
            scale: 1.0,
            objects: vec![synth::config_dir().join("objects")],
            data_root: synth::shared_data_root(),
            unseen_objects: vec![synth::config_dir().join("objects/ycb")],
            unseen_scenes: 40,
            output: PathBuf::from(DEFAULT_GRASPS_PATH),
            threads: 0,
            svm: SvmParams::default(),
            clouds: CloudChoice::default(),
            quiet: false,
        }
    }
}

impl TrainGraspsOptions {
    /// The held-out seed.
    pub fn test_seed(&self) -> u64 {
        self.test_seed
            .unwrap_or_else(|| self.seed.wrapping_mul(0x9E37_79B9).wrapping_add(0x7E57))
    }
}

/// World and library of a run: the built-in robot and camera (equal to config/), scaled.
pub fn load_world(
    objects: &[PathBuf],
    data_root: &Path,
    scale: f64,
) -> anyhow::Result<(World, ObjectLibrary)> {
    let args = synth::cli::SceneArgs {
        objects: objects.to_vec(),
        data_root: data_root.to_path_buf(),
        camera: None,
        robot: None,
        scenes: 0,
        seed: 0,
        direction: Direction::RightToLeft,
        clutter: 0,
        placement: None,
        noise: None,
        blur: None,
        scale,
        quiet: true,
    };
    let (world, lib, _) = synth::cli::load(&args)?;
    Ok((world, lib))
}

/// What a training run measured.
#[derive(Debug, Clone)]
pub struct TrainGraspsReport {
    /// The trained model (as written).
    pub model: GraspSynthesis,
    /// Held-out figures of the trained objects.
    pub test: Evaluation,
    /// Figures on the unseen objects, if they loaded.
    pub unseen: Option<Evaluation>,
}

/// `regrasp train grasps`: trains, evaluates, writes the model and prints a summary.
pub fn run_train(opts: &TrainGraspsOptions) -> anyhow::Result<TrainGraspsReport> {
    if opts.seed == opts.test_seed() {
        bail!("--test-seed must differ from --seed ({})", opts.seed);
    }
    if opts.scenes == 0 || opts.test_scenes == 0 {
        bail!("--scenes and --test-scenes must be > 0");
    }
    let pool = crate::support::thread_pool(opts.threads)?;
    let start = Instant::now();
    let (world, lib) = load_world(&opts.objects, &opts.data_root, opts.scale)?;
    let (stereo, truth) = (StereoCloud::default(), GroundTruthCloud::default());
    let source: &dyn CloudSource = match opts.clouds {
        CloudChoice::Stereo => &stereo,
        CloudChoice::GroundTruth => &truth,
    };
    let train = SceneSet {
        seed: opts.seed,
        scenes: opts.scenes,
        points_per_scene: opts.points_per_scene,
    };
    let test = SceneSet {
        seed: opts.test_seed(),
        scenes: opts.test_scenes,
        points_per_scene: opts.test_points_per_scene,
    };
    let bar = |n: u32, what: &str| {
        if opts.quiet {
            indicatif::ProgressBar::hidden()
        } else {
            crate::support::progress_bar(n as u64, what)
        }
    };
    let pb = bar(opts.scenes, "training scenes");
    let mut model = pool.install(|| {
        fit(
            &world,
            &lib,
            &train,
            source,
            opts.svm,
            SynthesisParams::default(),
            &|| pb.inc(1),
        )
    })?;
    pb.finish_and_clear();
    let pb = bar(opts.test_scenes, "held-out scenes");
    let eval = pool.install(|| evaluate(&model, &world, &lib, &test, source, &|| pb.inc(1)))?;
    pb.finish_and_clear();

    let unseen = match load_world(&opts.unseen_objects, &opts.data_root, opts.scale) {
        Ok((w, l)) if opts.unseen_scenes > 0 => {
            let set = SceneSet {
                seed: opts.test_seed(),
                scenes: opts.unseen_scenes,
                points_per_scene: opts.test_points_per_scene,
            };
            let pb = bar(opts.unseen_scenes, "unseen objects");
            let e = pool.install(|| evaluate(&model, &w, &l, &set, source, &|| pb.inc(1)))?;
            pb.finish_and_clear();
            Some(e)
        }
        Ok(_) => None,
        Err(e) => {
            eprintln!("unseen objects skipped: {e:#}");
            None
        }
    };

    let m = &mut model.metadata;
    m.test_seed = opts.test_seed();
    m.test_scenes = eval.scenes.len();
    m.test_grasp_points = eval.grasp_points();
    m.class_accuracy = eval.accuracy();
    m.median_orientation_error_deg = eval.median_error_deg() as f64;
    m.per_class = eval.per_class(&lib.classes);
    let clouds = match opts.clouds {
        CloudChoice::Stereo => {
            "C^G from the stereo stage and the perception stage's isolation".to_string()
        }
        CloudChoice::GroundTruth => format!(
            "C^G from ground-truth depth + object mask with depth noise sigma(z) = {} m + {} m/m^2 z^2",
            DepthNoise::default().sigma0_m,
            DepthNoise::default().sigma_per_m2
        ),
    };
    m.notes = format!(
        "{clouds}; render scale {}; {} grasp points per training scene, {} per held-out scene; scenes alternate right-to-left / left-to-right{}",
        opts.scale,
        opts.points_per_scene,
        opts.test_points_per_scene,
        unseen.as_ref().map_or(String::new(), |u| format!(
            "; unseen objects ({} scenes): median orientation error {:.1} deg, mapped to their named class {:.0}%",
            u.scenes.len(),
            u.median_error_deg(),
            100.0 * u.accuracy()
        ))
    );
    model.save(&opts.output)?;

    println!(
        "grasp synthesis: {} training scenes ({} grasp points, seed {}), {} held-out scenes (seed {}), {:.1} s",
        model.metadata.train_scenes,
        model.metadata.train_grasp_points,
        opts.seed,
        eval.scenes.len(),
        opts.test_seed(),
        start.elapsed().as_secs_f64()
    );
    println!(
        "  class accuracy {:.1}%, median hand-orientation error {:.1} deg over {} grasp points",
        100.0 * eval.accuracy(),
        eval.median_error_deg(),
        eval.grasp_points()
    );
    for d in [Direction::RightToLeft, Direction::LeftToRight] {
        println!(
            "  {d}: accuracy {:.1}%, median error {:.1} deg",
            100.0 * eval.accuracy_of(|o| o.direction == d),
            eval.median_error_of(|o| o.direction == d)
        );
    }
    for r in &model.metadata.per_class {
        println!(
            "  {:<14} {:>3} scenes  accuracy {:5.1}%  median error {:5.1} deg",
            r.class,
            r.test_scenes,
            100.0 * r.accuracy,
            r.median_orientation_error_deg
        );
    }
    if let Some(u) = &unseen {
        println!(
            "  unseen objects: {} scenes, {:.0}% mapped to their named class, median error {:.1} deg",
            u.scenes.len(),
            100.0 * u.accuracy(),
            u.median_error_deg()
        );
    }
    println!("wrote {}", opts.output.display());
    Ok(TrainGraspsReport {
        model,
        test: eval,
        unseen,
    })
}
