//! `regrasp monitor`: like `ros2 topic hz/delay` for the whole pipeline. It subscribes to every
//! service, reads only the headers (in shared memory, nothing copied), and reports over a sliding
//! window: rate, latency since capture, and the time of each paper component against its budget.

pub mod live;
pub mod report;
pub mod stats;

pub use live::{MonitorOptions, monitor};
pub use report::{MonitorReport, Tracker};
