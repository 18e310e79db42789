//! Grasp synthesis (paper IV-B): from the object's cloud C^G and the two grasp points
//! `P_Rini`, `P_Lini` to the hand rotations `R_Rini`, `R_Lini` (torso frame).
//!
//! Three stages, each learned from training scenes (`regrasp train grasps`, model file
//! `config/models/grasps.json`):
//!
//! 1. **Classification** ([`classify`]): a one-against-one SVM on the object descriptor
//!    ([`descriptor`]) puts the object in one of the trained classes (an unknown object in the
//!    closest one).
//! 2. **Orientation** ([`orientation`]): the object frame from orthogonal distance regression
//!    of C^G with the table normal as the vertical, and the mask's image moments.
//! 3. **Nearest neighbour** ([`database`]): the class's training grasp points in that frame,
//!    each with the annotated hand rotations; the rotation of the nearest, chosen and
//!    corrected with the approach the local surface suggests.
//!
//! [`metric`] holds the orientation error training and evaluation use.
//!
//! Everything is a pure, deterministic function of the model and the input; C^G is
//! subsampled to at most [`SynthesisParams::max_points`] points (every k-th) to bound the time.

pub mod classify;
pub mod cloud;
pub mod database;
pub mod descriptor;
pub mod metric;
pub mod orientation;

use crate::object::ObjectCloud;
use classify::{Classification, ClassifierError, OneVsOneSvm};
use cloud::PreparedCloud;
use database::{GraspDatabase, QueryParams};
use descriptor::{DESCRIPTOR_FIELDS, DESCRIPTOR_LEN, Descriptor};
use glam::{Mat3, Quat, Vec3};
use orientation::{ObjectBox, ObjectFrame};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// `format` field of a model file.
pub const MODEL_FORMAT: &str = "regrasp-grasp-synthesis";
/// `version` field this build reads and writes.
pub const MODEL_VERSION: u32 = 1;
/// The model's place in the workspace.
pub const DEFAULT_MODEL_PATH: &str = "config/models/grasps.json";

/// Which hand a grasp point is for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Hand {
    /// The right hand (`P_Rini`).
    Right,
    /// The left hand (`P_Lini`).
    Left,
}

impl std::fmt::Display for Hand {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Hand::Right => "right",
            Hand::Left => "left",
        })
    }
}

/// What can go wrong in the synthesis or with its model file.
#[derive(Debug, thiserror::Error)]
pub enum SynthesisError {
    /// C^G has no points.
    #[error("the object cloud is empty")]
    EmptyCloud,
    /// C^G has too few points to estimate anything.
    #[error("the object cloud has {found} points, the synthesis needs at least {needed}")]
    TooFewPoints {
        /// Points in the cloud.
        found: usize,
        /// The minimum.
        needed: usize,
    },
    /// A point of C^G is NaN or infinite.
    #[error("point {index} of the object cloud is not finite: {value:?}")]
    NonFinitePoint {
        /// Its index.
        index: usize,
        /// Its value.
        value: [f32; 3],
    },
    /// The table plane is not usable.
    #[error(
        "the table plane is invalid (normal {normal:?}, offset {offset}): need a finite, non-zero normal"
    )]
    BadTable {
        /// The normal given.
        normal: [f32; 3],
        /// The offset given.
        offset: f32,
    },
    /// `pixels` and `points` disagree in length.
    #[error("the object cloud has {points} points but {pixels} pixel indices")]
    PixelCount {
        /// Points.
        points: usize,
        /// Pixels.
        pixels: usize,
    },
    /// A grasp point is NaN or infinite.
    #[error("the {hand} grasp point is not finite: {value:?}")]
    NonFiniteGraspPoint {
        /// Whose point.
        hand: Hand,
        /// Its value.
        value: [f32; 3],
    },
    /// The class's grasp database has no samples.
    #[error("the grasp database of class `{0}` is empty")]
    EmptyDatabase(String),
    /// The classifier refused the descriptor.
    #[error("classifying the object: {0}")]
    Classifier(#[from] ClassifierError),
    /// No model file at the path.
    #[error("grasp model {path}: file not found (train one with `regrasp train grasps`)")]
    ModelMissing {
        /// The path.
        path: PathBuf,
    },
    /// The model file could not be read or written.
    #[error("grasp model {path}: {source}")]
    ModelIo {
        /// The path.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The model file is not valid JSON of the expected shape.
    #[error("grasp model {path}: corrupt: {message}")]
    ModelCorrupt {
        /// The path.
        path: PathBuf,
        /// The parser's message (with line and column).
        message: String,
    },
    /// The file is JSON but not a grasp model.
    #[error(
        "grasp model {path}: not a grasp-synthesis model (format {found:?}, expected {MODEL_FORMAT:?})"
    )]
    ModelFormat {
        /// The path.
        path: PathBuf,
        /// The `format` field found, if any.
        found: Option<String>,
    },
    /// The file's version is not the one this build reads.
    #[error(
        "grasp model {path}: version {found} is not supported (this build reads version {expected}); retrain with `regrasp train grasps`"
    )]
    ModelVersion {
        /// The path.
        path: PathBuf,
        /// Version found.
        found: u32,
        /// Version expected.
        expected: u32,
    },
    /// The model's parts do not fit together.
    #[error("grasp model {path}: {what}")]
    ModelInvalid {
        /// The path (`<memory>` for a model being built).
        path: PathBuf,
        /// What is wrong.
        what: String,
    },
}

/// Tunables of a synthesis run.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SynthesisParams {
    /// C^G is subsampled (every k-th point) to at most this many points.
    pub max_points: usize,
    /// Radius of the best-fit plane around a grasp point (m).
    pub normal_radius_m: f32,
    /// Database query rule.
    pub query: QueryParams,
}

impl Default for SynthesisParams {
    fn default() -> Self {
        SynthesisParams {
            max_points: 2048,
            normal_radius_m: 0.03,
            query: QueryParams::default(),
        }
    }
}

/// Test figures of one class.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct ClassReport {
    /// Class name.
    pub class: String,
    /// Held-out scenes of the class.
    pub test_scenes: usize,
    /// Fraction of them classified correctly.
    pub accuracy: f64,
    /// Median hand-orientation error at their grasp points (deg).
    pub median_orientation_error_deg: f64,
}

/// How the model was trained and how it did on held-out scenes.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(default)]
pub struct ModelMetadata {
    /// Seed of the training scenes.
    pub data_seed: u64,
    /// Seed of the held-out scenes.
    pub test_seed: u64,
    /// Training scenes.
    pub train_scenes: usize,
    /// Held-out scenes.
    pub test_scenes: usize,
    /// Grasp points in the databases.
    pub train_grasp_points: usize,
    /// Grasp points evaluated on the held-out scenes.
    pub test_grasp_points: usize,
    /// Names of the descriptor's fields.
    pub descriptor_fields: Vec<String>,
    /// Fraction of held-out scenes classified correctly.
    pub class_accuracy: f64,
    /// Median hand-orientation error on the held-out grasp points (deg).
    pub median_orientation_error_deg: f64,
    /// Per class.
    pub per_class: Vec<ClassReport>,
    /// How C^G was obtained, noise, resolution, ...
    pub notes: String,
}

/// A hand rotation for one grasp point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GraspOrientation {
    /// `torso <- hand` (`R_Rini` or `R_Lini`).
    pub rotation: Quat,
    /// The hand's approach (its z axis), torso frame.
    pub approach: Vec3,
    /// Normal of the best-fit plane of C^G around the point (towards the camera), if enough
    /// points were near.
    pub surface_normal: Option<Vec3>,
    /// Distance from the point (object frame) to the database sample used (m).
    pub database_distance: f32,
    /// Whether the rotation was turned onto the surface's approach.
    pub corrected: bool,
    /// `n` ≥ 1: the annotation holds the hand turned about its approach by every multiple of
    /// 2π/n as well ([`database::DatabaseMatch::roll_symmetry`]).
    pub roll_symmetry: u32,
}

impl GraspOrientation {
    /// The rotation as a matrix (columns: hand x, y, z in the torso frame).
    pub fn matrix(&self) -> Mat3 {
        Mat3::from_quat(self.rotation)
    }
}

/// Classification and frame of one C^G, ready for grasp-point queries.
#[derive(Debug)]
pub struct Analysis {
    /// The classifier's outcome.
    pub classification: Classification,
    /// The winning class's name.
    pub class_name: String,
    /// The descriptor.
    pub descriptor: Descriptor,
    /// The estimated object frame.
    pub frame: ObjectFrame,
    /// The object's box in that frame.
    pub object_box: ObjectBox,
    /// The prepared cloud (subsample and index).
    pub cloud: PreparedCloud,
}

/// The synthesis of one frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Synthesis {
    /// Class index.
    pub class: usize,
    /// Class name.
    pub class_name: String,
    /// Votes per class.
    pub votes: Vec<u32>,
    /// The estimated object frame (`torso <- object`).
    pub frame: ObjectFrame,
    /// The object's box, for the wire message.
    pub object_box: ObjectBox,
    /// `R_Rini`.
    pub right: GraspOrientation,
    /// `R_Lini`.
    pub left: GraspOrientation,
}

/// The model file as stored.
#[derive(Serialize, Deserialize)]
struct ModelFile {
    format: String,
    version: u32,
    metadata: ModelMetadata,
    viewpoint: [f32; 3],
    params: SynthesisParams,
    classifier: OneVsOneSvm,
    databases: Vec<GraspDatabase>,
}

#[derive(Deserialize)]
struct ModelHeader {
    format: Option<String>,
    version: Option<u32>,
}

/// The trained grasp synthesis: classifier, one grasp database per class, the camera position
/// the training clouds were seen from, and the tunables.
#[derive(Debug, Clone, PartialEq)]
pub struct GraspSynthesis {
    /// The object classifier.
    pub classifier: OneVsOneSvm,
    /// Grasp database per class (same order as the classifier's classes).
    pub databases: Vec<GraspDatabase>,
    /// Camera position (torso frame) the frame-sign rule and normals refer to.
    pub viewpoint: Vec3,
    /// Tunables.
    pub params: SynthesisParams,
    /// Training record.
    pub metadata: ModelMetadata,
}

impl GraspSynthesis {
    /// A synthesis from its parts, checked for consistency.
    pub fn new(
        classifier: OneVsOneSvm,
        databases: Vec<GraspDatabase>,
        viewpoint: Vec3,
        params: SynthesisParams,
        metadata: ModelMetadata,
    ) -> Result<GraspSynthesis, SynthesisError> {
        let s = GraspSynthesis {
            classifier,
            databases,
            viewpoint,
            params,
            metadata,
        };
        s.check().map_err(|what| SynthesisError::ModelInvalid {
            path: PathBuf::from("<memory>"),
            what,
        })?;
        Ok(s)
    }

    fn check(&self) -> Result<(), String> {
        let n = self.classifier.classes.len();
        if n == 0 {
            return Err("the classifier has no classes".into());
        }
        if self.databases.len() != n {
            return Err(format!(
                "{} grasp databases for {n} classes",
                self.databases.len()
            ));
        }
        if self.classifier.features != DESCRIPTOR_LEN {
            return Err(format!(
                "the classifier takes {} features, the descriptor has {DESCRIPTOR_LEN} ({})",
                self.classifier.features,
                DESCRIPTOR_FIELDS.join(", ")
            ));
        }
        let d = self.classifier.standardizer.mean.len();
        if d != DESCRIPTOR_LEN || self.classifier.standardizer.scale.len() != DESCRIPTOR_LEN {
            return Err(format!(
                "the standardisation has {d} means and {} scales for {DESCRIPTOR_LEN} features",
                self.classifier.standardizer.scale.len()
            ));
        }
        if self.classifier.pairs.len() != n * (n - 1) / 2 {
            return Err(format!(
                "{} pairwise SVMs for {n} classes (one-against-one needs {})",
                self.classifier.pairs.len(),
                n * (n - 1) / 2
            ));
        }
        if let Some(p) = self
            .classifier
            .pairs
            .iter()
            .find(|p| p.first >= n || p.second >= n)
        {
            return Err(format!(
                "a pairwise SVM refers to class {} / {} of {n}",
                p.first, p.second
            ));
        }
        if !self.viewpoint.is_finite() {
            return Err(format!("viewpoint {:?} is not finite", self.viewpoint));
        }
        if self.params.max_points < cloud::MIN_POINTS {
            return Err(format!(
                "params.max_points {} is below {}",
                self.params.max_points,
                cloud::MIN_POINTS
            ));
        }
        Ok(())
    }

    /// Loads a model file; errors name the file and what is wrong with it.
    pub fn load(path: impl AsRef<Path>) -> Result<GraspSynthesis, SynthesisError> {
        let path = path.as_ref();
        let bytes = std::fs::read(path).map_err(|source| {
            if source.kind() == std::io::ErrorKind::NotFound {
                SynthesisError::ModelMissing {
                    path: path.to_path_buf(),
                }
            } else {
                SynthesisError::ModelIo {
                    path: path.to_path_buf(),
                    source,
                }
            }
        })?;
        Self::from_json_slice(&bytes, path)
    }

    /// Parses a model from JSON; `path` names it in errors.
    pub fn from_json_slice(bytes: &[u8], path: &Path) -> Result<GraspSynthesis, SynthesisError> {
        let corrupt = |e: serde_json::Error| SynthesisError::ModelCorrupt {
            path: path.to_path_buf(),
            message: e.to_string(),
        };
        let header: ModelHeader = serde_json::from_slice(bytes).map_err(corrupt)?;
        if header.format.as_deref() != Some(MODEL_FORMAT) {
            return Err(SynthesisError::ModelFormat {
                path: path.to_path_buf(),
                found: header.format,
            });
        }
        match header.version {
            Some(MODEL_VERSION) => {}
            found => {
                return Err(SynthesisError::ModelVersion {
                    path: path.to_path_buf(),
                    found: found.unwrap_or(0),
                    expected: MODEL_VERSION,
                });
            }
        }
        let f: ModelFile = serde_json::from_slice(bytes).map_err(corrupt)?;
        let s = GraspSynthesis {
            classifier: f.classifier,
            databases: f.databases,
            viewpoint: Vec3::from_array(f.viewpoint),
            params: f.params,
            metadata: f.metadata,
        };
        s.check().map_err(|what| SynthesisError::ModelInvalid {
            path: path.to_path_buf(),
            what,
        })?;
        Ok(s)
    }

    /// The model as JSON.
    pub fn to_json(&self) -> Vec<u8> {
        let f = ModelFile {
            format: MODEL_FORMAT.into(),
            version: MODEL_VERSION,
            metadata: self.metadata.clone(),
            viewpoint: self.viewpoint.to_array(),
            params: self.params,
            classifier: self.classifier.clone(),
            databases: self.databases.clone(),
        };
        // Plain data: serialisation cannot fail.
        serde_json::to_vec(&f).unwrap_or_default()
    }

    /// Writes the model file (creating its folder).
    pub fn save(&self, path: impl AsRef<Path>) -> Result<(), SynthesisError> {
        let path = path.as_ref();
        let io = |source| SynthesisError::ModelIo {
            path: path.to_path_buf(),
            source,
        };
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(io)?;
        }
        std::fs::write(path, self.to_json()).map_err(io)
    }

    /// The class names.
    pub fn classes(&self) -> &[String] {
        &self.classifier.classes
    }

    /// Classification, frame and box of C^G.
    pub fn analyse(&self, cloud: &ObjectCloud) -> Result<Analysis, SynthesisError> {
        let prepared = PreparedCloud::new(cloud, self.params.max_points)?;
        let frame = orientation::estimate_frame(&prepared, self.viewpoint);
        let descriptor = descriptor::describe(&prepared, &frame, self.viewpoint);
        let classification = self.classifier.classify(&descriptor.to_f64())?;
        Ok(Analysis {
            class_name: self.classifier.classes[classification.class].clone(),
            classification,
            descriptor,
            object_box: orientation::object_box(&prepared, &frame),
            frame,
            cloud: prepared,
        })
    }

    /// The hand rotation for a grasp at `point` (torso) on an analysed cloud, from the
    /// database of the analysis's class.
    pub fn orient(
        &self,
        analysis: &Analysis,
        point: Vec3,
        hand: Hand,
    ) -> Result<GraspOrientation, SynthesisError> {
        self.orient_as(analysis, analysis.classification.class, point, hand)
    }

    /// As [`GraspSynthesis::orient`] with the database of class `class`.
    pub fn orient_as(
        &self,
        analysis: &Analysis,
        class: usize,
        point: Vec3,
        hand: Hand,
    ) -> Result<GraspOrientation, SynthesisError> {
        if !point.is_finite() {
            return Err(SynthesisError::NonFiniteGraspPoint {
                hand,
                value: point.to_array(),
            });
        }
        let db = self
            .databases
            .get(class)
            .ok_or_else(|| SynthesisError::ModelInvalid {
                path: PathBuf::from("<memory>"),
                what: format!("no grasp database for class {class}"),
            })?;
        let frame = &analysis.frame;
        let plane = analysis
            .cloud
            .local_plane(point, self.params.normal_radius_m, self.viewpoint)
            .filter(|p| p.neighbours >= 8);
        let hint = plane.map(|p| frame.rotation.transpose() * -p.normal);
        let m = db
            .query(frame.to_object(point), hint, &self.params.query)
            .ok_or_else(|| SynthesisError::EmptyDatabase(self.classifier.classes[class].clone()))?;
        let rotation = (frame.quat() * m.rotation).normalize();
        Ok(GraspOrientation {
            rotation,
            approach: rotation * Vec3::Z,
            surface_normal: plane.map(|p| p.normal),
            database_distance: m.distance,
            corrected: m.corrected,
            roll_symmetry: m.roll_symmetry,
        })
    }

    /// The paper's grasp synthesis for one frame: class, object frame and box, `R_Rini` and
    /// `R_Lini` for the grasp points `right_point` and `left_point` (torso frame).
    pub fn synthesize(
        &self,
        cloud: &ObjectCloud,
        right_point: Vec3,
        left_point: Vec3,
    ) -> Result<Synthesis, SynthesisError> {
        for (hand, p) in [(Hand::Right, right_point), (Hand::Left, left_point)] {
            if !p.is_finite() {
                return Err(SynthesisError::NonFiniteGraspPoint {
                    hand,
                    value: p.to_array(),
                });
            }
        }
        let a = self.analyse(cloud)?;
        let right = self.orient(&a, right_point, Hand::Right)?;
        let left = self.orient(&a, left_point, Hand::Left)?;
        Ok(Synthesis {
            class: a.classification.class,
            class_name: a.class_name,
            votes: a.classification.votes,
            frame: a.frame,
            object_box: a.object_box,
            right,
            left,
        })
    }
}
