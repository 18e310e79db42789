//! The regrasp arm adapter: drives both WAMs and BarrettHands.
//!
//! * [`process`]: the process (ArmCommand in, JointState out) and its command side.
//! * [`rt`]: the 500 Hz control thread and its lock-free queues.
//! * [`control`]: the control core, a pure clock-injected state machine.
//! * [`safety`]: the checks every command and sequence passes before the arms move.
//! * [`track`]: a checked sequence as the loop runs it.
//! * [`offline`]: the adapter and the simulated robot on a simulated clock, for whole runs.
//! * [`backend`]: the simulated robot and the networked controller.
//! * [`settings`]: the process settings, key by key.
//! * [`bench`](mod@bench), [`request`]: `regrasp-arm bench`, `regrasp-arm estop | reset | hold`.

#![warn(missing_docs)]

pub mod backend;
pub mod bench;
pub mod control;
pub mod offline;
pub mod process;
pub mod request;
pub mod rt;
pub mod safety;
pub mod settings;
pub mod track;
