//! The publishing loop of the camera process: take the newest frame (or pair), rectify it into
//! a loaned StereoFrame, publish; count and log what was dropped, and say when the camera
//! stalls or comes back. The process binary is this loop behind the config and the devices.

use crate::assemble::Assembler;
use crate::capture::{Capture, CounterSnapshot, DeviceState};
use runtime::{PublishError, Sender};
use shared_types::clock::monotonic_ns;
use shared_types::{CameraState, CameraStatus, CameraStatusMeta, Header, StereoFrame};
use std::time::Duration;

/// How often the loop logs its counters.
pub const REPORT_EVERY: Duration = Duration::from_secs(10);

/// How often the status is published (and at every change of state).
pub const STATUS_EVERY: Duration = Duration::from_secs(1);

/// What the loop did, for the exit log and for tests.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct LiveReport {
    /// Frames published.
    pub published: u64,
    /// Frames that did not decode.
    pub corrupt: u64,
    /// The capture's counters at the end.
    pub counters: CounterSnapshot,
    /// Capture (buffer timestamp) to publish, ns, of every published frame (the last 4096).
    pub latency_ns: Vec<u64>,
}

/// Sequence numbers and latencies across calls.
#[derive(Debug, Default)]
pub struct Publisher {
    seq: u64,
    report: LiveReport,
    next_log_ns: u64,
    last_states: Vec<DeviceState>,
    last_corrupt_log_ns: u64,
    status_seq: u64,
    next_status_ns: u64,
    /// (time, published count) at the last status, for its rate.
    last_status: (u64, u64),
}

impl Publisher {
    /// A publisher starting at sequence 1.
    pub fn new() -> Publisher {
        Publisher::default()
    }

    /// Waits up to `timeout` for a frame and publishes it. Returns whether one was published.
    pub fn step(
        &mut self,
        capture: &mut Capture,
        assembler: &mut Assembler,
        tx: &Sender<StereoFrame>,
        timeout: Duration,
    ) -> Result<bool, PublishError> {
        let Some(frames) = capture.next(timeout) else {
            return Ok(false);
        };
        let capture_ns = frames.timestamp_ns();
        let seq = self.seq + 1;
        // SAFETY: `assemble` writes both rectified eyes whole (every output pixel of each map,
        // borders included, over the `payload_len()` bytes) or fails, and a failure drops the
        // loan unsent; nothing reads the payload before. This saves zeroing 1.8 MB a frame.
        let result = unsafe {
            tx.publish_overwriting(assembler.payload_len(), |meta, data| {
                assembler.assemble(&frames, data)?;
                *meta = assembler.meta(seq, capture_ns, monotonic_ns());
                Ok::<_, crate::decode::DecodeError>(())
            })
        };
        capture.recycle(frames);
        let now = monotonic_ns();
        let published = match result? {
            Ok(()) => {
                self.seq = seq;
                self.report.published += 1;
                let l = &mut self.report.latency_ns;
                if l.len() == 4096 {
                    l.remove(0);
                }
                l.push(now.saturating_sub(capture_ns));
                true
            }
            Err(e) => {
                capture.count_corrupt();
                self.report.corrupt += 1;
                // At most one line a second: a camera sending garbage must not flood the log.
                if now.saturating_sub(self.last_corrupt_log_ns) > 1_000_000_000 {
                    self.last_corrupt_log_ns = now;
                    tracing::warn!(
                        "camera: frame dropped: {e} ({} so far)",
                        self.report.corrupt
                    );
                }
                false
            }
        };
        if now >= self.next_log_ns {
            if self.next_log_ns != 0 {
                self.log(capture);
            }
            self.next_log_ns = now + REPORT_EVERY.as_nanos() as u64;
        }
        Ok(published)
    }

    /// Whether a device changed state since the last call.
    fn watch_states(&mut self, capture: &Capture) -> bool {
        let states = capture.states();
        if states == self.last_states {
            return false;
        }
        for (dev, s) in capture.devices().iter().zip(&states) {
            tracing::debug!("camera {dev}: {}", s.name());
        }
        self.last_states = states;
        true
    }

    /// Publishes the status when it is due or a device changed state. A failure to publish
    /// the status is logged, never fatal: frames matter more.
    pub fn status(&mut self, capture: &Capture, tx: &Sender<CameraStatus>) {
        let changed = self.watch_states(capture);
        let now = monotonic_ns();
        if !changed && now < self.next_status_ns {
            return;
        }
        self.next_status_ns = now + STATUS_EVERY.as_nanos() as u64;
        let meta = self.status_meta(capture, now);
        let error = capture.last_error().unwrap_or_default();
        let bytes = &error.as_bytes()[..error.len().min(tx.max_elements())];
        let r = tx.publish(bytes.len(), |m, data| {
            *m = meta;
            data.copy_from_slice(bytes);
            Ok::<_, std::convert::Infallible>(())
        });
        if let Err(e) = r {
            tracing::warn!("camera: status not published: {e}");
        }
    }

    /// The status as of `now`.
    pub fn status_meta(&mut self, capture: &Capture, now: u64) -> CameraStatusMeta {
        let c = capture.counters();
        let state = |s: &DeviceState| match s {
            DeviceState::Streaming => CameraState::Streaming,
            DeviceState::Stalled => CameraState::Stalled,
            DeviceState::Reopening => CameraState::Reopening,
            DeviceState::Stopped => CameraState::Stopped,
        };
        let states: Vec<CameraState> = capture.states().iter().map(state).collect();
        let (t0, n0) = self.last_status;
        let fps = if t0 > 0 && now > t0 {
            (self.report.published - n0) as f64 / ((now - t0) as f64 / 1e9)
        } else {
            0.0
        };
        self.last_status = (now, self.report.published);
        self.status_seq += 1;
        CameraStatusMeta {
            header: Header::new(self.status_seq, now),
            left_state: states.first().copied().unwrap_or_default() as u32,
            right_state: states.last().copied().unwrap_or_default() as u32,
            published: self.report.published,
            captured: c.captured,
            overwritten: c.overwritten,
            stale: c.stale,
            corrupt: c.corrupt,
            unpaired: c.unpaired,
            driver_dropped: c.driver_dropped,
            failures: c.failures,
            reopens: c.reopens,
            latency_p50_ns: percentile(&self.report.latency_ns, 0.5),
            latency_p99_ns: percentile(&self.report.latency_ns, 0.99),
            fps,
        }
    }

    /// Logs the counters (info) — every [`REPORT_EVERY`] from [`Publisher::step`].
    pub fn log(&self, capture: &Capture) {
        let c = capture.counters();
        let states: Vec<&str> = capture.states().iter().map(|s| s.name()).collect();
        tracing::info!(
            "camera {}: {} published, capture to publish p50 {:.2} ms; dropped: {} overwritten by newer, {} stale, {} corrupt, {} unpaired, {} by the driver; {} failure(s), {} re-open(s)",
            states.join("/"),
            self.report.published,
            percentile(&self.report.latency_ns, 0.5) as f64 / 1e6,
            c.overwritten,
            c.stale,
            c.corrupt,
            c.unpaired,
            c.driver_dropped,
            c.failures,
            c.reopens
        );
    }

    /// The frames published so far and their latencies.
    pub fn report(&self, capture: &Capture) -> LiveReport {
        LiveReport {
            counters: capture.counters(),
            ..self.report.clone()
        }
    }

    /// The last published sequence number.
    pub fn seq(&self) -> u64 {
        self.seq
    }
}

/// The `q`-quantile of `v` (0 when empty), by sorting a copy.
pub fn percentile(v: &[u64], q: f64) -> u64 {
    if v.is_empty() {
        return 0;
    }
    let mut s = v.to_vec();
    s.sort_unstable();
    s[((s.len() - 1) as f64 * q).round() as usize]
}
