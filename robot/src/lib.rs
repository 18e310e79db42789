//! The robot model of regrasp: a static torso with two 7-DOF Barrett WAM arms and BarrettHands
//! (BH8-282), after the platform of the paper (`../shared/seed/000_edc4f771f6cc618e.txt`) and CMU's
//! HERB.
//!
//! * [`config`]: `config/robot.toml` (DH table, limits, mounts, tool, home, torso, table,
//!   collision envelopes) with defaults in code ([`RobotConfig::default_herb`]).
//! * [`model`]: [`RobotModel`], the validated model both arms share; [`arm`]: one arm
//!   ([`ArmModel`]): limits, forward kinematics in the torso frame.
//! * [`ik`]: analytic inverse kinematics of the WAM (arm-angle parameterisation, closed form for
//!   the other six joints), nearest solution to a reference configuration.
//! * [`collision`]: sphere/capsule/box envelopes, arm–arm, arm–torso, arm–table, arm–object
//!   distances.
//! * [`motion`]: collision-free joint paths (segment checks, RRT-Connect, shortcuts).
//! * [`timing`]: time-optimal, phase-synchronised trapezoidal joint moves and sampled trajectories.
//!
//! Frames: `torso` (x forward, z up), `arm_base_{right,left}` (DH frame 0 of each arm, at the
//! shoulder), `hand_{right,left}` (palm frame at the grasp centre, z along the approach). SI
//! units throughout; transforms are `nalgebra::Isometry3<f64>`.

#![allow(clippy::needless_range_loop)] // joint-indexed loops over several arrays read clearer

pub mod arm;
pub mod atan2x8;
pub mod collision;
pub mod config;
pub mod error;
pub mod ik;
pub mod math;
pub mod model;
pub mod motion;
pub mod timing;

pub use arm::{ArmModel, DOF, DhParams, JointVector, Side};
pub use config::RobotConfig;
pub use error::{ConfigError, JointError, ModelError};
pub use ik::{IkError, IkOptions, IkSolution, NearestMetric};
pub use model::RobotModel;
