//! Stereo evaluation: Middlebury scene layouts ([`scene`]), bad-1 / bad-2 / mean error / density
//! scoring ([`mod@score`]), timed runs of the matcher and their report ([`report`]), pictures of
//! disparity maps ([`viz`]) and the PNG I/O they need ([`imgio`]). Calibration and PFM files
//! are read with `recording::middlebury`.

pub mod imgio;
pub mod report;
pub mod scene;
pub mod score;
pub mod viz;

pub use imgio::{Image8, ImageError};
pub use report::{Report, SceneReport, evaluate_scene, format_report, median};
pub use scene::{EvalError, Layout, Scene, round16};
pub use score::{Scores, score};
