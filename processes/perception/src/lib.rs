//! regrasp perception: from a stereo frame and its organised cloud to two grasp points and two
//! hand orientations (paper IV-A, IV-B).

pub mod object;
pub mod synthesis;

pub use object::{ObjectCloud, Plane};
