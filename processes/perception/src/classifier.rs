//! The grasp-point classifier P(z | x; θ) = 1 / (1 + e^(−xᵀθ)) (paper eq. in IV-A) on
//! standardised features, and its model file (`config/models/grasp_points.json`).

use crate::features::{FeatureMaps, FeatureSpec};
use crate::shape::SHAPE_FEATURES;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Version of the model file layout.
pub const MODEL_VERSION: u32 = 1;

/// How and on what the model was trained, kept beside the weights.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainingInfo {
    /// Seed of the generated training scenes.
    pub data_seed: u64,
    /// Training and test scenes.
    pub train_scenes: usize,
    /// Test scenes (disjoint seeds).
    pub test_scenes: usize,
    /// Labelled pixels used for fitting.
    pub train_pixels: usize,
    /// Labelled pixels of the test split.
    pub test_pixels: usize,
    /// Accuracy on the test split at threshold 0.5.
    pub test_accuracy: f64,
    /// Precision of `P > 0.9` on the test split (the pair selection's threshold).
    pub test_precision_at_0_9: f64,
    /// Recall of `P > 0.9` on the test split.
    pub test_recall_at_0_9: f64,
    /// Free-form notes (how the features were chosen, augmentations).
    pub notes: Vec<String>,
}

/// A fitted grasp-point model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GraspPointModel {
    /// File layout version ([`MODEL_VERSION`]).
    pub version: u32,
    /// The features, in gather order.
    pub features: FeatureSpec,
    /// The shared θ (the file's top-level `mean`, `std`, `weights`, `intercept`, `shape`).
    #[serde(flatten)]
    pub theta: Theta,
    /// Provenance and test figures.
    pub training: TrainingInfo,
    /// θ fitted on one trained class's scenes alone, over the same features. Perception
    /// classifies C^G first and scores the pixels with its class's θ; an object of a class
    /// without one (or a file without any) is scored with the shared θ above.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub classes: Vec<ClassTerm>,
}

/// θ of one class: the shared model's layout, fitted on that class's pixels only. Where
/// graspable regions sit on an object is a property of its class (a bottle's body below the
/// shoulder, a can's side but not its ends), which one θ over all classes can only average.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ClassTerm {
    /// The class, as the grasp-synthesis model names it.
    pub class: String,
    /// Its θ; `shape` present exactly when the shared θ has one.
    #[serde(flatten)]
    pub theta: Theta,
    /// Labelled pixels of the class used for fitting.
    pub train_pixels: usize,
    /// Labelled pixels of the class in the test split.
    pub test_pixels: usize,
    /// Accuracy on the class's test pixels at threshold 0.5.
    pub test_accuracy: f64,
    /// Precision of `P > 0.9` on the class's test pixels.
    pub test_precision_at_0_9: f64,
    /// Recall of `P > 0.9` on the class's test pixels.
    pub test_recall_at_0_9: f64,
}

/// A standardised logistic θ: `P = σ(θ · (x − μ) / σ + b)` over the image features, plus the
/// shape features' part when the model uses them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Theta {
    /// Per-feature mean of the training data.
    pub mean: Vec<f32>,
    /// Per-feature standard deviation (> 0).
    pub std: Vec<f32>,
    /// θ on the standardised features.
    pub weights: Vec<f32>,
    /// Intercept.
    pub intercept: f32,
    /// The shape features' part of θ ([`crate::shape`]), when the model uses them.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shape: Option<ShapeTerm>,
}

impl Theta {
    /// Checks sizes and values against `n` image features; errors name the field with `prefix`.
    fn check(&self, prefix: &str, n: usize) -> Result<(), String> {
        check_standardised(
            prefix,
            "features",
            n,
            [&self.mean, &self.std, &self.weights],
        )?;
        if let Some(s) = &self.shape {
            check_standardised(
                &format!("{prefix}shape."),
                "shape features",
                SHAPE_FEATURES,
                [&s.mean, &s.std, &s.weights],
            )?;
        }
        if !self.intercept.is_finite() {
            return Err(format!("{prefix}intercept is not finite"));
        }
        Ok(())
    }

    /// Folded for raw features: `θ / σ`, and the means into the bias.
    pub fn folded(&self) -> FoldedModel {
        let weights: Vec<f32> = self
            .weights
            .iter()
            .zip(&self.std)
            .map(|(t, s)| t / s)
            .collect();
        let bias = self.intercept
            - self
                .weights
                .iter()
                .zip(&self.std)
                .zip(&self.mean)
                .map(|((t, s), m)| t * m / s)
                .sum::<f32>();
        let (shape, shape_bias) = match &self.shape {
            Some(s) => {
                let w: Vec<f32> = s.weights.iter().zip(&s.std).map(|(t, d)| t / d).collect();
                let b: f32 = w.iter().zip(&s.mean).map(|(w, m)| w * m).sum();
                (w, b)
            }
            None => (Vec::new(), 0.0),
        };
        FoldedModel {
            weights,
            bias: bias - shape_bias,
            shape,
        }
    }
}

/// θ of the shape features (one value per [`crate::shape::SHAPE_NAMES`]), standardised as the
/// image features are.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ShapeTerm {
    /// Per-feature mean of the training data.
    pub mean: Vec<f32>,
    /// Per-feature standard deviation (> 0).
    pub std: Vec<f32>,
    /// θ on the standardised features.
    pub weights: Vec<f32>,
}

/// A model file that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    /// The file cannot be read.
    #[error("grasp-point model {path}: cannot read it")]
    Read {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// Not a model file.
    #[error("grasp-point model {path}: not a model file")]
    Parse {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: serde_json::Error,
    },
    /// A model that does not fit together.
    #[error("grasp-point model {path}: {message}")]
    Invalid {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
}

impl GraspPointModel {
    /// Reads and checks a model file.
    pub fn load(path: &Path) -> Result<Self, ModelError> {
        let text = std::fs::read_to_string(path).map_err(|source| ModelError::Read {
            path: path.into(),
            source,
        })?;
        let model: GraspPointModel =
            serde_json::from_str(&text).map_err(|source| ModelError::Parse {
                path: path.into(),
                source,
            })?;
        model.check().map_err(|message| ModelError::Invalid {
            path: path.into(),
            message,
        })?;
        Ok(model)
    }

    /// Writes the model as JSON.
    pub fn save(&self, path: &Path) -> std::io::Result<()> {
        let text = serde_json::to_string_pretty(self).map_err(std::io::Error::other)?;
        std::fs::write(path, text)
    }

    /// Checks version, sizes and values.
    pub fn check(&self) -> Result<(), String> {
        if self.version != MODEL_VERSION {
            return Err(format!(
                "version {} (this build reads version {MODEL_VERSION}); retrain with `regrasp train grasp-points`",
                self.version
            ));
        }
        self.features.validate().map_err(|e| e.to_string())?;
        let n = self.features.len();
        self.theta.check("", n)?;
        for (i, c) in self.classes.iter().enumerate() {
            let at = format!("classes[{i}].");
            if c.class.is_empty() {
                return Err(format!("{at}class is empty"));
            }
            if self.classes[..i].iter().any(|d| d.class == c.class) {
                return Err(format!("{at}class `{}` appears twice", c.class));
            }
            c.theta.check(&at, n)?;
            if c.theta.shape.is_some() != self.theta.shape.is_some() {
                return Err(format!(
                    "{at}shape must be present exactly when the shared model's is"
                ));
            }
        }
        Ok(())
    }

    /// The class's own θ folded for raw features, `None` when the file has none for it.
    pub fn folded_class(&self, class: &str) -> Option<FoldedModel> {
        let c = self.classes.iter().find(|c| c.class == class)?;
        Some(c.theta.folded())
    }

    /// The shared θ folded for raw features: `P = σ(w · x + b)`.
    pub fn folded(&self) -> FoldedModel {
        self.theta.folded()
    }
}

/// Checks a standardised linear term: `mean`, `std` and `weights` each `n` finite values, every
/// `std` > 0; errors name the field with `prefix`.
fn check_standardised(
    prefix: &str,
    what: &str,
    n: usize,
    [mean, std, weights]: [&Vec<f32>; 3],
) -> Result<(), String> {
    for (name, v) in [("mean", mean), ("std", std), ("weights", weights)] {
        if v.len() != n {
            return Err(format!(
                "{prefix}{name} has {} values, the {what} {n}",
                v.len()
            ));
        }
        if v.iter().any(|x| !x.is_finite()) {
            return Err(format!("{prefix}{name} has a non-finite value"));
        }
    }
    if std.iter().any(|&s| s <= 0.0) {
        return Err(format!("{prefix}std has a value ≤ 0"));
    }
    Ok(())
}

/// Weights on raw features: one dot product per pixel.
#[derive(Debug, Clone, PartialEq)]
pub struct FoldedModel {
    /// `θ / σ`.
    pub weights: Vec<f32>,
    /// `b − Σ θ μ / σ`, over the image and the shape features.
    pub bias: f32,
    /// `θ / σ` of the shape features; empty when the model has none.
    pub shape: Vec<f32>,
}

impl FoldedModel {
    /// Whether the model reads shape features ([`crate::shape`]).
    pub fn uses_shape(&self) -> bool {
        !self.shape.is_empty()
    }

    /// P(good grasp point) of crop pixel (x, y), with its shape features when the model uses
    /// them (ignored otherwise).
    #[inline]
    pub fn probability(
        &self,
        maps: &FeatureMaps,
        x: usize,
        y: usize,
        shape: &[f32; SHAPE_FEATURES],
    ) -> f32 {
        let s: f32 = self.shape.iter().zip(shape).map(|(w, v)| w * v).sum();
        sigmoid(maps.dot(x, y, &self.weights) + s + self.bias)
    }
}

/// The logistic function.
#[inline]
pub fn sigmoid(t: f32) -> f32 {
    1.0 / (1.0 + (-t).exp())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::features::{Energy, Neighbourhood};

    fn model() -> GraspPointModel {
        let features = FeatureSpec {
            filters: vec![11],
            energies: vec![Energy::Absolute],
            scales: 1,
            neighbourhood: Neighbourhood::Centre,
            sqrt: false,
        };
        GraspPointModel {
            version: MODEL_VERSION,
            features,
            theta: Theta {
                mean: vec![2.0],
                std: vec![4.0],
                weights: vec![8.0],
                intercept: 1.0,
                shape: None,
            },
            training: TrainingInfo {
                data_seed: 1,
                train_scenes: 0,
                test_scenes: 0,
                train_pixels: 0,
                test_pixels: 0,
                test_accuracy: 0.0,
                test_precision_at_0_9: 0.0,
                test_recall_at_0_9: 0.0,
                notes: vec![],
            },
            classes: vec![],
        }
    }

    #[test]
    fn folding_matches_standardising() {
        let m = model();
        let f = m.folded();
        let x = 5.0f32;
        let t = &m.theta;
        let direct = t.weights[0] * (x - t.mean[0]) / t.std[0] + t.intercept;
        assert!((f.weights[0] * x + f.bias - direct).abs() < 1e-5);
    }

    fn class_term(class: &str, weight: f32) -> ClassTerm {
        ClassTerm {
            class: class.into(),
            theta: Theta {
                mean: vec![2.0],
                std: vec![4.0],
                weights: vec![weight],
                intercept: -1.0,
                shape: None,
            },
            train_pixels: 10,
            test_pixels: 10,
            test_accuracy: 0.9,
            test_precision_at_0_9: 0.9,
            test_recall_at_0_9: 0.5,
        }
    }

    #[test]
    fn a_class_term_folds_on_its_own_and_a_missing_one_is_none() {
        let mut m = model();
        m.classes = vec![class_term("can", -8.0)];
        assert!(m.check().is_ok());
        let (shared, can) = (m.folded(), m.folded_class("can").unwrap());
        let x = 5.0f32;
        let direct = -8.0 * (x - 2.0) / 4.0 - 1.0;
        assert!((can.weights[0] * x + can.bias - direct).abs() < 1e-5);
        assert!((shared.weights[0] * x + shared.bias - can.weights[0] * x - can.bias).abs() > 1.0);
        assert!(m.folded_class("drill").is_none());
    }

    #[test]
    fn bad_class_terms_name_the_field() {
        let check = |classes: Vec<ClassTerm>| {
            let mut m = model();
            m.classes = classes;
            m.check().unwrap_err()
        };
        let mut short = class_term("can", 1.0);
        short.theta.weights.clear();
        assert!(check(vec![short]).contains("classes[0].weights has 0 values"));
        let e = check(vec![class_term("can", 1.0), class_term("can", 2.0)]);
        assert!(e.contains("classes[1].class `can` appears twice"), "{e}");
        assert!(check(vec![class_term("", 1.0)]).contains("classes[0].class is empty"));
        let mut nan = class_term("can", 1.0);
        nan.theta.intercept = f32::NAN;
        assert!(check(vec![nan]).contains("classes[0].intercept"));
        let mut shaped = class_term("can", 1.0);
        shaped.theta.shape = Some(ShapeTerm {
            mean: vec![0.0; SHAPE_FEATURES],
            std: vec![1.0; SHAPE_FEATURES],
            weights: vec![0.0; SHAPE_FEATURES],
        });
        assert!(check(vec![shaped]).contains("classes[0].shape must be present exactly"));
    }

    #[test]
    fn bad_files_name_the_problem() {
        let dir = std::env::temp_dir().join(format!("regrasp-gpm-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let missing = GraspPointModel::load(&dir.join("none.json")).unwrap_err();
        assert!(missing.to_string().contains("none.json"), "{missing}");
        let corrupt = dir.join("corrupt.json");
        std::fs::write(&corrupt, "{ not json").unwrap();
        assert!(matches!(
            GraspPointModel::load(&corrupt),
            Err(ModelError::Parse { .. })
        ));
        let mut m = model();
        m.theta.weights.push(1.0);
        let bad = dir.join("bad.json");
        m.save(&bad).unwrap();
        let e = GraspPointModel::load(&bad).unwrap_err().to_string();
        assert!(e.contains("weights has 2 values"), "{e}");
        let mut m = model();
        m.version = 99;
        m.save(&bad).unwrap();
        assert!(
            GraspPointModel::load(&bad)
                .unwrap_err()
                .to_string()
                .contains("version 99")
        );
        let good = dir.join("good.json");
        model().save(&good).unwrap();
        assert_eq!(GraspPointModel::load(&good).unwrap(), model());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
