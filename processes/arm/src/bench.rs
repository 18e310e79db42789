//! `regrasp-arm bench`: figures of the control loop (a report, not a test).
//!
//! Placeholder until the measurements land.

use runtime::BoxError;

/// Runs the bench with its arguments.
pub fn main(_args: &[String]) -> Result<(), BoxError> {
    Err("not yet".into())
}
