//! regrasp `stereo` stage library: a semi-global matcher for rectified pairs, disparity → organised
//! point cloud, and the stage that runs them in the pipeline.
//!
//! Algorithms are pure functions in small modules; [`SgmMatcher`] owns every buffer so
//! [`SgmMatcher::compute`] allocates nothing per frame. Disparities are `f32` pixels, NaN = invalid.
//!
//! The matcher ([`matcher`]): 9x7 census ([`census`]) plus a truncated Sobel-x difference as the
//! matching cost ([`cost`]); SGM aggregation along 4 paths (left→right, right→left, top→bottom,
//! top-left; 5 with top-right) in one top-down sweep per horizontal stripe, saturating `u16`
//! lanes, 16 disparities per vector ([`aggregate`]); adaptive P2 at intensity edges;
//! winner-take-all with a uniqueness margin and parabolic sub-pixel refinement ([`wta`]);
//! left–right consistency from the same cost volume ([`lrcheck`]); NaN-aware 3x3 median and
//! saturated-plateau masking ([`refine`]); run-based speckle filter ([`speckle`]). The stripe
//! sweep and its named buffers are in `sweep`. Kernels are plain Rust compiled for AVX2 and the
//! baseline behind runtime feature detection ([`isa`]); on CPUs with
//! AVX-512 (F, BW, VL, VBMI, VPOPCNTDQ) explicit row kernels ([`avx512`], x86_64 only) take over
//! the cost, aggregation, census, saturation mask and left–right verdicts, bit-identical to the
//! portable ones. Stripes run on the current rayon pool and their number is fixed by the
//! parameters, so the result does not depend on the thread count or the instruction set.
//!
//! Around it: [`cloud`] (disparity → organised point cloud in the camera or any rigid frame),
//! [`stage`] (the pipeline stage), [`synth`] (random-dot pairs for tests and benches).
//!
//! Elsewhere: Middlebury `calib.txt` and PFM I/O live in `recording::middlebury`, the scoring,
//! scene layouts and pictures in `eval::stereo`, and the `regrasp stereo` / `regrasp eval stereo`
//! commands in the `regrasp` CLI.

// Fixed-length lane loops (`for i in 0..LANES`) are written for the auto-vectoriser on purpose,
// and the kernels take their buffers explicitly.
#![allow(clippy::needless_range_loop, clippy::too_many_arguments)]

pub mod aggregate;
#[cfg(target_arch = "x86_64")]
pub mod avx512;
pub mod census;
pub mod cloud;
pub mod cost;
pub mod error;
pub mod isa;
pub mod lrcheck;
pub mod matcher;
pub mod refine;
pub mod speckle;
pub mod stage;
mod sweep;
pub mod synth;
pub mod wta;

pub use cloud::{RigidTransform, StereoIntrinsics};
pub use error::StereoError;
pub use isa::Isa;
pub use matcher::{SgmMatcher, SgmParams};
