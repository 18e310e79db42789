//! Evaluations of the robot model.

pub mod ik;
pub mod k_solver;
