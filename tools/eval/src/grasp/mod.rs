//! `regrasp eval grasp`: the perception stage on a recording with ground truth (`regrasp synth`):
//! whether both selected pixels lie in graspable regions, the class, the hand-orientation
//! error against the annotation at the chosen points, how well C^G isolates the object, the
//! search space (image → crop → R → good points) and each component's time against the
//! budgets.
//!
//! * [`score`]: one scene's figures (pure).
//! * [`report`]: aggregation, the table and JSON.
//! * [`run`]: stereo + perception on each pair of a recording, as `regrasp perceive` runs them.

pub mod report;
pub mod run;
pub mod score;

pub use report::{GraspReport, Summary};
pub use run::{
    FrameAnnotations, FrameOutcome, FramePipeline, GraspEvalOptions, evaluate_recording,
    score_frame,
};
pub use score::{SceneScore, SceneTruth, score_scene};
