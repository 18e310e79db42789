//! The control core: a pure, clock-injected state machine run once per control period.
//!
//! [`ControlCore::step`] takes the time (`CLOCK_MONOTONIC` ns, or a simulated clock in tests)
//! and the backend's feedback and returns the set-points of both arms. Requests come in through
//! [`ControlCore::command`]. Nothing here allocates, locks, logs or reads a clock: events and
//! retired sequences wait in fixed slots until the real-time shell moves them to its queues.
//!
//! Modes: `Idle` (no valid feedback yet, nothing commanded) → `Ready` (the arms hold where they
//! were measured) → `Executing` (a sequence runs) → back to `Ready` at its end, or `Holding`
//! (watchdog, hold request: the arms decelerate under their acceleration limits and hold) or
//! `Fault` (e-stop: the set-points stop where they are; only a reset leaves it).
//!
//! Every set-point, whatever the trajectory, moves each joint by at most its velocity limit
//! (plus the tolerance) and changes that step by at most `acceleration_margin` × its
//! acceleration limit per period, and stays within the joint limits.
//!
//! Time: the watchdogs and the sequence clock advance by the elapsed time, but by at most two
//! periods per call, so a stalled host (the whole process, this loop included) neither trips
//! the watchdogs on its own nor makes the set-points jump along the trajectory; a sequence then
//! resumes where it paused, both arms together.

use crate::safety::{ArmLimits, Refusal};
use crate::track::{DOF, Sequence};
use robot::JointVector;
use shared_types::{ArmFault, ArmId, ArmMode, Rejection};

/// Measured state of one arm and hand.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ArmFeedback {
    /// Positions (rad).
    pub q: JointVector,
    /// Velocities (rad/s).
    pub qd: JointVector,
    /// Torques (N m).
    pub effort: JointVector,
    /// Hand closure, 0 open .. 1 closed.
    pub hand: f64,
}

/// What the backend measured.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Feedback {
    /// Right, left.
    pub arms: [ArmFeedback; 2],
    /// When the measurement was taken (ns); a new value marks fresh feedback. 0: never.
    pub stamp_ns: u64,
}

impl Feedback {
    fn is_finite(&self) -> bool {
        self.arms.iter().all(|a| {
            a.hand.is_finite()
                && a.q
                    .iter()
                    .chain(&a.qd)
                    .chain(&a.effort)
                    .all(|v| v.is_finite())
        })
    }
}

/// The commanded state of one arm and hand.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ArmSetpoint {
    /// Positions (rad).
    pub q: JointVector,
    /// Velocities (rad/s).
    pub qd: JointVector,
    /// Hand command, 0 open .. 1 closed.
    pub hand: f64,
}

/// The set-points of both arms.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Setpoints {
    /// Right, left.
    pub arms: [ArmSetpoint; 2],
    /// False in `Idle` (nothing is commanded yet): a backend then leaves the arms alone.
    pub enabled: bool,
}

/// A request to the control loop.
#[derive(Debug)]
pub enum ToRt {
    /// Run a checked sequence (it is refused unless the loop is `Ready` or `Holding` at rest
    /// and each track starts where its arm is).
    Execute(Box<Sequence>),
    /// Emergency stop.
    EStop,
    /// Leave `Fault` or `Holding` for `Ready`.
    Reset,
    /// Stop the running sequence and hold.
    Hold,
    /// The commander of the running sequence is alive.
    CommanderAlive,
}

/// Something the control loop reports.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RtEvent {
    /// The mode changed.
    Mode {
        /// Before.
        from: ArmMode,
        /// After.
        to: ArmMode,
        /// Why it holds or faulted.
        fault: ArmFault,
        /// When (ns).
        at_ns: u64,
    },
    /// A sequence started.
    Started {
        /// Its id.
        sequence: u64,
        /// When (ns).
        at_ns: u64,
    },
    /// A sequence ran to its end.
    Finished {
        /// Its id.
        sequence: u64,
        /// When (ns).
        at_ns: u64,
    },
    /// A sequence was refused at its start.
    Refused(Refusal),
}

/// The loop's state, for JointState.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Status {
    /// Time of the step (ns).
    pub time_ns: u64,
    /// The mode.
    pub mode: ArmMode,
    /// Why it holds or faulted.
    pub fault: ArmFault,
    /// The sequence executed (or last executed), 0: none.
    pub sequence: u64,
    /// Step of the segment being executed, 0: none.
    pub step: u32,
    /// Seconds into the sequence.
    pub sequence_time_s: f64,
    /// Sequences run to their end.
    pub sequences_done: u32,
    /// The latest valid feedback.
    pub measured: [ArmFeedback; 2],
    /// The set-points.
    pub setpoints: [ArmSetpoint; 2],
    /// Steps run.
    pub ticks: u64,
}

/// The constants of the core.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CoreConfig {
    /// Control period (ns).
    pub period_ns: u64,
    /// Watchdog time (ns).
    pub watchdog_ns: u64,
    /// A sequence must start this close to the measured joints (rad).
    pub start_tolerance_rad: f64,
    /// Set-point accelerations are clamped to this multiple of the limits.
    pub acceleration_margin: f64,
    /// Velocities may exceed the limits by this fraction.
    pub velocity_tolerance: f64,
    /// Whether a running sequence needs a live commander ([`ToRt::CommanderAlive`]).
    pub supervise_commander: bool,
    /// A running sequence holds when no [`ToRt::CommanderAlive`] came for this long (ns): the
    /// watchdog time less the liveness poll, so the arms hold within the watchdog time of the
    /// commander's death.
    pub commander_timeout_ns: u64,
}

impl CoreConfig {
    /// The core's constants from the process settings.
    pub fn from_settings(s: &crate::settings::ArmSettings) -> Self {
        CoreConfig {
            period_ns: s.period_ns(),
            watchdog_ns: s.watchdog_ns(),
            start_tolerance_rad: s.start_tolerance_rad,
            acceleration_margin: s.acceleration_margin,
            velocity_tolerance: s.velocity_tolerance,
            supervise_commander: !s.commander.is_empty(),
            commander_timeout_ns: s
                .watchdog_ns()
                .saturating_sub((s.liveness_poll_ms * 1e6) as u64)
                .max(s.period_ns()),
        }
    }
}

const EVENT_SLOTS: usize = 8;
const RETIRED_SLOTS: usize = 4;
/// Below this per-period step (rad) a joint counts as at rest.
const AT_REST: f64 = 1e-9;

/// The control core (see the module docs).
pub struct ControlCore {
    cfg: CoreConfig,
    limits: [ArmLimits; 2],
    mode: ArmMode,
    fault: ArmFault,
    sp: [ArmSetpoint; 2],
    /// Per arm, the last per-period position step of the set-points.
    dq: [JointVector; 2],
    feedback: Feedback,
    feedback_age_ns: u64,
    commander_age_ns: u64,
    last_now: Option<u64>,
    active: Option<Box<Sequence>>,
    sequence_time_s: f64,
    cursors: [usize; 2],
    sequence: u64,
    step: u32,
    sequences_done: u32,
    ticks: u64,
    events: [Option<RtEvent>; EVENT_SLOTS],
    retired: [Option<Box<Sequence>>; RETIRED_SLOTS],
}

impl ControlCore {
    /// A core in `Idle`.
    pub fn new(cfg: CoreConfig, limits: [ArmLimits; 2]) -> Self {
        ControlCore {
            cfg,
            limits,
            mode: ArmMode::Idle,
            fault: ArmFault::None,
            sp: Default::default(),
            dq: [[0.0; DOF]; 2],
            feedback: Feedback::default(),
            feedback_age_ns: 0,
            commander_age_ns: 0,
            last_now: None,
            active: None,
            sequence_time_s: 0.0,
            cursors: [0; 2],
            sequence: 0,
            step: 0,
            sequences_done: 0,
            ticks: 0,
            events: [None; EVENT_SLOTS],
            retired: Default::default(),
        }
    }

    /// The mode.
    pub fn mode(&self) -> ArmMode {
        self.mode
    }

    /// Why it holds or faulted.
    pub fn fault(&self) -> ArmFault {
        self.fault
    }

    /// The current set-points.
    pub fn setpoints(&self) -> Setpoints {
        Setpoints {
            arms: self.sp,
            enabled: self.mode != ArmMode::Idle,
        }
    }

    /// The state for JointState at `now_ns`.
    pub fn status(&self, now_ns: u64) -> Status {
        Status {
            time_ns: now_ns,
            mode: self.mode,
            fault: self.fault,
            sequence: self.sequence,
            step: self.step,
            sequence_time_s: self.sequence_time_s,
            sequences_done: self.sequences_done,
            measured: [self.feedback.arms[0], self.feedback.arms[1]],
            setpoints: self.sp,
            ticks: self.ticks,
        }
    }

    /// The oldest unreported event.
    pub fn pop_event(&mut self) -> Option<RtEvent> {
        let e = self.events[0].take();
        if e.is_some() {
            self.events.rotate_left(1);
        }
        e
    }

    /// A sequence the loop is done with (to be freed outside the loop).
    pub fn pop_retired(&mut self) -> Option<Box<Sequence>> {
        self.retired.iter_mut().find_map(Option::take)
    }

    fn emit(&mut self, e: RtEvent) {
        if let Some(slot) = self.events.iter_mut().find(|s| s.is_none()) {
            *slot = Some(e);
        } else {
            // full: the newest event replaces the oldest unreported one
            self.events.rotate_left(1);
            self.events[EVENT_SLOTS - 1] = Some(e);
        }
    }

    fn retire(&mut self, s: Box<Sequence>) {
        match self.retired.iter_mut().find(|s| s.is_none()) {
            Some(slot) => *slot = Some(s),
            // every slot taken (the shell did not drain them): freed here, the one case of a
            // deallocation in the loop
            None => drop(s),
        }
    }

    fn set_mode(&mut self, now_ns: u64, to: ArmMode, fault: ArmFault) {
        if self.mode == to && self.fault == fault {
            return;
        }
        let from = self.mode;
        self.mode = to;
        self.fault = fault;
        self.emit(RtEvent::Mode {
            from,
            to,
            fault,
            at_ns: now_ns,
        });
    }

    fn abort(&mut self) {
        if let Some(s) = self.active.take() {
            self.retire(s);
        }
    }

    fn at_rest(&self) -> bool {
        self.dq.iter().flatten().all(|d| d.abs() < AT_REST)
    }

    fn refuse(
        &mut self,
        s: Box<Sequence>,
        reason: Rejection,
        arm: Option<ArmId>,
        joint: u32,
        values: [f64; 2],
    ) {
        self.emit(RtEvent::Refused(Refusal {
            reason,
            sequence: s.id,
            arm,
            joint,
            values,
        }));
        self.retire(s);
    }

    /// Takes one request at `now_ns`.
    pub fn command(&mut self, now_ns: u64, cmd: ToRt) {
        match cmd {
            ToRt::Execute(s) => self.execute(now_ns, s),
            ToRt::EStop => {
                self.abort();
                self.dq = [[0.0; DOF]; 2];
                for sp in &mut self.sp {
                    sp.qd = [0.0; DOF];
                }
                self.set_mode(now_ns, ArmMode::Fault, ArmFault::EStop);
            }
            ToRt::Reset => {
                if matches!(self.mode, ArmMode::Fault | ArmMode::Holding) {
                    self.abort();
                    // hold where the arms are stopping: from rest at the present set-points
                    self.dq = [[0.0; DOF]; 2];
                    let to = if self.feedback_age_ns <= self.cfg.watchdog_ns
                        && self.feedback.stamp_ns != 0
                    {
                        ArmMode::Ready
                    } else {
                        ArmMode::Idle
                    };
                    self.set_mode(now_ns, to, ArmFault::None);
                }
            }
            ToRt::Hold => {
                if self.mode == ArmMode::Executing {
                    self.abort();
                    self.set_mode(now_ns, ArmMode::Holding, ArmFault::HoldRequested);
                }
            }
            ToRt::CommanderAlive => self.commander_age_ns = 0,
        }
    }

    fn execute(&mut self, now_ns: u64, s: Box<Sequence>) {
        let reason = match self.mode {
            ArmMode::Fault => Some(Rejection::DuringFault),
            ArmMode::Idle => Some(Rejection::NotReady),
            _ if self.feedback_age_ns > self.cfg.watchdog_ns => Some(Rejection::NotReady),
            ArmMode::Executing => Some(Rejection::Busy),
            ArmMode::Ready | ArmMode::Holding if !self.at_rest() => Some(Rejection::Busy),
            ArmMode::Ready | ArmMode::Holding => None,
        };
        if let Some(r) = reason {
            return self.refuse(s, r, None, 0, [0.0; 2]);
        }
        for i in 0..2 {
            let Some(t) = &s.tracks[i] else { continue };
            let Some(p) = t.points.first() else {
                return self.refuse(s, Rejection::Empty, Some(ArmId::ALL[i]), 0, [0.0; 2]);
            };
            let m = &self.feedback.arms[i].q;
            for (j, (&want, &is)) in p.q.iter().zip(m).enumerate() {
                if (want - is).abs() > self.cfg.start_tolerance_rad {
                    let values = [want, is];
                    return self.refuse(
                        s,
                        Rejection::StartMismatch,
                        Some(ArmId::ALL[i]),
                        j as u32 + 1,
                        values,
                    );
                }
            }
        }
        self.sequence = s.id;
        self.sequence_time_s = 0.0;
        self.cursors = [0; 2];
        self.commander_age_ns = 0;
        self.active = Some(s);
        self.emit(RtEvent::Started {
            sequence: self.sequence,
            at_ns: now_ns,
        });
        self.set_mode(now_ns, ArmMode::Executing, ArmFault::None);
    }

    /// One control period at `now_ns` with the backend's latest `feedback`: the set-points.
    pub fn step(&mut self, now_ns: u64, feedback: &Feedback) -> Setpoints {
        self.ticks += 1;
        let period = self.cfg.period_ns;
        let dt_ns = match self.last_now {
            Some(t) => now_ns.saturating_sub(t).min(2 * period),
            None => period,
        };
        self.last_now = Some(now_ns);

        let fresh = feedback.stamp_ns != 0
            && feedback.stamp_ns != self.feedback.stamp_ns
            && feedback.is_finite();
        if fresh {
            self.feedback = *feedback;
            self.feedback_age_ns = 0;
        } else {
            self.feedback_age_ns = self.feedback_age_ns.saturating_add(dt_ns);
        }
        self.commander_age_ns = self.commander_age_ns.saturating_add(dt_ns);

        // mode changes
        match self.mode {
            ArmMode::Idle if fresh => {
                for i in 0..2 {
                    self.sp[i] = ArmSetpoint {
                        q: self.feedback.arms[i].q,
                        qd: [0.0; DOF],
                        hand: self.feedback.arms[i].hand.clamp(0.0, 1.0),
                    };
                }
                self.dq = [[0.0; DOF]; 2];
                self.set_mode(now_ns, ArmMode::Ready, ArmFault::None);
            }
            ArmMode::Ready | ArmMode::Executing if self.feedback_age_ns > self.cfg.watchdog_ns => {
                self.abort();
                self.set_mode(now_ns, ArmMode::Holding, ArmFault::FeedbackTimeout);
            }
            ArmMode::Executing
                if self.cfg.supervise_commander
                    && self.commander_age_ns > self.cfg.commander_timeout_ns =>
            {
                self.abort();
                self.set_mode(now_ns, ArmMode::Holding, ArmFault::StreamLost);
            }
            _ => {}
        }

        match self.mode {
            ArmMode::Idle => {}
            ArmMode::Fault => {
                self.dq = [[0.0; DOF]; 2];
                for sp in &mut self.sp {
                    sp.qd = [0.0; DOF];
                }
            }
            ArmMode::Ready | ArmMode::Holding => {
                for i in 0..2 {
                    let hold = self.sp[i].q;
                    let hand = self.sp[i].hand;
                    self.track(i, &hold, &[0.0; DOF], hand, true);
                }
            }
            ArmMode::Executing => self.execute_step(now_ns, dt_ns),
        }
        self.setpoints()
    }

    fn execute_step(&mut self, now_ns: u64, dt_ns: u64) {
        self.sequence_time_s += dt_ns as f64 * 1e-9;
        let t = self.sequence_time_s;
        let Some(s) = self.active.take() else {
            return;
        };
        let mut step = 0;
        for i in 0..2 {
            match &s.tracks[i] {
                Some(tr) => {
                    let (d, c) = tr.sample(t, self.cursors[i]);
                    self.cursors[i] = c;
                    step = step.max(d.step);
                    self.track(i, &d.q, &d.qd, d.hand, false);
                }
                None => {
                    let hold = self.sp[i].q;
                    let hand = self.sp[i].hand;
                    self.track(i, &hold, &[0.0; DOF], hand, true);
                }
            }
        }
        self.step = step;
        let done = t >= s.end() && self.at_rest() && {
            // the set-points reached the last waypoints
            s.tracks.iter().enumerate().all(|(i, tr)| {
                tr.as_ref().is_none_or(|tr| {
                    let last = tr.points[tr.points.len() - 1].q;
                    (0..DOF).all(|j| (self.sp[i].q[j] - last[j]).abs() < 1e-9)
                })
            })
        };
        if done {
            self.sequences_done += 1;
            let id = s.id;
            self.retire(s);
            self.emit(RtEvent::Finished {
                sequence: id,
                at_ns: now_ns,
            });
            self.set_mode(now_ns, ArmMode::Ready, ArmFault::None);
        } else {
            self.active = Some(s);
        }
    }

    /// Moves arm `i`'s set-points one period towards `target` (moving at `target_qd`) under
    /// the limits; with `stop`, decelerates to rest instead (the target is ignored).
    fn track(
        &mut self,
        i: usize,
        target: &JointVector,
        target_qd: &JointVector,
        hand: f64,
        stop: bool,
    ) {
        let dt = self.cfg.period_ns as f64 * 1e-9;
        let lim = &self.limits[i];
        let sp = &mut self.sp[i];
        for j in 0..DOF {
            // per-period bounds on the step and on its change
            let amax = lim.max_acceleration[j] * self.cfg.acceleration_margin * dt * dt;
            let vmax = lim.max_velocity[j] * (1.0 + self.cfg.velocity_tolerance) * dt;
            let prev = self.dq[i][j];
            let d = if stop {
                0.0f64.clamp(prev - amax, prev + amax)
            } else {
                let e = target[j] - sp.q[j];
                let mut d = e.clamp(prev - amax, prev + amax).clamp(-vmax, vmax);
                // Approach the target no faster than one can still brake to it: the step
                // relative to the target's own keeps within sqrt(2 a |e|). Tracking a feasible
                // trajectory, the relative step is of the order of `amax` and this never binds;
                // a target the set-points lag behind (one that asked too much acceleration)
                // is then reached without overshoot.
                let vt = target_qd[j] * dt;
                let rel = d - vt;
                let brake = (2.0 * amax * e.abs()).sqrt();
                if e.abs() > amax && rel * e > 0.0 && rel.abs() > brake {
                    d = (vt + brake * e.signum())
                        .clamp(prev - amax, prev + amax)
                        .clamp(-vmax, vmax);
                }
                d
            };
            let q = (sp.q[j] + d).clamp(lim.lower[j], lim.upper[j]);
            let d = q - sp.q[j];
            sp.q[j] = q;
            sp.qd[j] = d / dt;
            self.dq[i][j] = d;
        }
        if hand.is_finite() {
            sp.hand = hand.clamp(0.0, 1.0);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::track::{Track, TrackPoint};

    fn core() -> ControlCore {
        let m = robot::RobotModel::default_herb();
        let s = crate::settings::ArmSettings::default();
        ControlCore::new(
            CoreConfig::from_settings(&s),
            [
                ArmLimits::of(&m, robot::Side::Right),
                ArmLimits::of(&m, robot::Side::Left),
            ],
        )
    }

    fn feedback(stamp_ns: u64, q0: f64) -> Feedback {
        let mut f = Feedback {
            stamp_ns,
            ..Default::default()
        };
        f.arms[0].q[0] = q0;
        f
    }

    fn still(id: u64, q0: f64) -> Box<Sequence> {
        let mut p = TrackPoint {
            t: 0.0,
            q: [0.0; DOF],
            qd: [0.0; DOF],
            hand: 0.0,
            step: 1,
        };
        p.q[0] = q0;
        Box::new(Sequence {
            id,
            tracks: [Some(Track { points: vec![p] }), None],
            commands: 1,
        })
    }

    #[test]
    fn idle_until_feedback_then_ready_holding_the_measured_joints() {
        let mut c = core();
        let p = 2_000_000;
        assert!(!c.step(p, &Feedback::default()).enabled);
        c.command(p, ToRt::Execute(still(1, 0.0)));
        assert!(matches!(
            c.pop_event(),
            Some(RtEvent::Refused(Refusal {
                reason: Rejection::NotReady,
                ..
            }))
        ));
        assert!(
            c.pop_retired().is_some(),
            "the refused sequence goes back to be freed"
        );
        let sp = c.step(2 * p, &feedback(2 * p, 0.3));
        assert_eq!(c.mode(), ArmMode::Ready);
        assert!(sp.enabled);
        assert_eq!(sp.arms[0].q[0], 0.3);
        // a sequence that does not start there is refused; one that does runs and ends
        c.command(3 * p, ToRt::Execute(still(2, 0.0)));
        c.step(3 * p, &feedback(3 * p, 0.3));
        let events: Vec<_> = std::iter::from_fn(|| c.pop_event()).collect();
        assert!(events.iter().any(|e| matches!(
            e,
            RtEvent::Refused(Refusal {
                reason: Rejection::StartMismatch,
                joint: 1,
                ..
            })
        )));
        c.command(4 * p, ToRt::Execute(still(3, 0.3)));
        c.step(4 * p, &feedback(4 * p, 0.3));
        c.step(5 * p, &feedback(5 * p, 0.3));
        let events: Vec<_> = std::iter::from_fn(|| c.pop_event()).collect();
        assert!(
            events.contains(&RtEvent::Finished {
                sequence: 3,
                at_ns: 4 * p
            }),
            "{events:?}"
        );
        assert_eq!(c.mode(), ArmMode::Ready);
        assert_eq!(c.status(5 * p).sequences_done, 1);
    }
}
