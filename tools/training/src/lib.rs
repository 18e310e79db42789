//! regrasp training: what `regrasp train` runs, kept out of the stage crates.
//!
//! * [`seeds`]: the planner's seed database (`regrasp train seeds`, `config/models/seeds.json`):
//!   a grid search over regrasping phases, each best configuration stored for the planner's
//!   nearest-neighbour guess.
//! * [`phases`]: regrasping phases from the scene generator, both directions (the training data
//!   of the seeds, and the held-out problems of `regrasp eval optimizer`).
//! * [`grasp_points`]: the grasp-point classifier (`regrasp train grasp-points`,
//!   `config/models/grasp_points.json`) on generated scenes run through stereo and isolation
//!   ([`scenes`]).
//! * [`grasps`]: the grasp synthesis (`regrasp train grasps`, `config/models/grasps.json`):
//!   the object classifier and the grasp databases from generator scenes, evaluated on
//!   held-out scenes.
//! * [`support`]: robot loading, worker pool and progress bars of the long runs.

pub mod grasp_points;
pub mod grasps;
pub mod phases;
pub mod scenes;
pub mod seeds;
pub mod support;
