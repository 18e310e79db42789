//! The `arm` process: ArmCommands in, JointState out, the control loop on a thread of its own.
//!
//! Ports: input `commands` (ArmCommand), output `state` (JointState). Settings: see
//! [`crate::settings`].
//!
//! The command side ([`Adapter`]) runs on the process's main thread, woken by an iceoryx2
//! WaitSet on the command service and on an interval of `publish_divisor` control periods. It
//! checks each trajectory command ([`crate::safety`]), collects the commands of a sequence, and
//! hands a whole, checked sequence to the control loop; e-stop, reset and hold requests go to
//! the loop at once. While a sequence runs it checks that its commander (the node named
//! `commander`, the planner) is alive and tells the loop so: when the commander dies the loop
//! holds within the watchdog time. It publishes the loop's status as JointState with the last
//! refusal, and logs mode changes, starts, ends and refusals.

use crate::backend::Backend;
use crate::backend::sim::SimBackend;
use crate::backend::udp::UdpBackend;
use crate::control::{ControlCore, CoreConfig, RtEvent, Status, ToRt};
use crate::rt::{CommandSide, FromRt, LoopReport, RtLoop, RtThread};
use crate::safety::{ArmLimits, Assembled, Assembler, Checker, Refusal};
use crate::settings::{ArmSettings, BackendKind};
use iceoryx2::node::NodeView as _;
use iceoryx2::prelude::*;
use robot::{JointVector, RobotModel};
use runtime::{BoxError, Context, Port, Sender};
use shared_types::clock::monotonic_ns;
use shared_types::{
    ArmCommandMeta, ArmId, ArmJointState, ArmMode, CommandKind, Header, JointState, JointStateMeta,
    JointWaypoint, Rejection,
};
use std::time::Duration;

/// The input ports.
pub const INPUTS: &[Port] = &[Port::new("commands")];
/// The output ports.
pub const OUTPUTS: &[Port] = &[Port::new("state")];

/// Is the commander of the running sequence alive?
pub trait Liveness {
    /// Called when a sequence is accepted: remember who commands it.
    fn arm(&mut self);
    /// Whether it is still alive.
    fn alive(&mut self) -> bool;
}

/// No supervision: always alive.
pub struct Unsupervised;

impl Liveness for Unsupervised {
    fn arm(&mut self) {}
    fn alive(&mut self) -> bool {
        true
    }
}

/// The iceoryx2 nodes of one name: alive while one of those alive when the sequence was
/// accepted still is (a restarted commander is a new node and does not count).
pub struct NodeLiveness {
    name: String,
    ids: Vec<iceoryx2::identifiers::UniqueNodeId>,
}

impl NodeLiveness {
    /// Watches the nodes named `name`.
    pub fn new(name: &str) -> Self {
        NodeLiveness {
            name: name.to_string(),
            ids: Vec::new(),
        }
    }

    fn alive_ids(&self) -> Vec<iceoryx2::identifiers::UniqueNodeId> {
        let mut ids = Vec::new();
        let _ = Node::<runtime::Ipc>::list(Config::global_config(), |state| {
            if let NodeState::Alive(view) = &state
                && view
                    .details()
                    .as_ref()
                    .is_some_and(|d| d.name().as_str() == self.name)
            {
                ids.push(*view.id());
            }
            CallbackProgression::Continue
        });
        ids
    }
}

impl Liveness for NodeLiveness {
    fn arm(&mut self) {
        self.ids = self.alive_ids();
        if self.ids.is_empty() {
            tracing::warn!(
                "no live node `{}` commands this sequence: it runs without commander supervision",
                self.name
            );
        }
    }
    fn alive(&mut self) -> bool {
        if self.ids.is_empty() {
            return true;
        }
        let now = self.alive_ids();
        self.ids.iter().any(|id| now.contains(id))
    }
}

/// The command side of the adapter (see the module docs), without the iceoryx2 ports, so
/// tests drive it with the control loop on a simulated clock.
pub struct Adapter {
    checker: Checker,
    assembler: Assembler,
    queues: CommandSide,
    liveness: Box<dyn Liveness + Send>,
    last_poll_ns: u64,
    /// A sequence was handed to the loop and not yet reported finished or stopped.
    supervising: bool,
    status: Option<Status>,
    refusal: Option<Refusal>,
    rejections: u32,
}

impl Adapter {
    /// The command side with its queue ends.
    pub fn new(checker: Checker, queues: CommandSide, liveness: Box<dyn Liveness + Send>) -> Self {
        Adapter {
            checker,
            assembler: Assembler::default(),
            queues,
            liveness,
            last_poll_ns: 0,
            supervising: false,
            status: None,
            refusal: None,
            rejections: 0,
        }
    }

    /// The latest status of the loop.
    pub fn status(&self) -> Option<&Status> {
        self.status.as_ref()
    }

    /// The last refusal.
    pub fn last_refusal(&self) -> Option<&Refusal> {
        self.refusal.as_ref()
    }

    /// Refusals since start.
    pub fn rejections(&self) -> u32 {
        self.rejections
    }

    fn refused(&mut self, r: Refusal) {
        tracing::warn!("refused: {r}");
        self.refusal = Some(r);
        self.rejections += 1;
    }

    fn send(&mut self, cmd: ToRt) -> bool {
        match self.queues.to_rt.push(cmd) {
            Ok(()) => true,
            Err(rtrb::PushError::Full(ToRt::Execute(s))) => {
                self.refused(Refusal::new(Rejection::Busy, s.id));
                false
            }
            Err(rtrb::PushError::Full(_)) => {
                tracing::error!("the control loop's request queue is full");
                false
            }
        }
    }

    /// One received ArmCommand at `now_ns`.
    pub fn on_command(&mut self, now_ns: u64, meta: &ArmCommandMeta, waypoints: &[JointWaypoint]) {
        let kind = match meta.kind() {
            Ok(k) => k,
            Err(_) => {
                return self.refused(
                    Refusal::new(Rejection::Malformed, meta.sequence)
                        .with_values(meta.kind as f64, 0.0),
                );
            }
        };
        match kind {
            CommandKind::EStop => {
                tracing::warn!("emergency stop requested");
                self.assembler = Assembler::default();
                self.send(ToRt::EStop);
            }
            CommandKind::Reset => {
                tracing::info!("reset requested");
                self.send(ToRt::Reset);
            }
            CommandKind::Hold => {
                tracing::info!("hold requested");
                self.send(ToRt::Hold);
            }
            CommandKind::Trajectory => self.on_trajectory(now_ns, meta, waypoints),
        }
    }

    fn on_trajectory(&mut self, now_ns: u64, meta: &ArmCommandMeta, waypoints: &[JointWaypoint]) {
        let mode = self.status.map(|s| s.mode);
        if mode == Some(ArmMode::Fault) {
            self.assembler = Assembler::default();
            return self.refused(Refusal::new(Rejection::DuringFault, meta.sequence));
        }
        let limits: [ArmLimits; 2] = *self.checker.limits();
        let out = self
            .assembler
            .push(now_ns, meta, waypoints, &limits, self.checker.settings());
        if let Some(r) = self.assembler.take_superseded() {
            self.refused(r);
        }
        match out {
            Assembled::Pending | Assembled::Ignored => {}
            Assembled::Refused(r) => self.refused(r),
            Assembled::Complete(commands) => {
                let Some(status) = self.status.filter(|s| s.mode != ArmMode::Idle) else {
                    return self.refused(Refusal::new(Rejection::NotReady, meta.sequence));
                };
                let measured: [JointVector; 2] = [status.measured[0].q, status.measured[1].q];
                // timed on the wall clock: `now_ns` is the simulated clock in offline runs
                let t0 = std::time::Instant::now();
                let checked = self.checker.build(&commands, &measured);
                let check_ms = t0.elapsed().as_secs_f64() * 1e3;
                match checked {
                    Ok(seq) => {
                        let (id, n, duration) = (seq.id, seq.commands, seq.end());
                        // to the loop first: who commands it is looked up after
                        if self.send(ToRt::Execute(Box::new(seq))) {
                            self.supervising = true;
                            self.liveness.arm();
                            self.last_poll_ns = now_ns;
                        }
                        tracing::info!(
                            sequence = id,
                            commands = n,
                            duration_s = duration,
                            check_ms,
                            "sequence checked, starting"
                        );
                    }
                    Err(r) => self.refused(r),
                }
            }
        }
    }

    /// Housekeeping at `now_ns`: a late sequence is refused; while a sequence runs, the
    /// commander's liveness goes to the loop every `liveness_poll_ms`.
    pub fn poll(&mut self, now_ns: u64) {
        if let Some(r) = self.assembler.expire(now_ns, self.checker.settings()) {
            self.refused(r);
        }
        let every = (self.checker.settings().liveness_poll_ms * 1e6) as u64;
        if self.supervising && now_ns.saturating_sub(self.last_poll_ns) >= every {
            self.last_poll_ns = now_ns;
            if self.liveness.alive() {
                self.send(ToRt::CommanderAlive);
            }
        }
    }

    /// Takes the loop's reports: logs events, frees retired sequences, and calls `publish`
    /// with each status.
    pub fn drain(&mut self, mut publish: impl FnMut(&Status, &Adapter)) {
        while let Ok(r) = self.queues.from_rt.pop() {
            match r {
                FromRt::Status(s) => {
                    self.status = Some(s);
                    publish(&s, self);
                }
                FromRt::Retired(s) => drop(s),
                FromRt::Event(e) => self.on_event(e),
            }
        }
    }

    fn on_event(&mut self, e: RtEvent) {
        match e {
            RtEvent::Mode {
                from, to, fault, ..
            } => {
                if to != ArmMode::Executing {
                    self.supervising = false;
                }
                if let Some(s) = &mut self.status {
                    s.mode = to;
                    s.fault = fault;
                }
                match to {
                    ArmMode::Holding | ArmMode::Fault => {
                        tracing::warn!("mode {} -> {} ({})", from.name(), to.name(), fault.name())
                    }
                    _ => tracing::info!("mode {} -> {}", from.name(), to.name()),
                }
            }
            RtEvent::Started { sequence, .. } => tracing::info!(sequence, "sequence started"),
            RtEvent::Finished { sequence, .. } => tracing::info!(sequence, "sequence finished"),
            RtEvent::Refused(r) => {
                self.supervising = false;
                self.refused(r)
            }
        }
    }

    /// JointState of `status` (with the last refusal) into `meta` and `arms` (2 elements).
    pub fn fill_state(
        &self,
        status: &Status,
        seq: u64,
        meta: &mut JointStateMeta,
        arms: &mut [ArmJointState],
    ) {
        let r = self.refusal.unwrap_or(Refusal::new(Rejection::None, 0));
        *meta = JointStateMeta {
            header: Header::new(seq, status.time_ns),
            mode: status.mode.into(),
            fault: status.fault.into(),
            step: status.step,
            rejection: r.reason.into(),
            rejected_arm: r.arm.map_or(u32::MAX, u32::from),
            rejected_joint: r.joint,
            sequence: status.sequence,
            rejected_sequence: r.sequence,
            sequence_time_s: status.sequence_time_s,
            rejection_values: r.values,
            sequences_done: status.sequences_done,
            rejections: self.rejections,
        };
        for (i, out) in arms.iter_mut().enumerate().take(2) {
            let m = &status.measured[i];
            *out = ArmJointState {
                arm: ArmId::ALL[i].into(),
                _reserved: 0,
                q: m.q,
                qd: m.qd,
                effort: m.effort,
                hand: m.hand,
            };
        }
    }
}

/// The backend the settings ask for.
pub fn backend(settings: &ArmSettings, model: &RobotModel) -> Result<Box<dyn Backend>, BoxError> {
    Ok(match settings.backend {
        BackendKind::Sim => Box::new(SimBackend::new(model.clone(), settings.sim)),
        BackendKind::Udp => Box::new(UdpBackend::open(
            &settings.udp.controller,
            &settings.udp.bind,
        )?),
    })
}

/// The robot model of the settings.
pub fn robot_model(
    settings: &ArmSettings,
    pipeline_file: &std::path::Path,
) -> Result<RobotModel, BoxError> {
    Ok(match settings.robot_file(pipeline_file) {
        Some(p) => RobotModel::from_toml_file(&p)?,
        None => RobotModel::default_herb(),
    })
}

/// The control core of the settings and model.
pub fn core(settings: &ArmSettings, model: &RobotModel) -> ControlCore {
    ControlCore::new(
        CoreConfig::from_settings(settings),
        [
            ArmLimits::of(model, robot::Side::Right),
            ArmLimits::of(model, robot::Side::Left),
        ],
    )
}

fn publish(tx: &Sender<JointState>, adapter: &Adapter, status: &Status, seq: u64) {
    let r = tx.publish(2, |meta, data| -> Result<(), std::convert::Infallible> {
        adapter.fill_state(status, seq, meta, data);
        Ok(())
    });
    if let Err(e) = r {
        tracing::warn!("JointState not published: {e}");
    }
}

/// Runs the process until SIGINT/SIGTERM.
pub fn run(ctx: &Context) -> Result<(), BoxError> {
    let settings: ArmSettings = ctx.settings()?;
    settings.validate()?;
    let model = robot_model(&settings, &ctx.config.file)?;
    let (inputs, outputs) = ctx.port_services(INPUTS, OUTPUTS)?;
    let rx = ctx.receiver::<shared_types::ArmCommand>(&inputs[0])?;
    let state = outputs[0]
        .clone()
        .ok_or("the arm's `state` output is not mapped")?;
    let tx = ctx.sender::<JointState>(&state)?;

    let (command_side, loop_side) = crate::rt::queues();
    let backend = backend(&settings, &model)?;
    tracing::info!(
        backend = backend.name(),
        rate_hz = settings.rate_hz,
        watchdog_ms = settings.watchdog_ms,
        "arm adapter starting"
    );
    let lp = RtLoop::new(
        core(&settings, &model),
        backend,
        loop_side,
        settings.publish_divisor,
    );
    let period = settings.period_ns();
    let thread = RtThread::spawn(lp, period, settings.realtime)?;
    let liveness: Box<dyn Liveness + Send> = if settings.commander.is_empty() {
        Box::new(Unsupervised)
    } else {
        Box::new(NodeLiveness::new(&settings.commander))
    };
    let mut adapter = Adapter::new(
        Checker::new(model, settings.clone()),
        command_side,
        liveness,
    );

    let waitset = WaitSetBuilder::new()
        .create::<runtime::Ipc>()
        .map_err(|e| format!("waitset: {e:?}"))?;
    let _on_command = waitset
        .attach_notification(rx.listener())
        .map_err(|e| format!("waitset: {e:?}"))?;
    // wake at least every publish period and every liveness poll
    let tick = Duration::from_nanos(
        (period * settings.publish_divisor as u64).min((settings.liveness_poll_ms * 1e6) as u64),
    );
    let _on_tick = waitset
        .attach_interval(tick)
        .map_err(|e| format!("waitset: {e:?}"))?;
    if settings.realtime.enabled {
        let prio = (settings.realtime.priority - 10).max(1);
        match crate::rt::raise_priority(prio) {
            Ok(()) => tracing::info!(priority = prio, "command side: SCHED_FIFO"),
            Err(e) => tracing::warn!("command side at normal priority ({e})"),
        }
    }
    ctx.notify_ready()?;

    let mut seq = 0u64;
    let mut failure: Option<BoxError> = None;
    let outcome = waitset.wait_and_process(|_| {
        if !thread.is_running() {
            failure = Some("the control loop stopped".into());
            return CallbackProgression::Stop;
        }
        rx.clear_events();
        loop {
            match rx.receive() {
                Ok(Some(s)) => {
                    adapter.on_command(monotonic_ns(), s.user_header(), s.payload());
                    // taken: a sender waiting for it (`regrasp-arm estop`) may go
                    rx.ack(s.user_header().header.seq);
                }
                Ok(None) => break,
                Err(e) => {
                    failure = Some(Box::new(e));
                    return CallbackProgression::Stop;
                }
            }
        }
        adapter.poll(monotonic_ns());
        adapter.drain(|status, a| {
            seq += 1;
            publish(&tx, a, status, seq);
        });
        CallbackProgression::Continue
    });
    let report = thread.stop();
    if let Some((_, r)) = &report {
        log_report(r);
    }
    if let Some(e) = failure {
        return Err(e);
    }
    outcome.map_err(|e| format!("waitset: {e:?}"))?;
    Ok(())
}

/// Logs the loop's counters and lateness.
pub fn log_report(r: &LoopReport) {
    tracing::info!(
        ticks = r.ticks,
        overruns = r.overruns,
        dropped_reports = r.dropped_reports,
        late_p50_us = r.lateness.quantile_us(0.5),
        late_p99_us = r.lateness.quantile_us(0.99),
        late_max_us = r.lateness.max_ns as f64 / 1000.0,
        sent = r.backend.sent,
        received = r.backend.received,
        corrupt = r.backend.corrupt,
        stale = r.backend.stale,
        "control loop ended"
    );
}
