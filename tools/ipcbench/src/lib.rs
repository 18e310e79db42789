//! One IPC hop, publisher process -> subscriber process woken by a WaitSet, measured two ways in
//! the same run: through the stage runtime (`Sender::publish` -> `run_stage` -> the stage
//! function) and bare iceoryx2 (publisher, event, WaitSet, nothing else). Both sides read the
//! same CLOCK_MONOTONIC, so the one-way latency is `receive time - send time`. [`bridged`]: the
//! same 1.8 MB frame through two Zenoh bridges beside raw Zenoh (`bench ipc --zenoh`).

pub mod bridged;
pub mod child;
pub mod hop;
pub mod pingpong;
pub mod raw;
pub mod report;

pub use hop::{Case, ChildCommand, HopOptions, Path, run};
pub use report::{HopReport, SizeReport};
