//! regrasp perception: from a stereo frame and its organised cloud to two grasp points and two
//! hand orientations (paper IV-A, IV-B).

pub mod object;
pub mod synthesis;

pub use object::{ObjectCloud, Plane};
pub mod canny;
pub mod classifier;
pub mod crop;
pub mod features;
pub mod geometry;
pub mod isolate;
pub mod pair;
pub mod pixels;
pub mod region;
