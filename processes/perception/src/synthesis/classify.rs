//! Object classification (paper IV-B, first stage): a one-against-one support vector machine
//! over the trained classes, after Hsu and Lin: one binary RBF-kernel SVM (linfa-svm) per pair
//! of classes, N(N−1)/2 in all, on standardised descriptors; each votes for one class of its
//! pair and the class with most votes wins. Ties go to the larger sum of decision values
//! (positive for the pair's first class, negated for the second), then to the lower index.
//!
//! An object of a class never trained on is still put in one of the trained classes, the one
//! whose side of the pairwise boundaries it lies on most often: the closest class, as in the
//! paper.

use linfa::Dataset;
use linfa::traits::Fit;
use linfa_svm::Svm;
use ndarray::{Array1, Array2, ArrayView1};
use serde::{Deserialize, Serialize};

/// Why a classifier could not be trained or used.
#[derive(Debug, thiserror::Error)]
pub enum ClassifierError {
    /// Samples and labels disagree in number, or there are none.
    #[error("{samples} samples but {labels} labels (need as many, and at least one)")]
    Counts {
        /// Samples given.
        samples: usize,
        /// Labels given.
        labels: usize,
    },
    /// A sample's length differs from the first one's.
    #[error("sample {index} has {found} features, expected {expected}")]
    Dimension {
        /// Index of the sample.
        index: usize,
        /// Its length.
        found: usize,
        /// The expected length.
        expected: usize,
    },
    /// A label is not an index into the classes.
    #[error("label {label} of sample {index} is not one of the {classes} classes")]
    Label {
        /// Index of the sample.
        index: usize,
        /// The label.
        label: usize,
        /// Number of classes.
        classes: usize,
    },
    /// A feature is NaN or infinite.
    #[error("feature {feature} of sample {index} is not finite ({value})")]
    NonFinite {
        /// Index of the sample.
        index: usize,
        /// Index of the feature.
        feature: usize,
        /// The value.
        value: f64,
    },
    /// A class has no training samples.
    #[error("class `{0}` has no training samples")]
    EmptyClass(String),
    /// The SVM solver failed.
    #[error("training the `{a}` vs `{b}` SVM: {message}")]
    Solver {
        /// First class of the pair.
        a: String,
        /// Second class.
        b: String,
        /// The solver's message.
        message: String,
    },
}

/// Hyper-parameters of the binary SVMs.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SvmParams {
    /// Box constraint C (both classes).
    pub c: f64,
    /// RBF width: `k(x, y) = exp(-‖x − y‖² / kernel_eps)` on standardised features.
    pub kernel_eps: f64,
}

impl Default for SvmParams {
    fn default() -> Self {
        SvmParams {
            c: 10.0,
            kernel_eps: 8.0,
        }
    }
}

/// Per-feature standardisation `(x − mean) / scale`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Standardizer {
    /// Feature means of the training set.
    pub mean: Vec<f64>,
    /// Feature standard deviations (1 where a feature is constant).
    pub scale: Vec<f64>,
}

impl Standardizer {
    /// The standardisation of `samples` (rows).
    pub fn fit(samples: &[Vec<f64>]) -> Standardizer {
        let d = samples.first().map_or(0, Vec::len);
        let n = samples.len().max(1) as f64;
        let mut mean = vec![0.0; d];
        for s in samples {
            for (m, v) in mean.iter_mut().zip(s) {
                *m += v / n;
            }
        }
        let mut scale = vec![0.0; d];
        for s in samples {
            for ((q, v), m) in scale.iter_mut().zip(s).zip(&mean) {
                *q += (v - m) * (v - m) / n;
            }
        }
        let scale = scale
            .into_iter()
            .map(|v| if v.sqrt() > 1e-12 { v.sqrt() } else { 1.0 })
            .collect();
        Standardizer { mean, scale }
    }

    /// `x` standardised.
    pub fn apply(&self, x: &[f64]) -> Vec<f64> {
        x.iter()
            .zip(self.mean.iter().zip(&self.scale))
            .map(|(v, (m, s))| (v - m) / s)
            .collect()
    }
}

/// One binary SVM of the one-against-one scheme: positive decision values vote `first`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PairSvm {
    /// Class voted for by a positive decision value.
    pub first: usize,
    /// Class voted for by a negative one.
    pub second: usize,
    /// The trained machine.
    pub svm: Svm<f64, bool>,
}

/// The outcome of a classification.
#[derive(Debug, Clone, PartialEq)]
pub struct Classification {
    /// Winning class index.
    pub class: usize,
    /// Votes per class.
    pub votes: Vec<u32>,
    /// Summed decision values per class (the tie-break).
    pub scores: Vec<f64>,
}

/// A one-against-one multi-class SVM with its feature standardisation and class names.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OneVsOneSvm {
    /// Class names; a class index is a position here.
    pub classes: Vec<String>,
    /// Number of features.
    pub features: usize,
    /// Standardisation of the features.
    pub standardizer: Standardizer,
    /// Hyper-parameters the machines were trained with.
    pub params: SvmParams,
    /// The N(N−1)/2 machines, pairs (i, j) with i < j in order.
    pub pairs: Vec<PairSvm>,
}

impl OneVsOneSvm {
    /// Trains the machines on `samples` (rows) with class `labels[k]` for sample k.
    pub fn fit(
        samples: &[Vec<f64>],
        labels: &[usize],
        classes: Vec<String>,
        params: SvmParams,
    ) -> Result<OneVsOneSvm, ClassifierError> {
        if samples.is_empty() || samples.len() != labels.len() {
            return Err(ClassifierError::Counts {
                samples: samples.len(),
                labels: labels.len(),
            });
        }
        let d = samples[0].len();
        for (index, s) in samples.iter().enumerate() {
            if s.len() != d {
                return Err(ClassifierError::Dimension {
                    index,
                    found: s.len(),
                    expected: d,
                });
            }
            if let Some(feature) = s.iter().position(|v| !v.is_finite()) {
                return Err(ClassifierError::NonFinite {
                    index,
                    feature,
                    value: s[feature],
                });
            }
            if labels[index] >= classes.len() {
                return Err(ClassifierError::Label {
                    index,
                    label: labels[index],
                    classes: classes.len(),
                });
            }
        }
        for (k, c) in classes.iter().enumerate() {
            if !labels.contains(&k) {
                return Err(ClassifierError::EmptyClass(c.clone()));
            }
        }
        let standardizer = Standardizer::fit(samples);
        let z: Vec<Vec<f64>> = samples.iter().map(|s| standardizer.apply(s)).collect();
        let mut pairs = Vec::new();
        for a in 0..classes.len() {
            for b in a + 1..classes.len() {
                let rows: Vec<usize> = (0..z.len())
                    .filter(|&k| labels[k] == a || labels[k] == b)
                    .collect();
                let mut records = Array2::zeros((rows.len(), d));
                for (r, &k) in rows.iter().enumerate() {
                    records.row_mut(r).assign(&ArrayView1::from(&z[k][..]));
                }
                let targets = Array1::from_iter(rows.iter().map(|&k| labels[k] == a));
                let ds = Dataset::new(records, targets);
                let svm = Svm::<f64, bool>::params()
                    .pos_neg_weights(params.c, params.c)
                    .gaussian_kernel(params.kernel_eps)
                    .fit(&ds)
                    .map_err(|e| ClassifierError::Solver {
                        a: classes[a].clone(),
                        b: classes[b].clone(),
                        message: e.to_string(),
                    })?;
                pairs.push(PairSvm {
                    first: a,
                    second: b,
                    svm,
                });
            }
        }
        Ok(OneVsOneSvm {
            classes,
            features: d,
            standardizer,
            params,
            pairs,
        })
    }

    /// Classifies one descriptor (raw, unstandardised; as many features as trained with).
    pub fn classify(&self, x: &[f64]) -> Result<Classification, ClassifierError> {
        if x.len() != self.features {
            return Err(ClassifierError::Dimension {
                index: 0,
                found: x.len(),
                expected: self.features,
            });
        }
        if let Some(feature) = x.iter().position(|v| !v.is_finite()) {
            return Err(ClassifierError::NonFinite {
                index: 0,
                feature,
                value: x[feature],
            });
        }
        let z = Array1::from(self.standardizer.apply(x));
        let n = self.classes.len();
        let mut votes = vec![0u32; n];
        let mut scores = vec![0.0f64; n];
        for p in &self.pairs {
            let f = p.svm.weighted_sum(&z) - p.svm.rho;
            if f >= 0.0 {
                votes[p.first] += 1;
            } else {
                votes[p.second] += 1;
            }
            scores[p.first] += f;
            scores[p.second] -= f;
        }
        Ok(Classification {
            class: winner(&votes, &scores),
            votes,
            scores,
        })
    }
}

/// The class with most votes; ties by the larger summed decision value, then the lower index.
pub fn winner(votes: &[u32], scores: &[f64]) -> usize {
    let mut best = 0usize;
    for k in 1..votes.len() {
        let better = votes[k] > votes[best]
            || (votes[k] == votes[best] && scores[k].total_cmp(&scores[best]).is_gt());
        if better {
            best = k;
        }
    }
    best
}
