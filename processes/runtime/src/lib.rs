//! The stage runtime every regrasp process shares.
//!
//! A stage is a pure function from one message (or two joined by sequence number, or one beside
//! the latest message of a state topic) to one message (plus follow-ups on a second output).
//! The runtime moves the data: it opens the node and the services named in `pipeline.toml`, blocks
//! on an iceoryx2 WaitSet (no polling, no sleeps), hands the stage the received shared-memory
//! slice and a loaned output slice, stamps the paper components, publishes, and reports readiness
//! to the launcher. SIGINT/SIGTERM end the loop and every port is dropped, so no shared memory is
//! left behind.

pub mod args;
pub mod config;
pub mod context;
pub mod hygiene;
pub mod join;
pub mod logging;
pub mod ports;
pub mod process_main;
pub mod readiness;
pub mod stage;
pub mod state_stage;

pub use args::ProcessArgs;
pub use config::{
    ConfigError, PipelineConfig, ProcessConfig, QueuePolicy, RestartPolicy, ServiceConfig,
};
pub use context::Context;
pub use ports::{Receiver, Sample, Sender};
pub use process_main::process_main;
pub use stage::{JoinStage, LoopStats, Msg, MsgMut, Stage, StageError, run_join_stage, run_stage};
pub use state_stage::{StateStage, run_state_stage};

/// The iceoryx2 service flavour of every regrasp port: inter-process, shared memory.
pub type Ipc = iceoryx2::prelude::ipc::Service;
