//! `regrasp record`: live topics into an MCAP file (images and clouds with ROS 2 schemas that
//! Foxglove opens; the other messages and every header as JSON).

use crate::to_json;
use anyhow::Result;
use iceoryx2::port::listener::Listener;
use iceoryx2::prelude::*;
use iceoryx2::waitset::WaitSetRunResult;
use recording::mcap_write::{Compression, RecordingWriter};
use runtime::config::PipelineConfig;
use runtime::{Ipc, Receiver, Sample};
use shared_types::clock::{monotonic_ns, unix_ns};
use shared_types::*;
use std::path::PathBuf;
use std::time::Duration;

#[derive(Debug, Clone)]
pub struct RecordOptions {
    pub output: PathBuf,
    /// Services to record; all services of the config when empty.
    pub topics: Vec<String>,
    pub duration_s: Option<f64>,
    pub compression: Compression,
}

#[derive(Debug, Clone, Default)]
pub struct RecordReport {
    pub messages: u64,
    /// Per service: messages written, and sequence numbers missed (see [`SeqGaps`]).
    pub per_service: Vec<(String, u64, SeqGaps)>,
    pub elapsed_s: f64,
}

/// Sequence numbers a service's messages skipped while recording: messages the recorder
/// never saw (its queue overflowed, or the publisher dropped them). Each gap is logged and
/// written into the file as `/<service>/gap` (JSON: after, next, missing).
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct SeqGaps {
    pub gaps: u64,
    pub missing: u64,
    /// The first gap: (last sequence number before it, the next one seen).
    pub first: Option<(u64, u64)>,
}

/// What message `seq` is after the last one seen.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SeqStep {
    /// The first message, the next in order, or another message of the same frame (a plan's
    /// several arm commands carry its frame's number).
    InOrder,
    /// `missing` numbers were skipped.
    Gap { missing: u64 },
    /// Below the last one: the publisher started again (a replay restarted).
    Restart,
}

pub fn seq_step(last: Option<u64>, seq: u64) -> SeqStep {
    match last {
        None => SeqStep::InOrder,
        Some(l) if seq == l || seq == l + 1 => SeqStep::InOrder,
        Some(l) if seq > l + 1 => SeqStep::Gap {
            missing: seq - l - 1,
        },
        Some(_) => SeqStep::Restart,
    }
}

/// One subscribed service and how its messages become MCAP messages.
trait Tap {
    fn service(&self) -> &str;
    fn listener(&self) -> &Listener<Ipc>;
    /// Writes every buffered message; returns how many.
    fn drain(&self, w: &mut RecordingWriter) -> Result<u64>;
    fn gaps(&self) -> SeqGaps;
}

type WriteFn<T> = fn(&str, &Sample<T>, &mut RecordingWriter) -> recording::Result<()>;

struct TapOf<T: Topic> {
    rx: Receiver<T>,
    write: WriteFn<T>,
    /// The last sequence number seen, and the gaps so far (cells: the WaitSet guards borrow
    /// the receiver while draining).
    last_seq: std::cell::Cell<Option<u64>>,
    gaps: std::cell::RefCell<SeqGaps>,
}

impl<T: Topic> TapOf<T> {
    fn boxed(rx: Receiver<T>, write: WriteFn<T>) -> Box<dyn Tap> {
        Box::new(TapOf {
            rx,
            write,
            last_seq: Default::default(),
            gaps: Default::default(),
        })
    }

    /// Notes message `seq`; a gap is logged and written into the file.
    fn track(&self, seq: u64, w: &mut RecordingWriter) -> recording::Result<()> {
        let service = self.rx.service();
        let last = self.last_seq.replace(Some(seq));
        match seq_step(last, seq) {
            SeqStep::InOrder => {}
            SeqStep::Gap { missing } => {
                let after = last.unwrap_or(0);
                tracing::warn!(
                    service,
                    "{missing} message(s) missed after sequence number {after} (next {seq}): the recorder's queue overflowed or the publisher dropped them"
                );
                let mut g = self.gaps.borrow_mut();
                g.gaps += 1;
                g.missing += missing;
                g.first.get_or_insert((after, seq));
                w.write_json(
                    &format!("/{service}/gap"),
                    unix_ns(),
                    &serde_json::json!({ "after": after, "next": seq, "missing": missing }),
                )?;
            }
            SeqStep::Restart => tracing::info!(
                service,
                "sequence numbers start again at {seq} (after {}): the publisher restarted",
                last.unwrap_or(0)
            ),
        }
        Ok(())
    }
}

impl<T: Topic> Tap for TapOf<T> {
    fn service(&self) -> &str {
        self.rx.service()
    }
    fn listener(&self) -> &Listener<Ipc> {
        self.rx.listener()
    }
    fn drain(&self, w: &mut RecordingWriter) -> Result<u64> {
        self.rx.clear_events();
        let mut n = 0;
        while let Some(s) = self.rx.receive()? {
            self.track(shared_types::topic::Meta::header(s.user_header()).seq, w)?;
            (self.write)(self.rx.service(), &s, w)?;
            n += 1;
        }
        Ok(n)
    }
    fn gaps(&self) -> SeqGaps {
        self.gaps.borrow().clone()
    }
}

fn write_header(service: &str, h: &Header, w: &mut RecordingWriter) -> recording::Result<()> {
    w.write_json(
        &format!("/{service}/header"),
        unix_ns(),
        &to_json::header(h),
    )
}

fn write_frame(
    service: &str,
    s: &Sample<StereoFrame>,
    w: &mut RecordingWriter,
) -> recording::Result<()> {
    let m = s.user_header();
    let n = m.image_len();
    let data = s.payload();
    let (Ok(enc), true) = (m.encoding(), data.len() == 2 * n) else {
        tracing::warn!(
            seq = m.header.seq,
            "skipping a malformed stereo frame on `{service}`"
        );
        return Ok(());
    };
    let t = unix_ns();
    w.write_stereo(
        service,
        m.header.seq as u32,
        t,
        m.width,
        m.height,
        enc,
        &data[..n],
        &data[n..],
        &m.calibration,
        &m.camera_to_torso,
    )?;
    write_header(service, &m.header, w)
}

fn write_cloud(
    service: &str,
    s: &Sample<PointCloud>,
    w: &mut RecordingWriter,
) -> recording::Result<()> {
    let m = s.user_header();
    let pts = s.payload();
    // SAFETY: Point3f is repr(C) of three f32: 12 bytes, no padding.
    let bytes = unsafe {
        std::slice::from_raw_parts(pts.as_ptr() as *const u8, std::mem::size_of_val(pts))
    };
    let frame = m.frame().map_or("camera", |f| f.name());
    w.write_point_cloud(
        &format!("/{service}"),
        unix_ns(),
        frame,
        m.width,
        m.height,
        bytes,
    )?;
    write_header(service, &m.header, w)
}

fn write_grasps(
    service: &str,
    s: &Sample<GraspHypothesis>,
    w: &mut RecordingWriter,
) -> recording::Result<()> {
    w.write_json(
        &format!("/{service}"),
        unix_ns(),
        &to_json::grasps(s.user_header(), s.payload()),
    )
}

fn write_plan(
    service: &str,
    s: &Sample<HandoverPlan>,
    w: &mut RecordingWriter,
) -> recording::Result<()> {
    w.write_json(
        &format!("/{service}"),
        unix_ns(),
        &to_json::plan(s.user_header(), s.payload()),
    )
}

fn write_command(
    service: &str,
    s: &Sample<ArmCommand>,
    w: &mut RecordingWriter,
) -> recording::Result<()> {
    w.write_json(
        &format!("/{service}"),
        unix_ns(),
        &to_json::command(s.user_header(), s.payload()),
    )
}

fn write_joints(
    service: &str,
    s: &Sample<JointState>,
    w: &mut RecordingWriter,
) -> recording::Result<()> {
    w.write_json(
        &format!("/{service}"),
        unix_ns(),
        &to_json::joint_state(s.user_header(), s.payload()),
    )
}

fn write_camera_status(
    service: &str,
    s: &Sample<CameraStatus>,
    w: &mut RecordingWriter,
) -> recording::Result<()> {
    w.write_json(
        &format!("/{service}"),
        unix_ns(),
        &to_json::camera_status(s.user_header(), s.payload()),
    )
}

fn tap(
    node: &Node<Ipc>,
    cfg: &PipelineConfig,
    names: &ServiceNames,
    service: &str,
) -> Result<Box<dyn Tap>> {
    let kind = cfg.services.get(service).map(|s| s.kind).ok_or_else(|| {
        let known: Vec<_> = cfg.services.keys().cloned().collect();
        anyhow::anyhow!(
            "--topics: no service `{service}` in {} (known: {})",
            cfg.file.display(),
            known.join(", ")
        )
    })?;
    Ok(match kind {
        TopicKind::StereoFrame => {
            TapOf::<StereoFrame>::boxed(Receiver::open(node, cfg, names, service)?, write_frame)
        }
        TopicKind::PointCloud => {
            TapOf::<PointCloud>::boxed(Receiver::open(node, cfg, names, service)?, write_cloud)
        }
        TopicKind::GraspHypothesis => TapOf::<GraspHypothesis>::boxed(
            Receiver::open(node, cfg, names, service)?,
            write_grasps,
        ),
        TopicKind::HandoverPlan => {
            TapOf::<HandoverPlan>::boxed(Receiver::open(node, cfg, names, service)?, write_plan)
        }
        TopicKind::ArmCommand => {
            TapOf::<ArmCommand>::boxed(Receiver::open(node, cfg, names, service)?, write_command)
        }
        TopicKind::JointState => {
            TapOf::<JointState>::boxed(Receiver::open(node, cfg, names, service)?, write_joints)
        }
        TopicKind::CameraStatus => TapOf::<CameraStatus>::boxed(
            Receiver::open(node, cfg, names, service)?,
            write_camera_status,
        ),
    })
}

/// Records until the duration passes or SIGINT/SIGTERM; always finishes the file.
pub fn record(
    node: &Node<Ipc>,
    cfg: &PipelineConfig,
    names: &ServiceNames,
    opts: &RecordOptions,
    on_ready: impl FnOnce() -> Result<()>,
) -> Result<RecordReport> {
    if let Some(d) = opts.duration_s {
        anyhow::ensure!(
            d > 0.0 && d.is_finite(),
            "--duration must be > 0 s, got {d}"
        );
    }
    let services: Vec<String> = if opts.topics.is_empty() {
        cfg.services.keys().cloned().collect()
    } else {
        opts.topics.clone()
    };
    let taps: Vec<Box<dyn Tap>> = services
        .iter()
        .map(|s| tap(node, cfg, names, s))
        .collect::<Result<_>>()?;
    let mut writer = RecordingWriter::create(&opts.output, opts.compression)?;
    let ws = WaitSetBuilder::new()
        .create::<Ipc>()
        .map_err(|e| anyhow::anyhow!("WaitSet: {e:?}"))?;
    let guards = taps
        .iter()
        .map(|t| {
            ws.attach_notification(t.listener())
                .map_err(|e| anyhow::anyhow!("WaitSet attach: {e:?}"))
        })
        .collect::<Result<Vec<_>>>()?;
    on_ready()?;
    eprintln!(
        "recording {} to {} (Ctrl-C to stop)",
        services.join(", "),
        opts.output.display()
    );
    let t0 = monotonic_ns();
    let deadline = opts.duration_s.map(|d| t0 + (d * 1e9) as u64);
    let mut counts = vec![0u64; taps.len()];
    let mut failure = None;
    loop {
        let timeout = match deadline {
            Some(d) => {
                let now = monotonic_ns();
                if now >= d {
                    break;
                }
                Duration::from_nanos(d - now)
            }
            None => Duration::from_secs(3600),
        };
        let mut fired = vec![false; taps.len()];
        let r = ws
            .wait_and_process_once_with_timeout(
                |id| {
                    for (i, g) in guards.iter().enumerate() {
                        if id.has_event_from(g) {
                            fired[i] = true;
                        }
                    }
                    CallbackProgression::Continue
                },
                timeout,
            )
            .map_err(|e| anyhow::anyhow!("WaitSet: {e:?}"))?;
        for (i, t) in taps.iter().enumerate() {
            if fired[i] {
                match t.drain(&mut writer) {
                    Ok(n) => counts[i] += n,
                    Err(e) => failure = Some(e),
                }
            }
        }
        if failure.is_some()
            || matches!(
                r,
                WaitSetRunResult::TerminationRequest | WaitSetRunResult::Interrupt
            )
        {
            break;
        }
    }
    drop(guards);
    let messages = writer.messages();
    writer.finish()?;
    if let Some(e) = failure {
        return Err(e.context(format!(
            "recording stopped early; {} holds what was written",
            opts.output.display()
        )));
    }
    Ok(RecordReport {
        messages,
        per_service: taps
            .iter()
            .zip(counts)
            .map(|(t, n)| (t.service().to_string(), n, t.gaps()))
            .collect(),
        elapsed_s: (monotonic_ns() - t0) as f64 / 1e9,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gaps_in_sequence_numbers() {
        assert_eq!(seq_step(None, 7), SeqStep::InOrder);
        assert_eq!(seq_step(Some(7), 8), SeqStep::InOrder);
        assert_eq!(seq_step(Some(7), 10), SeqStep::Gap { missing: 2 });
        assert_eq!(seq_step(Some(7), 7), SeqStep::InOrder);
        assert_eq!(seq_step(Some(7), 6), SeqStep::Restart);
        assert_eq!(seq_step(Some(70), 1), SeqStep::Restart);
    }
}
