//! `regrasp replay`: recorded stereo pairs into the pipeline, with their original inter-frame
//! timing scaled by the rate (`--rate 0`: each frame as soon as the first stage took the last).

use crate::pacing::Pacer;
use anyhow::{Context as _, Result};
use iceoryx2::prelude::*;
use iceoryx2::waitset::WaitSetRunResult;
use recording::{FrameSource, StereoPair};
use runtime::config::PipelineConfig;
use runtime::{Ipc, Sender};
use shared_types::clock::monotonic_ns;
use shared_types::{Component, Header, Pose, ServiceNames, StereoFrame, StereoFrameMeta};
use std::path::PathBuf;
use std::time::Duration;

#[derive(Debug, Clone)]
pub struct ReplayOptions {
    pub source: PathBuf,
    /// Speed factor on the recorded timing; 0 = as fast as the first stage takes frames.
    pub rate: f64,
    pub looped: bool,
    /// Skip the first seconds of the recording.
    pub start_offset_s: f64,
    /// Start paused: a key (space/n/enter) or an event on `<prefix>/replay/step` sends one frame.
    pub paused: bool,
    /// Frame rate given to folder sources, which carry no timestamps.
    pub folder_fps: f64,
    /// Wait for this many subscribers before the first frame (default: 1 at rate 0, else 0).
    pub wait_subscribers: Option<usize>,
    /// Stop after this many frames.
    pub max_frames: Option<u64>,
    pub progress: bool,
    /// `torso <- camera` for sources that carry no pose (Middlebury, a bare `calib.txt`): the
    /// camera's mounted pose, so the clouds downstream really are in the torso frame.
    pub mounted_pose: Pose,
}

#[derive(Debug, Clone, Copy)]
pub struct ReplayReport {
    pub frames: u64,
    pub elapsed_s: f64,
    pub stopped_by_signal: bool,
}

enum Wait {
    Go,
    Stop,
}

/// A WaitSet built once per listener, so waiting per frame creates nothing.
fn event_waitset() -> Result<WaitSet<Ipc>> {
    WaitSetBuilder::new()
        .create::<Ipc>()
        .map_err(|e| anyhow::anyhow!("WaitSet: {e:?}"))
}

/// Waits on `ws` (to which `listener` is attached) for an event or a signal; `timeout` bounds
/// one wait. With `want`, only an event of that id counts. Returns whether a counting event came.
fn wait_event(
    ws: &WaitSet<Ipc>,
    listener: &iceoryx2::port::listener::Listener<Ipc>,
    timeout: Duration,
    want: Option<usize>,
) -> Result<(Wait, bool)> {
    let r = ws
        .wait_and_process_once_with_timeout(|_| CallbackProgression::Stop, timeout)
        .map_err(|e| anyhow::anyhow!("WaitSet: {e:?}"))?;
    let mut got = false;
    let _ = listener.try_wait(|e| got |= want.is_none_or(|w| e.id.as_value() == w));
    Ok(match r {
        WaitSetRunResult::TerminationRequest | WaitSetRunResult::Interrupt => (Wait::Stop, false),
        _ => (Wait::Go, got),
    })
}

/// Sleeps until monotonic `due_ns`, waking early on SIGINT/SIGTERM.
fn sleep_until(node: &Node<Ipc>, due_ns: u64) -> Wait {
    let now = monotonic_ns();
    let d = Duration::from_nanos(due_ns.saturating_sub(now));
    match node.wait(d) {
        Ok(()) => Wait::Go,
        Err(_) => Wait::Stop,
    }
}

/// Key presses while paused become step events (space, n, enter) or a stop (q, Ctrl-C).
fn spawn_keyboard(step_service: String) {
    use std::io::IsTerminal;
    if !std::io::stdin().is_terminal() {
        return;
    }
    std::thread::spawn(move || {
        let Ok(node) = NodeBuilder::new()
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<Ipc>()
        else {
            return;
        };
        let Ok(name) = ServiceName::new(&step_service) else {
            return;
        };
        let Ok(svc) = node.service_builder(&name).event().open_or_create() else {
            return;
        };
        let Ok(notifier) = svc.notifier_builder().create() else {
            return;
        };
        let _ = crossterm::terminal::enable_raw_mode();
        loop {
            use crossterm::event::{Event, KeyCode, KeyModifiers, read};
            match read() {
                Ok(Event::Key(k)) => match k.code {
                    KeyCode::Char(' ') | KeyCode::Char('n') | KeyCode::Enter => {
                        let _ = notifier.notify();
                    }
                    KeyCode::Char('q') => break,
                    KeyCode::Char('c') if k.modifiers.contains(KeyModifiers::CONTROL) => break,
                    _ => {}
                },
                Ok(_) => {}
                Err(_) => break,
            }
        }
        let _ = crossterm::terminal::disable_raw_mode();
        // SAFETY: raising a signal on our own process; iceoryx2's handler turns it into a stop.
        unsafe { libc_raise_sigint() };
    });
}

unsafe fn libc_raise_sigint() {
    unsafe extern "C" {
        fn raise(sig: i32) -> i32;
    }
    // SAFETY: raise(3) with a valid signal number has no memory-safety preconditions.
    unsafe { raise(2) };
}

/// Restores the terminal if the keyboard thread put it in raw mode.
struct TerminalGuard;
impl Drop for TerminalGuard {
    fn drop(&mut self) {
        let _ = crossterm::terminal::disable_raw_mode();
    }
}

fn check_size(pair: &StereoPair, cfg: &PipelineConfig, source: &str) -> Result<()> {
    pair.check().map_err(|m| anyhow::anyhow!("{source}: {m}"))?;
    if pair.width > cfg.frame.max_width || pair.height > cfg.frame.max_height {
        anyhow::bail!(
            "{source}: frame {} is {}x{}, larger than the configured maximum {}x{} ([frame] max_width/max_height in {})",
            pair.index,
            pair.width,
            pair.height,
            cfg.frame.max_width,
            cfg.frame.max_height,
            cfg.file.display()
        );
    }
    pair.calibration
        .validate()
        .map_err(|m| anyhow::anyhow!("{source}: frame {}: {m}", pair.index))?;
    Ok(())
}

fn publish(tx: &Sender<StereoFrame>, pair: &StereoPair, seq: u64, mounted: &Pose) -> Result<()> {
    let n = pair.image_len();
    let capture_ns = monotonic_ns();
    // SAFETY: the two eyes are copied over the whole payload (2n bytes, the pair checked to
    // hold n per eye) before anything reads it; no byte of an earlier frame is left.
    unsafe {
        tx.publish_overwriting(2 * n, |meta: &mut StereoFrameMeta, data: &mut [u8]| {
            data[..n].copy_from_slice(&pair.left);
            data[n..].copy_from_slice(&pair.right);
            let mut header = Header::new(seq, capture_ns);
            header.recorded_unix_ns = pair.time_ns;
            header.set_stamp(Component::Acquisition, capture_ns, monotonic_ns());
            *meta = StereoFrameMeta {
                header,
                width: pair.width,
                height: pair.height,
                encoding: pair.encoding as u32,
                source_index: pair.index as u32,
                calibration: pair.calibration,
                camera_to_torso: pair.camera_to_torso.unwrap_or(*mounted),
            };
            Ok::<(), std::convert::Infallible>(())
        })
    }?
    .map_err(|e| match e {})?;
    Ok(())
}

/// How far the timeline moves from one pass's first frame to the next pass's: the pass's span
/// plus its mean frame period, so a loop keeps the recording's rhythm at the seam and nothing
/// drifts over many loops. A one-frame pass (a Middlebury folder, a one-message recording)
/// has no period of its own: it repeats at `fps` (`--fps`).
pub fn loop_period_ns(first_ns: u64, last_ns: u64, frames: u64, fps: f64) -> u64 {
    let span = last_ns.saturating_sub(first_ns);
    if frames >= 2 && span > 0 {
        span + span / (frames - 1)
    } else {
        (1e9 / fps.max(1e-3)) as u64
    }
}

/// Plays `opts.source` on `service` until it ends (or forever with `looped`), or a signal.
/// `on_ready` runs once the publisher exists (the launcher's readiness).
pub fn replay(
    node: &Node<Ipc>,
    cfg: &PipelineConfig,
    names: &ServiceNames,
    service: &str,
    opts: &ReplayOptions,
    on_ready: impl FnOnce() -> Result<()>,
) -> Result<ReplayReport> {
    anyhow::ensure!(
        opts.rate >= 0.0 && opts.rate.is_finite(),
        "--rate must be >= 0 (0 = as fast as the pipeline takes frames), got {}",
        opts.rate
    );
    anyhow::ensure!(
        opts.start_offset_s >= 0.0,
        "--start-offset must be >= 0 s, got {}",
        opts.start_offset_s
    );
    let source_name = opts.source.display().to_string();
    anyhow::ensure!(
        opts.folder_fps.is_finite() && opts.folder_fps > 0.0,
        "--fps must be > 0, got {}",
        opts.folder_fps
    );
    let mut source = FrameSource::open(&opts.source, opts.folder_fps)?;
    let tx: Sender<StereoFrame> = Sender::open(node, cfg, names, service)?;
    let step_name = ServiceName::new(&names.replay_step()).map_err(|e| anyhow::anyhow!("{e:?}"))?;
    let step_listener = node
        .service_builder(&step_name)
        .event()
        .open_or_create()
        .map_err(|e| anyhow::anyhow!("cannot open {}: {e:?}", names.replay_step()))?
        .listener_builder()
        .create()
        .map_err(|e| anyhow::anyhow!("cannot listen on {}: {e:?}", names.replay_step()))?;
    let step_ws = event_waitset()?;
    let _step_guard = step_ws
        .attach_notification(&step_listener)
        .map_err(|e| anyhow::anyhow!("WaitSet attach: {e:?}"))?;
    let ack_ws = event_waitset()?;
    let _ack_guard = ack_ws
        .attach_notification(tx.consumed_listener())
        .map_err(|e| anyhow::anyhow!("WaitSet attach: {e:?}"))?;
    let _terminal = TerminalGuard;
    if opts.paused {
        spawn_keyboard(names.replay_step());
        eprintln!(
            "replay paused: space/n/enter sends one frame, q quits (or `regrasp step --prefix {}`)",
            names.prefix()
        );
    }
    on_ready()?;
    tracing::info!(
        "replaying {} on `{}`",
        source.describe(),
        names.data(service)
    );

    let wait_subs = opts
        .wait_subscribers
        .unwrap_or(if opts.rate == 0.0 { 1 } else { 0 });
    let mut announced = false;
    while tx.subscriber_count() < wait_subs {
        if !announced {
            eprintln!(
                "replay: waiting for {wait_subs} subscriber(s) on `{}`",
                names.data(service)
            );
            announced = true;
        }
        if let Wait::Stop = sleep_until(node, monotonic_ns() + 10_000_000) {
            return Ok(ReplayReport {
                frames: 0,
                elapsed_s: 0.0,
                stopped_by_signal: true,
            });
        }
    }

    let bar = if opts.progress {
        let b = match source.len_hint() {
            Some(n) if !opts.looped => indicatif::ProgressBar::new(n as u64),
            _ => indicatif::ProgressBar::new_spinner(),
        };
        b.set_style(
            indicatif::ProgressStyle::with_template(
                "{spinner} replay [{elapsed_precise}] {bar:30} {pos}/{len} frames {per_sec}",
            )
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        Some(b)
    } else {
        None
    };

    let t0 = monotonic_ns();
    let mut pair = StereoPair::default();
    let mut seq: u64 = 0;
    let mut told_pose = false;
    let mut pacer: Option<Pacer> = None;
    // One timeline over all passes (see `loop_period_ns`): `loop_base` is where the current
    // pass's first played frame sits on it.
    let mut loop_base: u64 = 0;
    let offset_ns = (opts.start_offset_s * 1e9) as u64;
    let mut stopped = false;
    'outer: loop {
        // The source's first frame, and this pass's first and last played ones.
        let mut first_rec: Option<u64> = None;
        let mut pass: Option<(u64, u64)> = None;
        let mut pass_frames: u64 = 0;
        while source
            .next_into(&mut pair)
            .with_context(|| format!("after {seq} frame(s) were sent"))?
        {
            let first = *first_rec.get_or_insert(pair.time_ns);
            // Every pass starts at the offset, as `ros2 bag play --loop --start-offset` does.
            if pair.time_ns.saturating_sub(first) < offset_ns {
                continue;
            }
            check_size(&pair, cfg, &source_name)?;
            let (pass_first, _) = *pass.get_or_insert((pair.time_ns, pair.time_ns));
            pass = Some((pass_first, pair.time_ns));
            pass_frames += 1;
            let rec = loop_base + pair.time_ns.saturating_sub(pass_first);
            if opts.paused {
                loop {
                    match wait_event(&step_ws, &step_listener, Duration::from_millis(500), None)? {
                        (Wait::Stop, _) => {
                            stopped = true;
                            break 'outer;
                        }
                        (Wait::Go, true) => break,
                        (Wait::Go, false) => {}
                    }
                }
            } else {
                let p = *pacer.get_or_insert_with(|| Pacer::new(rec, monotonic_ns(), opts.rate));
                if let Some(due) = p.due(rec)
                    && let Wait::Stop = sleep_until(node, due)
                {
                    stopped = true;
                    break 'outer;
                }
            }
            // Clear stale acknowledgements, publish, and (rate 0) wait for this frame's.
            let _ = tx.consumed_listener().try_wait(|_| {});
            seq += 1;
            if pair.camera_to_torso.is_none() && !told_pose {
                told_pose = true;
                tracing::info!(
                    "the source has no camera pose: frames are placed at the camera's mounted pose"
                );
            }
            publish(&tx, &pair, seq, &opts.mounted_pose)?;
            if let Some(b) = &bar {
                b.inc(1);
            }
            if opts.rate == 0.0 && !opts.paused {
                let mut waited = 0;
                loop {
                    match wait_event(
                        &ack_ws,
                        tx.consumed_listener(),
                        Duration::from_secs(1),
                        Some(runtime::ports::ack_id(seq)),
                    )? {
                        (Wait::Stop, _) => {
                            stopped = true;
                            break 'outer;
                        }
                        (Wait::Go, true) => break,
                        (Wait::Go, false) => {
                            waited += 1;
                            if waited == 5 {
                                eprintln!(
                                    "replay: frame {seq} not taken after 5 s; is the first stage running on `{}`?",
                                    names.data(service)
                                );
                            }
                        }
                    }
                }
            }
            if opts.max_frames.is_some_and(|m| seq >= m) {
                break 'outer;
            }
            if node.wait(Duration::ZERO).is_err() {
                stopped = true;
                break 'outer;
            }
        }
        if !opts.looped {
            break;
        }
        anyhow::ensure!(
            pass_frames > 0,
            "{source_name}: nothing to loop over (no frame after the start offset)"
        );
        source = FrameSource::open(&opts.source, opts.folder_fps)?;
        let (pass_first, pass_last) = pass.unwrap_or_default();
        loop_base += loop_period_ns(pass_first, pass_last, pass_frames, opts.folder_fps);
    }
    if let Some(b) = bar {
        b.finish();
    }
    let elapsed_s = (monotonic_ns() - t0) as f64 / 1e9;
    Ok(ReplayReport {
        frames: seq,
        elapsed_s,
        stopped_by_signal: stopped,
    })
}

#[cfg(test)]
mod tests {
    use super::loop_period_ns;

    #[test]
    fn a_loop_keeps_the_recorded_rhythm_at_the_seam() {
        // 5 frames 100 ms apart: the next pass starts 100 ms after the last frame
        assert_eq!(
            loop_period_ns(1_000, 401_000_000 - 1_000_000 + 1_000, 5, 10.0),
            500_000_000
        );
        // many passes add up exactly: no drift
        let p = loop_period_ns(0, 400_000_000, 5, 10.0);
        assert_eq!((0..1000).map(|_| p).sum::<u64>(), 1000 * 500_000_000);
        // a one-frame source repeats at --fps instead of flat out
        assert_eq!(loop_period_ns(7, 7, 1, 4.0), 250_000_000);
        assert_eq!(loop_period_ns(7, 7, 3, 4.0), 250_000_000);
    }
}
