//! regrasp evaluations: the scoring and the figures behind `regrasp eval`, kept out of the stage
//! crates so a stage crate holds only its stage.
//!
//! * [`stereo`]: the matcher on Middlebury and generated scenes, `regrasp eval stereo`.
//! * [`grasp`]: perception on recordings with ground truth, `regrasp eval grasp`.
//! * [`optimizer`]: the optimisers side by side (paper Fig. 5), `regrasp eval optimizer`.
//! * [`regrasp`]: whole regrasps in the simulation, `regrasp eval regrasp`.
//! * [`ik`]: the IK against the `k` crate's solver (TRAC-IK's protocol), `regrasp eval ik`.

pub mod grasp;
pub mod ik;
pub mod optimizer;
pub mod regrasp;
pub mod stereo;
