//! regrasp perception: from a stereo frame and its organised cloud to two grasp points and two
//! hand orientations (paper IV-A, IV-B).
//!
//! Image processing (IV-A), in pipeline order:
//! * [`isolate`]: the table plane (RANSAC + total least squares), clusters, quartile outliers:
//!   C^G ([`object`]).
//! * [`crop`], [`canny`], [`region`]: the crop I^R, its edges and the search region R.
//! * [`features`], [`classifier`]: Saxena's filter-bank features at the pixels of R and the
//!   logistic grasp-point classifier.
//! * [`pair`]: the exact best pair of good grasp points; [`pixels`] runs all of the above.
//!
//! Grasp synthesis (IV-B): [`synthesis`] (object class, object frame, grasp database).
//!
//! [`perceive`] is the whole of it for one frame; [`stage`] publishes it as GraspHypotheses.
//! [`geometry`] holds the small linear algebra they share.

pub mod canny;
pub mod classifier;
pub mod crop;
pub mod features;
pub mod geometry;
pub mod isolate;
pub mod object;
pub mod pair;
pub mod perceive;
pub mod pixels;
pub mod region;
pub mod shape;
pub mod stage;
pub mod synthesis;

pub use object::{ObjectCloud, Plane};
pub use perceive::{Models, Perceiver, Perception, PerceptionSettings};
