//! What the control loop drives: a [`Backend`] takes set-points and gives feedback, once per
//! control period, on the control thread (so it must not block, allocate or lock).
//!
//! * [`sim::SimBackend`]: both WAMs and both hands simulated, deterministic.
//! * [`udp::UdpBackend`]: a controller on the network (the packet format in [`udp`]).

pub mod sim;
pub mod udp;

use crate::control::{Feedback, Setpoints};

/// Counters a backend keeps (reported in the logs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct BackendCounters {
    /// Set-point packets sent (or simulated steps).
    pub sent: u64,
    /// Feedback packets accepted.
    pub received: u64,
    /// Packets dropped: bad checksum, size or magic.
    pub corrupt: u64,
    /// Packets dropped: a sequence number already seen or older (duplicate, late).
    pub stale: u64,
    /// Send or receive errors of the socket.
    pub errors: u64,
}

/// The arms' hardware (or its simulation).
pub trait Backend: Send {
    /// The backend's name, for logs.
    fn name(&self) -> &'static str;
    /// The latest feedback at `now_ns` (non-blocking); its `stamp_ns` changes only when a new
    /// measurement came.
    fn read(&mut self, now_ns: u64) -> Feedback;
    /// Sends the set-points computed at `now_ns`.
    fn write(&mut self, now_ns: u64, setpoints: &Setpoints);
    /// The counters.
    fn counters(&self) -> BackendCounters {
        BackendCounters::default()
    }
}

impl<B: Backend + ?Sized> Backend for Box<B> {
    fn name(&self) -> &'static str {
        (**self).name()
    }
    fn read(&mut self, now_ns: u64) -> Feedback {
        (**self).read(now_ns)
    }
    fn write(&mut self, now_ns: u64, setpoints: &Setpoints) {
        (**self).write(now_ns, setpoints)
    }
    fn counters(&self) -> BackendCounters {
        (**self).counters()
    }
}
