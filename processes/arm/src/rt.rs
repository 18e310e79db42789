//! The real-time control thread: every period (500 Hz) it wakes at an absolute deadline
//! (`clock_nanosleep` on `CLOCK_MONOTONIC`, `TIMER_ABSTIME`), takes the requests from its rtrb
//! queue, reads the backend, runs the [`ControlCore`], writes the set-points, and pushes its
//! status (every `publish_divisor` periods), its events and the sequences it is done with into
//! the other queue. The loop body ([`RtLoop::tick`]) takes no lock, allocates nothing and logs
//! nothing (a test checks it with a counting allocator).
//!
//! [`setup_realtime`] asks for SCHED_FIFO, locks the process's memory and pins the thread;
//! what the host refuses is logged once, before the loop starts, and the loop runs anyway.

use crate::backend::{Backend, BackendCounters};
use crate::control::{ControlCore, RtEvent, Status, ToRt};
use crate::settings::RealtimeSettings;
use crate::track::Sequence;
use rtrb::{Consumer, Producer, RingBuffer};
use shared_types::clock::monotonic_ns;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// What the control thread sends back.
// The status travels by value: boxing it would allocate in the loop; the queue's slots are
// allocated once.
#[allow(clippy::large_enum_variant)]
#[derive(Debug)]
pub enum FromRt {
    /// The state, every `publish_divisor` periods.
    Status(Status),
    /// An event (mode change, start, end, refusal).
    Event(RtEvent),
    /// A sequence the loop is done with, to be freed here.
    Retired(Box<Sequence>),
}

/// Capacity of the request queue.
pub const TO_RT_CAPACITY: usize = 64;
/// Capacity of the report queue.
pub const FROM_RT_CAPACITY: usize = 1024;

/// The command side's ends of the two queues.
pub struct CommandSide {
    /// Requests to the loop.
    pub to_rt: Producer<ToRt>,
    /// Reports from the loop.
    pub from_rt: Consumer<FromRt>,
}

/// The loop's ends of the two queues.
pub struct LoopSide {
    /// Requests.
    pub to_rt: Consumer<ToRt>,
    /// Reports.
    pub from_rt: Producer<FromRt>,
}

/// Both queues, allocated once.
pub fn queues() -> (CommandSide, LoopSide) {
    let (ptx, prx) = RingBuffer::new(TO_RT_CAPACITY);
    let (rtx, rrx) = RingBuffer::new(FROM_RT_CAPACITY);
    (
        CommandSide {
            to_rt: ptx,
            from_rt: rrx,
        },
        LoopSide {
            to_rt: prx,
            from_rt: rtx,
        },
    )
}

/// Wake-up lateness histogram: 1 µs bins up to 1 ms, 100 µs bins up to 200 ms, then one
/// overflow bin. Fixed size, no allocation once built.
#[derive(Clone)]
pub struct Lateness {
    bins: Box<[u32; LATENESS_BINS]>,
    /// Samples.
    pub count: u64,
    /// Largest lateness (ns).
    pub max_ns: u64,
}

const FINE_BINS: usize = 1000;
const COARSE_BINS: usize = 1990;
const LATENESS_BINS: usize = FINE_BINS + COARSE_BINS + 1;

impl Default for Lateness {
    fn default() -> Self {
        Lateness {
            bins: Box::new([0; LATENESS_BINS]),
            count: 0,
            max_ns: 0,
        }
    }
}

impl Lateness {
    /// Records one lateness (ns).
    pub fn record(&mut self, ns: u64) {
        let us = ns / 1000;
        let bin = if us < FINE_BINS as u64 {
            us as usize
        } else {
            (FINE_BINS + ((us - FINE_BINS as u64) / 100) as usize).min(LATENESS_BINS - 1)
        };
        self.bins[bin] += 1;
        self.count += 1;
        self.max_ns = self.max_ns.max(ns);
    }

    /// The samples of several histograms together.
    pub fn combine(parts: &[Lateness]) -> Lateness {
        let mut all = Lateness::default();
        for p in parts {
            for (a, b) in all.bins.iter_mut().zip(p.bins.iter()) {
                *a += b;
            }
            all.count += p.count;
            all.max_ns = all.max_ns.max(p.max_ns);
        }
        all
    }

    /// The `p`-quantile (0..1) in µs (the upper edge of its bin).
    pub fn quantile_us(&self, p: f64) -> f64 {
        if self.count == 0 {
            return f64::NAN;
        }
        let want = ((self.count as f64) * p).ceil().max(1.0) as u64;
        let mut seen = 0u64;
        for (i, &n) in self.bins.iter().enumerate() {
            seen += n as u64;
            if seen >= want {
                return if i < FINE_BINS {
                    (i + 1) as f64
                } else {
                    (FINE_BINS + (i - FINE_BINS + 1) * 100) as f64
                };
            }
        }
        self.max_ns as f64 / 1000.0
    }
}

/// What the loop reports at its end.
#[derive(Clone)]
pub struct LoopReport {
    /// Periods run.
    pub ticks: u64,
    /// Periods whose deadline had already passed by a whole period (skipped ahead).
    pub overruns: u64,
    /// Reports that did not fit the queue.
    pub dropped_reports: u64,
    /// Wake-up lateness.
    pub lateness: Lateness,
    /// The backend's counters.
    pub backend: BackendCounters,
}

/// The control loop: the core, the backend, the loop's queue ends.
pub struct RtLoop<B: Backend> {
    /// The core.
    pub core: ControlCore,
    /// The backend.
    pub backend: B,
    queues: LoopSide,
    divisor: u64,
    ticks: u64,
    /// A retired sequence that did not fit the queue yet.
    held_back: Option<Box<Sequence>>,
    dropped_reports: u64,
}

impl<B: Backend> RtLoop<B> {
    /// A loop publishing its status every `divisor` periods.
    pub fn new(core: ControlCore, backend: B, queues: LoopSide, divisor: u32) -> Self {
        RtLoop {
            core,
            backend,
            queues,
            divisor: divisor.max(1) as u64,
            ticks: 0,
            held_back: None,
            dropped_reports: 0,
        }
    }

    /// One period at `now_ns`: requests, feedback, core, set-points, reports. No lock, no
    /// allocation, no log.
    pub fn tick(&mut self, now_ns: u64) {
        while let Ok(cmd) = self.queues.to_rt.pop() {
            self.core.command(now_ns, cmd);
        }
        let feedback = self.backend.read(now_ns);
        let setpoints = self.core.step(now_ns, &feedback);
        self.backend.write(now_ns, &setpoints);
        self.ticks += 1;

        while let Some(e) = self.core.pop_event() {
            if self.queues.from_rt.push(FromRt::Event(e)).is_err() {
                self.dropped_reports += 1;
            }
        }
        if let Some(s) = self.held_back.take()
            && let Err(rtrb::PushError::Full(FromRt::Retired(s))) =
                self.queues.from_rt.push(FromRt::Retired(s))
        {
            self.held_back = Some(s);
        }
        while self.held_back.is_none()
            && let Some(s) = self.core.pop_retired()
        {
            if let Err(rtrb::PushError::Full(FromRt::Retired(s))) =
                self.queues.from_rt.push(FromRt::Retired(s))
            {
                self.held_back = Some(s);
            }
        }
        if self.ticks.is_multiple_of(self.divisor)
            && self
                .queues
                .from_rt
                .push(FromRt::Status(self.core.status(now_ns)))
                .is_err()
        {
            self.dropped_reports += 1;
        }
    }

    /// Runs at `period_ns` from the next period boundary until `stop` is set; returns the
    /// counters and the wake-up lateness.
    pub fn run(mut self, period_ns: u64, stop: &AtomicBool) -> (Self, LoopReport) {
        let mut lateness = Lateness::default();
        let mut overruns = 0;
        let mut next = monotonic_ns() + period_ns;
        while !stop.load(Ordering::Relaxed) {
            sleep_until(next);
            let now = monotonic_ns();
            lateness.record(now.saturating_sub(next));
            self.tick(now);
            next += period_ns;
            if now > next {
                // missed whole periods (a stalled host): resume at the next boundary
                overruns += 1;
                next += (now - next).div_ceil(period_ns) * period_ns;
            }
        }
        let report = LoopReport {
            ticks: self.ticks,
            overruns,
            dropped_reports: self.dropped_reports,
            lateness,
            backend: self.backend.counters(),
        };
        (self, report)
    }
}

/// Sleeps until `CLOCK_MONOTONIC` reaches `deadline_ns`.
pub fn sleep_until(deadline_ns: u64) {
    let ts = libc::timespec {
        tv_sec: (deadline_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (deadline_ns % 1_000_000_000) as libc::c_long,
    };
    loop {
        // SAFETY: `ts` is a valid timespec; with TIMER_ABSTIME the remaining-time pointer is
        // not used and may be null.
        let r = unsafe {
            libc::clock_nanosleep(
                libc::CLOCK_MONOTONIC,
                libc::TIMER_ABSTIME,
                &ts,
                std::ptr::null_mut(),
            )
        };
        if r != libc::EINTR {
            return;
        }
    }
}

/// What the host granted the control thread.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RealtimeOutcome {
    /// SCHED_FIFO at the configured priority.
    pub fifo: Result<(), String>,
    /// mlockall(MCL_CURRENT | MCL_FUTURE).
    pub locked: Result<(), String>,
    /// Pinned to the configured core (Ok also when not asked).
    pub pinned: Result<(), String>,
}

fn os_error(what: &str, code: i32) -> String {
    format!("{what}: {}", std::io::Error::from_raw_os_error(code))
}

/// Asks for real-time scheduling of the calling thread (see the module docs).
pub fn setup_realtime(s: &RealtimeSettings) -> RealtimeOutcome {
    if !s.enabled {
        let off = Err("disabled (realtime.enabled = false)".to_string());
        return RealtimeOutcome {
            fifo: off.clone(),
            locked: off.clone(),
            pinned: off,
        };
    }
    let param = libc::sched_param {
        sched_priority: s.priority,
    };
    // SAFETY: plain FFI calls on the calling thread with valid arguments.
    let fifo =
        unsafe { libc::pthread_setschedparam(libc::pthread_self(), libc::SCHED_FIFO, &param) };
    let fifo = if fifo == 0 {
        Ok(())
    } else {
        Err(os_error("SCHED_FIFO", fifo))
    };
    // SAFETY: mlockall takes flags only.
    let locked = if unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) } == 0 {
        Ok(())
    } else {
        Err(format!("mlockall: {}", std::io::Error::last_os_error()))
    };
    let pinned = if s.cpu < 0 {
        Ok(())
    } else {
        // SAFETY: a zeroed cpu_set_t is a valid empty set; CPU_SET writes within it for
        // indices below CPU_SETSIZE (checked), sched_setaffinity reads `size_of` bytes of it.
        unsafe {
            let mut set: libc::cpu_set_t = std::mem::zeroed();
            if (s.cpu as usize) < libc::CPU_SETSIZE as usize {
                libc::CPU_SET(s.cpu as usize, &mut set);
                if libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set) == 0 {
                    Ok(())
                } else {
                    Err(format!(
                        "pinning to core {}: {}",
                        s.cpu,
                        std::io::Error::last_os_error()
                    ))
                }
            } else {
                Err(format!("core {} is beyond CPU_SETSIZE", s.cpu))
            }
        }
    };
    // touch a stack reserve so the loop does not fault pages in
    let mut reserve = [0u8; 64 * 1024];
    std::hint::black_box(&mut reserve);
    RealtimeOutcome {
        fifo,
        locked,
        pinned,
    }
}

/// Puts the calling thread (the command side) on SCHED_FIFO at `priority`, below the control
/// thread, so a busy host does not starve the commander's liveness reports; the error says
/// why not.
pub fn raise_priority(priority: i32) -> Result<(), String> {
    let param = libc::sched_param {
        sched_priority: priority.clamp(1, 99),
    };
    // SAFETY: a plain FFI call on the calling thread with a valid parameter.
    let r = unsafe { libc::pthread_setschedparam(libc::pthread_self(), libc::SCHED_FIFO, &param) };
    if r == 0 {
        Ok(())
    } else {
        Err(os_error("SCHED_FIFO", r))
    }
}

/// Logs what [`setup_realtime`] got, one line.
pub fn log_realtime(o: &RealtimeOutcome, s: &RealtimeSettings) {
    if !s.enabled {
        tracing::info!("control thread: real-time scheduling off (realtime.enabled = false)");
        return;
    }
    match (&o.fifo, &o.locked, &o.pinned) {
        (Ok(()), Ok(()), Ok(())) => tracing::info!(
            priority = s.priority,
            cpu = s.cpu,
            "control thread: SCHED_FIFO, memory locked, pinned"
        ),
        _ => {
            let mut missing = Vec::new();
            for r in [&o.fifo, &o.locked, &o.pinned] {
                if let Err(e) = r {
                    missing.push(e.as_str());
                }
            }
            tracing::warn!(
                "control thread without full real-time scheduling ({}); running at normal priority where refused",
                missing.join("; ")
            );
        }
    }
}

/// A running control thread.
pub struct RtThread<B: Backend + 'static> {
    stop: Arc<AtomicBool>,
    handle: Option<std::thread::JoinHandle<(RtLoop<B>, LoopReport)>>,
}

impl<B: Backend + 'static> RtThread<B> {
    /// Starts the loop on a thread of its own, with the real-time setup `rt`.
    pub fn spawn(lp: RtLoop<B>, period_ns: u64, rt: RealtimeSettings) -> std::io::Result<Self> {
        let stop = Arc::new(AtomicBool::new(false));
        let flag = stop.clone();
        let handle = std::thread::Builder::new()
            .name("arm-control".into())
            .spawn(move || {
                let outcome = setup_realtime(&rt);
                log_realtime(&outcome, &rt);
                lp.run(period_ns, &flag)
            })?;
        Ok(RtThread {
            stop,
            handle: Some(handle),
        })
    }

    /// Whether the loop still runs (false once it ended or panicked).
    pub fn is_running(&self) -> bool {
        self.handle.as_ref().is_some_and(|h| !h.is_finished())
    }

    /// Stops the loop and returns it with its report (None if the thread panicked).
    pub fn stop(mut self) -> Option<(RtLoop<B>, LoopReport)> {
        self.stop.store(true, Ordering::Relaxed);
        self.handle.take().and_then(|h| h.join().ok())
    }
}

impl<B: Backend + 'static> Drop for RtThread<B> {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}
