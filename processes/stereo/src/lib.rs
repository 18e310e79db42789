//! regrasp `stereo` stage library: a semi-global matcher for rectified pairs, disparity → organised
//! point cloud, Middlebury I/O (PFM, calib.txt) and evaluation, and the `regrasp stereo` /
//! `regrasp eval stereo` command implementations.
//!
//! Algorithms are pure functions in small modules; [`SgmMatcher`] owns every buffer so
//! [`SgmMatcher::compute`] allocates nothing per frame. Disparities are `f32` pixels, NaN = invalid.

// Fixed-length lane loops (`for i in 0..LANES`) are written for the auto-vectoriser on purpose,
// and the kernels take their buffers explicitly.
#![allow(clippy::needless_range_loop, clippy::too_many_arguments)]

pub mod aggregate;
pub mod calib;
pub mod census;
pub mod cli;
pub mod cloud;
pub mod cost;
pub mod error;
pub mod eval;
pub mod imgio;
pub mod lrcheck;
pub mod matcher;
pub mod pfm;
pub mod refine;
pub mod speckle;
pub mod synth;
pub mod wta;

pub use calib::{Calib, CalibError};
pub use cloud::{RigidTransform, StereoIntrinsics};
pub use error::StereoError;
pub use matcher::{Isa, SgmMatcher, SgmParams};
