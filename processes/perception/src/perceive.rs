//! The whole of perception for one frame, as one call: isolation (denoising), the object's
//! frame and class (orientation, classification), pixel selection with the class's grasp-point
//! θ, then the hand rotations (nearest neighbour), each timed on the monotonic clock so the
//! stage can stamp the paper's components.

use crate::classifier::{FoldedModel, GraspPointModel, ModelError};
use crate::crop::Channels;
use crate::isolate::{
    IsolationFailure, IsolationParams, IsolationScratch, IsolationStats, isolate,
};
use crate::object::ObjectCloud;
use crate::pair::Candidate;
use crate::pixels::{
    PixelFailure, PixelInput, PixelParams, PixelScratch, PixelSelection, select_pixels,
};
use crate::synthesis::{
    GraspOrientation, GraspSynthesis, Hand, SynthesisError, cloud::PreparedCloud, descriptor,
    orientation,
};
use glam::Vec3;
use serde::Deserialize;
use shared_types::clock::monotonic_ns;
use shared_types::{Component, Direction, PerceptionStatus};
use std::path::{Path, PathBuf};

/// Which arm gives the object.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum DirectionChoice {
    /// The arm whose base is nearer the object picks it up and gives it (the scene generator's
    /// rule: an object within one arm's reach).
    #[default]
    Auto,
    /// Always right to left (the paper's case).
    RightToLeft,
    /// Always left to right.
    LeftToRight,
}

/// `[process.settings]` of the perception process; every key is optional.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PerceptionSettings {
    /// The grasp-point classifier (`regrasp train grasp-points`).
    pub grasp_point_model: PathBuf,
    /// The grasp-synthesis model (`regrasp train grasps`).
    pub grasp_model: PathBuf,
    /// Table removal and object isolation.
    pub isolation: IsolationParams,
    /// Crop, Canny, thresholds of the good points.
    pub pixels: PixelParams,
    /// The left arm's base (shoulder) in the torso frame (m): the point farther from it goes to
    /// the right hand. Default: `config/robot.toml`'s left mount.
    pub left_arm_base: [f32; 3],
    /// The right arm's base (for `direction = "auto"`).
    pub right_arm_base: [f32; 3],
    /// Who gives.
    pub direction: DirectionChoice,
}

impl Default for PerceptionSettings {
    fn default() -> Self {
        PerceptionSettings {
            grasp_point_model: PathBuf::from("models/grasp_points.json"),
            grasp_model: PathBuf::from("models/grasps.json"),
            isolation: IsolationParams::default(),
            pixels: PixelParams::default(),
            left_arm_base: [0.351, 0.216, 0.913],
            right_arm_base: [0.351, -0.191, 0.913],
            direction: DirectionChoice::Auto,
        }
    }
}

impl PerceptionSettings {
    /// Relative model paths taken relative to `base` (the pipeline config's folder).
    pub fn resolve_paths(mut self, base: &Path) -> Self {
        for p in [&mut self.grasp_point_model, &mut self.grasp_model] {
            if p.is_relative() {
                *p = base.join(&*p);
            }
        }
        self
    }
}

/// A model that cannot be loaded (start-up).
#[derive(Debug, thiserror::Error)]
pub enum LoadError {
    /// The grasp-point classifier.
    #[error(transparent)]
    GraspPoints(#[from] ModelError),
    /// The grasp-synthesis model.
    #[error(transparent)]
    Grasps(#[from] SynthesisError),
}

/// The two learned models.
#[derive(Debug)]
pub struct Models {
    /// The grasp-point classifier as trained.
    pub grasp_points: GraspPointModel,
    folded: FoldedModel,
    /// The class's own θ, by the grasp model's class index (`None`: the shared one).
    class_folded: Vec<Option<FoldedModel>>,
    /// Classification, object frame, grasp databases.
    pub grasps: GraspSynthesis,
}

impl Models {
    /// Loads and checks both files.
    pub fn load(grasp_points: &Path, grasps: &Path) -> Result<Self, LoadError> {
        let gp = GraspPointModel::load(grasp_points)?;
        let synthesis = GraspSynthesis::load(grasps)?;
        Models::new(gp, synthesis).map_err(|message| {
            LoadError::GraspPoints(ModelError::Invalid {
                path: grasp_points.into(),
                message: format!("{message} (grasp model {})", grasps.display()),
            })
        })
    }

    /// From models in memory; an error when the grasp-point model has θ for a class the grasp
    /// model does not know (the two files were trained on different objects).
    pub fn new(grasp_points: GraspPointModel, grasps: GraspSynthesis) -> Result<Self, String> {
        let classes = grasps.classes();
        if let Some(c) = grasp_points
            .classes
            .iter()
            .find(|c| !classes.contains(&c.class))
        {
            return Err(format!(
                "has θ for class `{}`, which the grasp model does not know (it has {}); train both on the same objects",
                c.class,
                classes.join(", ")
            ));
        }
        let class_folded = classes
            .iter()
            .map(|c| grasp_points.folded_class(c))
            .collect();
        Ok(Models {
            folded: grasp_points.folded(),
            class_folded,
            grasp_points,
            grasps,
        })
    }

    /// The grasp-point θ the pixels of an object of grasp-model class `class` are scored with:
    /// its own when the model file has one, else the shared one.
    pub fn folded_for(&self, class: usize) -> &FoldedModel {
        match self.class_folded.get(class) {
            Some(Some(f)) => f,
            _ => &self.folded,
        }
    }
}

/// One frame as perception reads it.
#[derive(Debug, Clone, Copy)]
pub struct FrameInput<'a> {
    /// The left image.
    pub image: &'a [u8],
    /// Its layout.
    pub channels: Channels,
    /// Pixels per row.
    pub width: usize,
    /// Rows.
    pub height: usize,
    /// The organised cloud in the torso frame (NaN = no depth).
    pub cloud: &'a [Vec3],
    /// The camera's position in the torso frame.
    pub viewpoint: Vec3,
    /// Ground-truth grasp labels in place of the classifier (see `PixelInput::oracle`); `None`
    /// outside evaluation.
    pub oracle: Option<&'a [u8]>,
}

/// (start, end) monotonic ns of each component that ran.
pub type Timings = Vec<(Component, u64, u64)>;

/// Both hands' grasps.
#[derive(Debug, Clone, PartialEq)]
pub struct Grasps {
    /// Right-hand point (torso), pixel and probability.
    pub right: crate::pair::Candidate,
    /// Left-hand point.
    pub left: crate::pair::Candidate,
    /// Pair score.
    pub score: f32,
    /// `R_Rini`.
    pub right_rotation: GraspOrientation,
    /// `R_Lini`.
    pub left_rotation: GraspOrientation,
    /// Who gives.
    pub direction: Direction,
}

/// The outcome of one frame (`Default`: status `Ok`, nothing found yet).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Perception {
    /// Why there are no grasps (`Ok` when there are).
    pub status: PerceptionStatus,
    /// The reason in words, when not `Ok`.
    pub reason: Option<String>,
    /// Isolation figures, when a table was found and an object isolated.
    pub isolation: Option<IsolationStats>,
    /// Pixel selection, when an object was isolated.
    pub selection: Option<PixelSelection>,
    /// The object's class index and name, votes.
    pub class: Option<(usize, String, Vec<u32>)>,
    /// The object's box (centre, axes, half extents), torso frame.
    pub object_box: Option<orientation::ObjectBox>,
    /// The grasps, when `status` is `Ok`.
    pub grasps: Option<Grasps>,
    /// Further pairs with their orientations, by falling score, for the planner to fall back
    /// on (see `PixelParams::alternative_pairs`); those whose orientation failed are left out.
    pub alternatives: Vec<Grasps>,
    /// Component times.
    pub timings: Timings,
}

/// Perception with its buffers; one per process.
#[derive(Debug)]
pub struct Perceiver {
    settings: PerceptionSettings,
    models: Models,
    iso: IsolationScratch,
    pix: PixelScratch,
    object: ObjectCloud,
}

impl Perceiver {
    /// A perceiver for the models.
    pub fn new(settings: PerceptionSettings, models: Models) -> Self {
        Perceiver {
            settings,
            models,
            iso: IsolationScratch::default(),
            pix: PixelScratch::default(),
            object: ObjectCloud::default(),
        }
    }

    /// The models.
    pub fn models(&self) -> &Models {
        &self.models
    }

    /// The settings it runs with.
    pub fn settings(&self) -> &PerceptionSettings {
        &self.settings
    }

    /// C^G of the last frame (empty when isolation failed).
    pub fn object(&self) -> &ObjectCloud {
        &self.object
    }

    /// The pixel-selection buffers of the last frame (crop, edges, R, probabilities).
    pub fn pixel_scratch(&self) -> &PixelScratch {
        &self.pix
    }

    /// Runs perception on one frame.
    pub fn perceive(&mut self, f: FrameInput<'_>) -> Perception {
        let mut out = Perception {
            timings: Vec::with_capacity(5),
            ..Perception::default()
        };
        let fail = |out: &mut Perception, status, reason: String| {
            out.status = status;
            out.reason = Some(reason);
        };
        let n = f.width * f.height;
        if f.cloud.len() != n || f.image.len() != n * f.channels.bytes() {
            fail(
                &mut out,
                PerceptionStatus::BadInput,
                format!(
                    "frame {}x{} with {} image bytes and {} cloud points",
                    f.width,
                    f.height,
                    f.image.len(),
                    f.cloud.len()
                ),
            );
            return out;
        }
        self.object.points.clear();
        self.object.pixels.clear();

        let t0 = monotonic_ns();
        let iso = isolate(
            f.cloud,
            f.width,
            f.height,
            f.viewpoint,
            &self.settings.isolation,
            &mut self.iso,
        );
        out.timings.push((Component::Denoising, t0, monotonic_ns()));
        let iso = match iso {
            Ok(iso) => iso,
            Err(e) => {
                let status = match e {
                    IsolationFailure::NoPoints { .. } => PerceptionStatus::NoPoints,
                    IsolationFailure::NoTable { .. } => PerceptionStatus::NoTable,
                    IsolationFailure::NoObject { .. } => PerceptionStatus::NoObject,
                };
                fail(&mut out, status, e.to_string());
                return out;
            }
        };
        out.isolation = Some(iso.stats);
        self.object = iso.object;

        // Grasp synthesis's first part runs before pixel selection: the object's class picks
        // the grasp-point θ its pixels are scored with. Class and box come from C^G alone, so
        // a frame without a pair still reports them. Each paper component keeps its stamp.
        let g = &self.models.grasps;
        let t1 = monotonic_ns();
        let prepared = match PreparedCloud::new(&self.object, g.params.max_points) {
            Ok(p) => p,
            Err(e) => {
                fail(&mut out, PerceptionStatus::NoOrientation, e.to_string());
                return out;
            }
        };
        let frame = orientation::estimate_frame(&prepared, g.viewpoint);
        let object_box = orientation::object_box(&prepared, &frame);
        let t2 = monotonic_ns();
        out.timings.push((Component::Orientation, t1, t2));
        let d = descriptor::describe(&prepared, &frame, g.viewpoint);
        let classification = match g.classifier.classify(&d.to_f64()) {
            Ok(c) => c,
            Err(e) => {
                fail(&mut out, PerceptionStatus::NoOrientation, e.to_string());
                return out;
            }
        };
        let t3 = monotonic_ns();
        out.timings.push((Component::Classification, t2, t3));
        let class = classification.class;
        out.class = Some((
            class,
            g.classes()[class].clone(),
            classification.votes.clone(),
        ));
        out.object_box = Some(object_box);

        let left_base = Vec3::from_array(self.settings.left_arm_base);
        let mut sel = select_pixels(
            PixelInput {
                image: f.image,
                channels: f.channels,
                cloud: f.cloud,
                object: &self.object,
                left_base,
                oracle: f.oracle,
            },
            &self.models.grasp_points.features,
            self.models.folded_for(class),
            &self.settings.pixels,
            &mut self.pix,
        );
        let t4 = monotonic_ns();
        out.timings.push((Component::PixelSelection, t3, t4));
        let pair = sel.pair;
        let alternatives = std::mem::take(&mut sel.alternatives);
        out.selection = Some(sel);

        let (right, left, score) = match pair {
            Ok(p) => p,
            Err(e) => {
                let status = match e {
                    PixelFailure::EmptyObject => PerceptionStatus::NoObject,
                    PixelFailure::NoEdges { .. } => PerceptionStatus::NoEdges,
                    PixelFailure::TooFewGoodPoints { .. } => PerceptionStatus::NoGoodPoints,
                };
                fail(&mut out, status, e.to_string());
                return out;
            }
        };
        let t5 = monotonic_ns();
        let analysis = crate::synthesis::Analysis {
            class_name: g.classes()[class].clone(),
            classification,
            descriptor: d,
            object_box,
            frame,
            cloud: prepared,
        };
        let direction = match self.settings.direction {
            DirectionChoice::RightToLeft => Direction::RightToLeft,
            DirectionChoice::LeftToRight => Direction::LeftToRight,
            DirectionChoice::Auto => {
                let c = object_box.center;
                let right_base = Vec3::from_array(self.settings.right_arm_base);
                if c.distance_squared(right_base) <= c.distance_squared(left_base) {
                    Direction::RightToLeft
                } else {
                    Direction::LeftToRight
                }
            }
        };
        // R_Rini and R_Lini of a pair from the class's database
        let orient = |(right, left, score): (Candidate, Candidate, f32)| {
            Ok::<_, SynthesisError>(Grasps {
                right,
                left,
                score,
                right_rotation: g.orient(&analysis, right.point, Hand::Right)?,
                left_rotation: g.orient(&analysis, left.point, Hand::Left)?,
                direction,
            })
        };
        let best = orient((right, left, score));
        // an alternative without orientations is left out
        let alternatives: Vec<Grasps> = alternatives
            .into_iter()
            .filter_map(|p| orient(p).ok())
            .collect();
        out.timings
            .push((Component::NearestNeighbour, t5, monotonic_ns()));
        match best {
            Ok(b) => out.grasps = Some(b),
            Err(e) => {
                fail(&mut out, PerceptionStatus::NoOrientation, e.to_string());
                return out;
            }
        }
        out.alternatives = alternatives;
        out
    }
}
