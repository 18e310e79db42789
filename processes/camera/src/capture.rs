//! The capture threads and the latest-frame mailbox between them and the publisher.
//!
//! One thread per device waits for frames (bounded waits, so a stop is seen within 100 ms),
//! drops the ones the driver flagged, and puts each good frame into its eye's one-frame slot,
//! replacing a frame the publisher has not taken yet: a slow pipeline never makes the camera
//! queue up. A device that fails or sends nothing for `stall_timeout` is reported (log, state,
//! counters) and re-opened with back-off from `reopen_backoff` doubling to
//! `reopen_backoff_max`. The publisher side ([`Capture::next`]) takes the newest frame of each
//! eye, pairs two devices by timestamp, and refuses frames older than `max_age`.
//!
//! The frames' buffers circulate between the threads (slot → publisher → spare list →
//! device thread), so the steady state allocates nothing.

use crate::pairing::{Eye, Pairer};
use crate::source::{FrameSource, Opener, Poll, RawFrame, SourceError};
use shared_types::clock::monotonic_ns;
use std::sync::atomic::{AtomicBool, AtomicU8, AtomicU64, Ordering};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::Duration;

/// The longest single wait of a device thread, so it notices a stop.
const POLL: Duration = Duration::from_millis(100);

/// A device's state, as logs and the status show it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum DeviceState {
    /// Frames are coming.
    Streaming = 0,
    /// No frame for longer than the stall timeout, or the stream failed: closing.
    Stalled = 1,
    /// Waiting to re-open, or re-opening.
    Reopening = 2,
    /// Stopped on request.
    Stopped = 3,
}

impl DeviceState {
    fn from_u8(v: u8) -> DeviceState {
        match v {
            0 => DeviceState::Streaming,
            1 => DeviceState::Stalled,
            2 => DeviceState::Reopening,
            _ => DeviceState::Stopped,
        }
    }

    /// Lower-case name.
    pub fn name(self) -> &'static str {
        match self {
            DeviceState::Streaming => "streaming",
            DeviceState::Stalled => "stalled",
            DeviceState::Reopening => "reopening",
            DeviceState::Stopped => "stopped",
        }
    }
}

/// Counters of the whole capture, readable at any time.
#[derive(Debug, Default)]
pub struct Counters {
    /// Good frames the devices delivered.
    pub captured: AtomicU64,
    /// Frames (or pairs) handed to the publisher.
    pub delivered: AtomicU64,
    /// Frames replaced in their slot by a newer one before the publisher took them.
    pub overwritten: AtomicU64,
    /// Frames older than `max_age` when the publisher took them.
    pub stale: AtomicU64,
    /// Frames the driver flagged as corrupt, or that did not decode (counted by the caller
    /// through [`Capture::count_corrupt`]).
    pub corrupt: AtomicU64,
    /// Two devices: frames without a partner within the tolerance.
    pub unpaired: AtomicU64,
    /// Frames the driver dropped (gaps in its sequence numbers).
    pub driver_dropped: AtomicU64,
    /// Stalls and stream failures.
    pub failures: AtomicU64,
    /// Successful re-opens.
    pub reopens: AtomicU64,
}

/// A snapshot of [`Counters`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct CounterSnapshot {
    /// See [`Counters::captured`].
    pub captured: u64,
    /// See [`Counters::delivered`].
    pub delivered: u64,
    /// See [`Counters::overwritten`].
    pub overwritten: u64,
    /// See [`Counters::stale`].
    pub stale: u64,
    /// See [`Counters::corrupt`].
    pub corrupt: u64,
    /// See [`Counters::unpaired`].
    pub unpaired: u64,
    /// See [`Counters::driver_dropped`].
    pub driver_dropped: u64,
    /// See [`Counters::failures`].
    pub failures: u64,
    /// See [`Counters::reopens`].
    pub reopens: u64,
}

impl Counters {
    /// The current values.
    pub fn snapshot(&self) -> CounterSnapshot {
        let g = |a: &AtomicU64| a.load(Ordering::Relaxed);
        CounterSnapshot {
            captured: g(&self.captured),
            delivered: g(&self.delivered),
            overwritten: g(&self.overwritten),
            stale: g(&self.stale),
            corrupt: g(&self.corrupt),
            unpaired: g(&self.unpaired),
            driver_dropped: g(&self.driver_dropped),
            failures: g(&self.failures),
            reopens: g(&self.reopens),
        }
    }
}

fn bump(a: &AtomicU64) {
    a.fetch_add(1, Ordering::Relaxed);
}

/// Timing of the capture.
#[derive(Debug, Clone, Copy)]
pub struct Timing {
    /// No frame for this long: stalled, re-open.
    pub stall_timeout: Duration,
    /// Frames older than this when taken are stale.
    pub max_age: Duration,
    /// First wait before a re-open.
    pub reopen_backoff: Duration,
    /// Longest wait between re-opens.
    pub reopen_backoff_max: Duration,
    /// Two devices: largest timestamp difference of a pair.
    pub pair_tolerance: Duration,
}

#[derive(Default)]
struct Slots {
    /// The newest untaken frame of each eye.
    latest: [Option<RawFrame>; 2],
    /// Buffers to fill next.
    spare: Vec<RawFrame>,
}

struct Shared {
    slots: Mutex<Slots>,
    fresh: Condvar,
    stop: AtomicBool,
    state: [AtomicU8; 2],
    counters: Counters,
    last_error: Mutex<Option<String>>,
}

impl Shared {
    fn slots(&self) -> MutexGuard<'_, Slots> {
        // A poisoned lock only means a thread panicked while holding it; the frames are
        // still whole (every write is a swap).
        self.slots.lock().unwrap_or_else(|p| p.into_inner())
    }

    fn set_state(&self, eye: usize, s: DeviceState) {
        self.state[eye].store(s as u8, Ordering::Relaxed);
    }

    fn set_error(&self, e: String) {
        *self.last_error.lock().unwrap_or_else(|p| p.into_inner()) = Some(e);
    }
}

/// What [`Capture::next`] hands the publisher.
#[derive(Debug)]
pub enum Frames {
    /// One side-by-side frame.
    One(RawFrame),
    /// Two devices' frames, left first.
    Two(RawFrame, RawFrame),
}

impl Frames {
    /// The capture time of the frame, or of the earlier of a pair.
    pub fn timestamp_ns(&self) -> u64 {
        match self {
            Frames::One(f) => f.timestamp_ns,
            Frames::Two(l, r) => l.timestamp_ns.min(r.timestamp_ns),
        }
    }
}

/// The running capture: the device threads and the publisher's end of the mailbox.
pub struct Capture {
    shared: Arc<Shared>,
    threads: Vec<JoinHandle<()>>,
    devices: Vec<String>,
    pairer: Option<Pairer>,
    max_age_ns: u64,
}

impl Capture {
    /// Opens every device (left first) and starts their threads. A device that cannot be opened
    /// now is an error: at start-up a wrong configuration should fail loudly, not retry.
    pub fn start(
        mut openers: Vec<Box<dyn Opener>>,
        timing: Timing,
    ) -> Result<Capture, SourceError> {
        assert!(
            (1..=2).contains(&openers.len()),
            "one or two devices, not {}",
            openers.len()
        );
        let mut sources = Vec::with_capacity(openers.len());
        for o in openers.iter_mut() {
            sources.push(o.open()?);
        }
        let shared = Arc::new(Shared {
            slots: Mutex::new(Slots::default()),
            fresh: Condvar::new(),
            stop: AtomicBool::new(false),
            state: [AtomicU8::new(0), AtomicU8::new(0)],
            counters: Counters::default(),
            last_error: Mutex::new(None),
        });
        let devices: Vec<String> = openers.iter().map(|o| o.describe()).collect();
        let two = openers.len() == 2;
        let mut threads = Vec::new();
        for (eye, (opener, source)) in openers.into_iter().zip(sources).enumerate() {
            let shared = shared.clone();
            let name = format!("capture-{}", if eye == 0 { "left" } else { "right" });
            let t = std::thread::Builder::new()
                .name(name)
                .spawn(move || device_thread(eye, opener, source, &shared, timing))
                .map_err(|e| SourceError::Io {
                    device: devices[eye].clone().into(),
                    op: "spawn capture thread",
                    source: e,
                })?;
            threads.push(t);
        }
        Ok(Capture {
            shared,
            threads,
            devices,
            pairer: two.then(|| Pairer::new(timing.pair_tolerance.as_nanos() as u64)),
            max_age_ns: timing.max_age.as_nanos() as u64,
        })
    }

    /// Waits up to `timeout` for the newest frame (side-by-side) or pair (two devices) that is
    /// not stale. Give the frames back with [`Capture::recycle`].
    pub fn next(&mut self, timeout: Duration) -> Option<Frames> {
        let deadline = monotonic_ns() + timeout.as_nanos() as u64;
        let mut slots = self.shared.slots();
        loop {
            let now = monotonic_ns();
            // Take what the devices left, oldest eye first, refusing stale frames.
            let mut took = [None, None];
            let Slots { latest, spare } = &mut *slots;
            for (eye, slot) in latest.iter_mut().enumerate() {
                if let Some(f) = slot.take() {
                    if now.saturating_sub(f.timestamp_ns) > self.max_age_ns {
                        bump(&self.shared.counters.stale);
                        spare.push(f);
                    } else {
                        took[eye] = Some(f);
                    }
                }
            }
            match &mut self.pairer {
                None => {
                    if let Some(f) = took[0].take() {
                        bump(&self.shared.counters.delivered);
                        return Some(Frames::One(f));
                    }
                }
                Some(p) => {
                    let mut got = None;
                    for (eye, f) in [Eye::Left, Eye::Right].into_iter().zip(took) {
                        let Some(f) = f else { continue };
                        let offer = p.offer(eye, f);
                        for d in offer.dropped.into_iter().flatten() {
                            bump(&self.shared.counters.unpaired);
                            slots.spare.push(d);
                        }
                        if let Some((l, r)) = offer.pair {
                            got = Some(Frames::Two(l, r));
                        }
                    }
                    if got.is_some() {
                        bump(&self.shared.counters.delivered);
                        return got;
                    }
                }
            }
            let now = monotonic_ns();
            if now >= deadline || self.shared.stop.load(Ordering::Relaxed) {
                return None;
            }
            let (s, _) = self
                .shared
                .fresh
                .wait_timeout(slots, Duration::from_nanos(deadline - now))
                .unwrap_or_else(|p| p.into_inner());
            slots = s;
        }
    }

    /// Returns the frames' buffers to the device threads.
    pub fn recycle(&self, frames: Frames) {
        let mut slots = self.shared.slots();
        match frames {
            Frames::One(f) => slots.spare.push(f),
            Frames::Two(l, r) => {
                slots.spare.push(l);
                slots.spare.push(r);
            }
        }
    }

    /// Counts a frame that did not decode.
    pub fn count_corrupt(&self) {
        bump(&self.shared.counters.corrupt);
    }

    /// The counters.
    pub fn counters(&self) -> CounterSnapshot {
        self.shared.counters.snapshot()
    }

    /// Each device's state, left first.
    pub fn states(&self) -> Vec<DeviceState> {
        (0..self.devices.len())
            .map(|i| DeviceState::from_u8(self.shared.state[i].load(Ordering::Relaxed)))
            .collect()
    }

    /// The devices, left first.
    pub fn devices(&self) -> &[String] {
        &self.devices
    }

    /// The last failure a device thread reported.
    pub fn last_error(&self) -> Option<String> {
        self.shared
            .last_error
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .clone()
    }

    /// Stops the threads and closes the devices.
    pub fn stop(mut self) {
        self.halt();
    }

    fn halt(&mut self) {
        self.shared.stop.store(true, Ordering::Relaxed);
        self.shared.fresh.notify_all();
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}

impl Drop for Capture {
    fn drop(&mut self) {
        self.halt();
    }
}

/// Sleeps `d` in steps, returning early (false) on a stop.
fn sleep_unless_stopped(shared: &Shared, d: Duration) -> bool {
    let end = monotonic_ns() + d.as_nanos() as u64;
    loop {
        if shared.stop.load(Ordering::Relaxed) {
            return false;
        }
        let now = monotonic_ns();
        if now >= end {
            return true;
        }
        std::thread::sleep(Duration::from_nanos(end - now).min(POLL));
    }
}

fn device_thread(
    eye: usize,
    mut opener: Box<dyn Opener>,
    source: Box<dyn FrameSource>,
    shared: &Shared,
    timing: Timing,
) {
    let device = opener.describe();
    let mut source = Some(source);
    let mut buf = RawFrame::default();
    let mut last_frame_ns = monotonic_ns();
    let mut last_sequence: Option<u32> = None;
    while !shared.stop.load(Ordering::Relaxed) {
        let Some(src) = source.as_mut() else {
            // Re-open with back-off until it works or we are stopped.
            shared.set_state(eye, DeviceState::Reopening);
            let mut backoff = timing.reopen_backoff;
            let mut attempt = 0u32;
            loop {
                if !sleep_unless_stopped(shared, backoff) {
                    break;
                }
                attempt += 1;
                match opener.open() {
                    Ok(s) => {
                        tracing::info!(
                            "camera {device}: re-opened after {attempt} attempt(s); streaming"
                        );
                        bump(&shared.counters.reopens);
                        source = Some(s);
                        last_frame_ns = monotonic_ns();
                        last_sequence = None;
                        shared.set_state(eye, DeviceState::Streaming);
                        break;
                    }
                    Err(e) => {
                        // The first failure and then every tenth, so a long outage does not
                        // flood the log.
                        if attempt == 1 || attempt.is_multiple_of(10) {
                            tracing::warn!(
                                "camera {device}: re-open attempt {attempt} failed: {e}; next in {} ms",
                                (backoff * 2).min(timing.reopen_backoff_max).as_millis()
                            );
                        }
                        shared.set_error(e.to_string());
                        backoff = (backoff * 2).min(timing.reopen_backoff_max);
                    }
                }
            }
            continue;
        };
        let failure = match src.next_frame(&mut buf, POLL.min(timing.stall_timeout)) {
            Ok(Poll::Frame) if buf.corrupt => {
                bump(&shared.counters.corrupt);
                None
            }
            Ok(Poll::Frame) => {
                last_frame_ns = monotonic_ns();
                if let Some(prev) = last_sequence {
                    let gap = buf.sequence.wrapping_sub(prev).saturating_sub(1);
                    if gap > 0 && gap < 1 << 20 {
                        shared
                            .counters
                            .driver_dropped
                            .fetch_add(u64::from(gap), Ordering::Relaxed);
                    }
                }
                last_sequence = Some(buf.sequence);
                bump(&shared.counters.captured);
                let mut slots = shared.slots();
                let next = slots.spare.pop().unwrap_or_default();
                let frame = std::mem::replace(&mut buf, next);
                if let Some(old) = slots.latest[eye].replace(frame) {
                    bump(&shared.counters.overwritten);
                    slots.spare.push(old);
                }
                drop(slots);
                shared.fresh.notify_all();
                None
            }
            Ok(Poll::Timeout) => {
                let silent = Duration::from_nanos(monotonic_ns().saturating_sub(last_frame_ns));
                (silent >= timing.stall_timeout)
                    .then(|| format!("no frame for {} ms", silent.as_millis()))
            }
            Err(e) => Some(e.to_string()),
        };
        if let Some(why) = failure {
            tracing::warn!("camera {device}: {why}; closing and re-opening");
            shared.set_state(eye, DeviceState::Stalled);
            shared.set_error(format!("{device}: {why}"));
            bump(&shared.counters.failures);
            source = None;
        }
    }
    shared.set_state(eye, DeviceState::Stopped);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::source::{MemoryOpener, MemorySource, Scripted};

    fn timing() -> Timing {
        Timing {
            stall_timeout: Duration::from_millis(30),
            max_age: Duration::from_secs(10),
            reopen_backoff: Duration::from_millis(2),
            reopen_backoff_max: Duration::from_millis(8),
            pair_tolerance: Duration::from_millis(5),
        }
    }

    fn frame(byte: u8) -> Scripted {
        Scripted::FrameNow(vec![byte; 4])
    }

    /// Takes frames until `n` arrived or 5 s passed (the machine may stall; never a timing
    /// assertion, only a bound on waiting).
    fn take(c: &mut Capture, n: usize) -> Vec<u8> {
        let mut got = Vec::new();
        let end = monotonic_ns() + 5_000_000_000;
        while got.len() < n && monotonic_ns() < end {
            if let Some(f) = c.next(Duration::from_millis(50)) {
                if let Frames::One(f) = &f {
                    got.push(f.data[0]);
                }
                c.recycle(f);
            }
        }
        got
    }

    #[test]
    fn a_failed_device_is_reopened_with_back_off() {
        let first = MemorySource::new("cam", [frame(1), Scripted::Fail]);
        let second = MemorySource::new("cam", [frame(2)]);
        let opener = MemoryOpener::new("cam", [Some(first), None, None, Some(second)]);
        let attempts = opener.attempts.clone();
        let mut c = Capture::start(vec![Box::new(opener)], timing()).unwrap();
        assert_eq!(take(&mut c, 2), vec![1, 2]);
        let n = c.counters();
        assert_eq!((n.failures, n.reopens), (1, 1));
        assert_eq!(attempts.load(Ordering::Relaxed), 4);
        assert!(c.last_error().is_some_and(|e| e.contains("cam")));
        c.stop();
    }

    #[test]
    fn a_stall_is_reported_and_reopened() {
        // One frame, then silence longer than the stall timeout.
        let first = MemorySource::new("cam", [frame(1)]);
        let second = MemorySource::new("cam", [frame(2)]);
        let opener = MemoryOpener::new("cam", [Some(first), Some(second)]);
        let mut c = Capture::start(vec![Box::new(opener)], timing()).unwrap();
        assert_eq!(take(&mut c, 2), vec![1, 2]);
        assert!(c.counters().failures >= 1);
        c.stop();
    }

    #[test]
    fn corrupt_and_stale_frames_are_never_delivered() {
        let bad = RawFrame {
            data: vec![9; 4],
            corrupt: true,
            timestamp_ns: monotonic_ns(),
            ..RawFrame::default()
        };
        let stale = RawFrame {
            data: vec![8; 4],
            timestamp_ns: 1,
            ..RawFrame::default()
        };
        let src = MemorySource::new(
            "cam",
            [Scripted::Frame(bad), Scripted::Frame(stale), frame(3)],
        );
        let mut c = Capture::start(
            vec![Box::new(MemoryOpener::new("cam", [Some(src)]))],
            timing(),
        )
        .unwrap();
        assert_eq!(take(&mut c, 1), vec![3]);
        let n = c.counters();
        assert_eq!(n.corrupt, 1);
        // The stale frame is refused if it was still in its slot, or replaced by frame 3.
        assert_eq!(n.stale + n.overwritten, 1);
    }

    #[test]
    fn a_slow_consumer_gets_the_newest_frame() {
        let src = MemorySource::new("cam", (1..=5).map(frame));
        let mut c = Capture::start(
            vec![Box::new(MemoryOpener::new("cam", [Some(src)]))],
            timing(),
        )
        .unwrap();
        // Wait until all five were captured, then take: only the newest is there.
        let end = monotonic_ns() + 5_000_000_000;
        while c.counters().captured < 5 && monotonic_ns() < end {
            std::thread::sleep(Duration::from_millis(2));
        }
        assert_eq!(take(&mut c, 1), vec![5]);
        assert_eq!(c.counters().overwritten, 4);
    }

    #[test]
    fn two_devices_are_paired() {
        let at = |b: u8, t: u64| {
            Scripted::Frame(RawFrame {
                data: vec![b; 4],
                timestamp_ns: t,
                ..RawFrame::default()
            })
        };
        let t0 = monotonic_ns();
        let ms = 1_000_000;
        let left = MemorySource::new("left", [at(1, t0), at(3, t0 + 40 * ms)]);
        let right = MemorySource::new("right", [at(2, t0 + 2 * ms), at(4, t0 + 42 * ms)]);
        let mut c = Capture::start(
            vec![
                Box::new(MemoryOpener::new("left", [Some(left)])),
                Box::new(MemoryOpener::new("right", [Some(right)])),
            ],
            timing(),
        )
        .unwrap();
        let end = monotonic_ns() + 5_000_000_000;
        let mut pairs = Vec::new();
        while pairs.is_empty() && monotonic_ns() < end {
            if let Some(f) = c.next(Duration::from_millis(50)) {
                if let Frames::Two(l, r) = &f {
                    pairs.push((l.data[0], r.data[0]));
                }
                c.recycle(f);
            }
        }
        // Whichever frames the consumer saw, a delivered pair is always of matching times.
        assert!(pairs == vec![(1, 2)] || pairs == vec![(3, 4)], "{pairs:?}");
    }

    #[test]
    fn a_device_absent_at_start_up_is_an_error() {
        let e = Capture::start(
            vec![Box::new(MemoryOpener::new("/dev/video7", [None]))],
            timing(),
        )
        .err()
        .unwrap();
        assert!(e.to_string().contains("/dev/video7"), "{e}");
    }
}
