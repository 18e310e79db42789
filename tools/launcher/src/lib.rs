//! The launcher: starts the processes of `pipeline.toml` in order, waits until each reports
//! ready, supervises them (restart policy with back-off), forwards SIGINT/SIGTERM, and shuts the
//! set down cleanly. Event-driven: one `poll` over a signal self-pipe and the readiness pipes.

pub mod backoff;
pub mod child;
pub mod resolve;
pub mod supervisor;

pub use supervisor::{LaunchOptions, LaunchOutcome, launch};
