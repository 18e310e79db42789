//! The stage runtime every regrasp process shares.
//!
//! A stage ([`Stage`]) is a function of its input messages: one port ([`In`]), two ports joined
//! by sequence number ([`Join`]), or one port beside the latest message of a state port
//! ([`WithState`]); it publishes zero or more messages on each of its named outputs ([`Out`], or
//! a tuple of them) through [`Writer`]s. The runtime moves the data: it opens the node and the
//! services `pipeline.toml` maps the ports to, blocks on an iceoryx2 WaitSet (no polling, no
//! sleeps), hands the stage the received shared-memory slices, loans its outputs, stamps the
//! paper components, publishes, and reports readiness to the launcher ([`run()`]). SIGINT/SIGTERM
//! end the loop and every port is dropped, so no shared memory is left behind. [`harness`] runs
//! the same stage on in-memory messages for unit tests.
//!
//! `examples/scale.rs` is a complete stage in a few dozen lines.

#![warn(missing_docs)]

pub mod args;
pub mod config;
pub mod context;
pub mod error;
pub mod harness;
pub mod hygiene;
pub mod inputs;
pub mod join;
pub mod logging;
pub mod outputs;
pub mod ports;
pub mod process_main;
pub mod readiness;
pub mod run;
pub mod stage;

pub use args::ProcessArgs;
pub use config::{
    ConfigError, PipelineConfig, ProcessConfig, QueuePolicy, RestartPolicy, ServiceConfig,
};
pub use context::Context;
pub use error::{PortOpenError, PublishError, ReceiveFailed, RunError};
pub use inputs::{In, Input, Join, OwnedMsg, WithState};
pub use outputs::{Out, Output, Writer};
pub use ports::{Receiver, Sample, Sender};
pub use process_main::{BoxError, error_chain, process_main, stage_main};
pub use run::run;
pub use stage::{Fault, LoopStats, Msg, MsgMut, Port, Stage, StageFault, StepContext};

/// The iceoryx2 service flavour of every regrasp port: inter-process, shared memory.
pub type Ipc = iceoryx2::prelude::ipc::Service;
