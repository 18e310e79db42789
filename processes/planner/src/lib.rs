//! The planner of regrasp: where in the air one arm hands the object to the other.
//!
//! Paper section IV-C: the giver's hand pose `x = (roll, pitch, yaw, X, Y, Z)` is optimised by
//! Nelder–Mead (Algorithm 1) for the cost of eqs. 1–5 (the joint motion of both arms); the
//! taker's pose follows from the grasp pair. Experiment V-A's baselines search a grid.
//! This crate holds the stage; the seed training is in the `training` crate (`regrasp train
//! seeds`) and the optimiser comparison of Fig. 5 in the `eval` crate (`regrasp eval optimizer`).
//!
//! * [`pose`]: `x` ↔ rotation and position.
//! * [`problem`]: [`Problem`], the validated inputs; [`Problem::example`].
//! * [`cost`]: [`evaluate`], eqs. 1–5 with penalties for unreachable or colliding vertices.
//! * [`nelder_mead`]: Algorithm 1 over any cost closure.
//! * [`grid`]: the search grid (10°, 5 cm) over a box both arms reach.
//! * [`baselines`]: brute force, random grid search, hierarchical search;
//!   [`exact`]: the brute force's optimum by branch and bound (the paper's grid in minutes);
//!   [`reachability`]: cells ranked by how many arm configurations reach them.
//! * [`seeds`]: the guess from the nearest trained regrasping phase (kiddo k-d tree);
//!   [`seed_file`]: the trained database on disk.
//! * [`cmaes`]: CMA-ES, the fallback when Algorithm 1 ends infeasible.
//! * [`mod@plan`]: the optimisation component: Nelder–Mead on a problem, optionally restarted;
//!   [`multi_start`]: Algorithm 1 from the best of several seeds, with restarts at smaller
//!   simplices (the stage's default).

#![allow(clippy::needless_range_loop)] // axis-indexed loops over several arrays read clearer

pub mod baselines;
pub mod cmaes;
pub mod cost;
pub mod exact;
pub mod grid;
pub mod multi_start;
pub mod nelder_mead;
pub mod plan;
pub mod pose;
pub mod problem;
pub mod reachability;
pub mod seed_file;
pub mod seeds;
pub mod sequence;
pub mod stage;

pub use cost::{Evaluation, Infeasibility, evaluate};
pub use plan::{Plan, PlanOptions, plan};
pub use pose::PoseVector;
pub use problem::{
    CostMetric, CostOptions, Direction, Grasp, ObjectBox, Problem, ProblemError, ProblemSpec,
};
