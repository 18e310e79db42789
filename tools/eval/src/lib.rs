//! regrasp evaluations: the scoring and the figures behind `regrasp eval`, kept out of the stage
//! crates so a stage crate holds only its stage.

pub mod stereo;
