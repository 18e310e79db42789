//! The live loop: one WaitSet over every service's listener plus a refresh interval.

use crate::report::{DeviceStatus, MonitorReport, Tracker};
use anyhow::Result;
use iceoryx2::port::listener::Listener;
use iceoryx2::prelude::*;
use iceoryx2::waitset::WaitSetRunResult;
use runtime::config::PipelineConfig;
use runtime::{Ipc, Receiver};
use shared_types::clock::monotonic_ns;
use shared_types::topic::Meta as _;
use shared_types::*;
use std::time::Duration;

#[derive(Debug, Clone)]
pub struct MonitorOptions {
    /// Services to watch; all when empty.
    pub services: Vec<String>,
    pub window_s: f64,
    pub refresh_s: f64,
    /// Stop after this long (default: at Ctrl-C).
    pub duration_s: Option<f64>,
    /// Redraw in place (a terminal) or print one table per refresh.
    pub redraw: bool,
    /// Print nothing while running (for `--json`).
    pub quiet: bool,
}

trait Probe {
    fn service(&self) -> &str;
    fn listener(&self) -> &Listener<Ipc>;
    fn drain(&self, out: &mut dyn FnMut(&Header)) -> Result<()>;
    /// The newest device status the last drain saw (status topics only).
    fn status(&self) -> Option<DeviceStatus> {
        None
    }
}

/// A camera status service: headers like any other, plus the newest status.
struct CameraProbe(
    Receiver<CameraStatus>,
    std::cell::RefCell<Option<DeviceStatus>>,
);

impl Probe for CameraProbe {
    fn service(&self) -> &str {
        self.0.service()
    }
    fn listener(&self) -> &Listener<Ipc> {
        self.0.listener()
    }
    fn drain(&self, out: &mut dyn FnMut(&Header)) -> Result<()> {
        self.0.clear_events();
        while let Some(s) = self.0.receive()? {
            let m = s.user_header();
            out(m.header());
            let mut st = DeviceStatus::of_camera(m, s.payload());
            st.service = self.0.service().to_string();
            *self.1.borrow_mut() = Some(st);
        }
        Ok(())
    }
    fn status(&self) -> Option<DeviceStatus> {
        self.1.borrow_mut().take()
    }
}

struct ProbeOf<T: Topic>(Receiver<T>);

impl<T: Topic> Probe for ProbeOf<T> {
    fn service(&self) -> &str {
        self.0.service()
    }
    fn listener(&self) -> &Listener<Ipc> {
        self.0.listener()
    }
    fn drain(&self, out: &mut dyn FnMut(&Header)) -> Result<()> {
        self.0.clear_events();
        while let Some(s) = self.0.receive()? {
            out(s.user_header().header());
        }
        Ok(())
    }
}

fn probe(
    node: &Node<Ipc>,
    cfg: &PipelineConfig,
    names: &ServiceNames,
    service: &str,
) -> Result<Box<dyn Probe>> {
    let kind = cfg.services.get(service).map(|s| s.kind).ok_or_else(|| {
        let known: Vec<_> = cfg.services.keys().cloned().collect();
        anyhow::anyhow!(
            "no service `{service}` in {} (known: {})",
            cfg.file.display(),
            known.join(", ")
        )
    })?;
    Ok(match kind {
        TopicKind::StereoFrame => Box::new(ProbeOf::<StereoFrame>(Receiver::open(
            node, cfg, names, service,
        )?)),
        TopicKind::PointCloud => Box::new(ProbeOf::<PointCloud>(Receiver::open(
            node, cfg, names, service,
        )?)),
        TopicKind::GraspHypothesis => Box::new(ProbeOf::<GraspHypothesis>(Receiver::open(
            node, cfg, names, service,
        )?)),
        TopicKind::HandoverPlan => Box::new(ProbeOf::<HandoverPlan>(Receiver::open(
            node, cfg, names, service,
        )?)),
        TopicKind::ArmCommand => Box::new(ProbeOf::<ArmCommand>(Receiver::open(
            node, cfg, names, service,
        )?)),
        TopicKind::JointState => Box::new(ProbeOf::<JointState>(Receiver::open(
            node, cfg, names, service,
        )?)),
        TopicKind::CameraStatus => Box::new(CameraProbe(
            Receiver::open(node, cfg, names, service)?,
            Default::default(),
        )),
    })
}

/// Watches the pipeline until the duration passes or SIGINT/SIGTERM; returns the last report.
pub fn monitor(
    node: &Node<Ipc>,
    cfg: &PipelineConfig,
    names: &ServiceNames,
    opts: &MonitorOptions,
) -> Result<MonitorReport> {
    anyhow::ensure!(
        opts.window_s > 0.0 && opts.refresh_s > 0.0,
        "--window and --refresh must be > 0 s"
    );
    let services: Vec<String> = if opts.services.is_empty() {
        cfg.services.keys().cloned().collect()
    } else {
        opts.services.clone()
    };
    let probes = services
        .iter()
        .map(|s| probe(node, cfg, names, s))
        .collect::<Result<Vec<_>>>()?;
    let mut tracker = Tracker::new(cfg, &services, opts.window_s);
    let ws = WaitSetBuilder::new()
        .create::<Ipc>()
        .map_err(|e| anyhow::anyhow!("WaitSet: {e:?}"))?;
    let guards = probes
        .iter()
        .map(|p| {
            ws.attach_notification(p.listener())
                .map_err(|e| anyhow::anyhow!("WaitSet attach: {e:?}"))
        })
        .collect::<Result<Vec<_>>>()?;
    let tick = ws
        .attach_interval(Duration::from_secs_f64(opts.refresh_s))
        .map_err(|e| anyhow::anyhow!("WaitSet interval: {e:?}"))?;
    let t0 = monotonic_ns();
    let end = opts.duration_s.map(|d| t0 + (d * 1e9) as u64);
    let mut failure = None;
    let redraw = |tracker: &mut Tracker| {
        let now = monotonic_ns();
        tracker.prune(now);
        if opts.quiet {
            return;
        }
        let text = tracker.report(cfg).render();
        if opts.redraw {
            use crossterm::{cursor, execute, terminal};
            let _ = execute!(
                std::io::stdout(),
                cursor::MoveTo(0, 0),
                terminal::Clear(terminal::ClearType::All)
            );
            println!(
                "regrasp monitor  prefix `{}`  ({:.0} s)  Ctrl-C to quit\n{text}",
                names.prefix(),
                (now - t0) as f64 / 1e9
            );
        } else {
            println!("--- {:.1} s\n{text}", (now - t0) as f64 / 1e9);
        }
    };
    let result = ws.wait_and_process(|id| {
        let now = monotonic_ns();
        for (p, g) in probes.iter().zip(&guards) {
            if id.has_event_from(g) {
                let service = p.service().to_string();
                if let Err(e) = p.drain(&mut |h| tracker.observe(&service, h, now)) {
                    failure = Some(e);
                    return CallbackProgression::Stop;
                }
                if let Some(st) = p.status() {
                    tracker.device_status(st, now);
                }
            }
        }
        if id.has_event_from(&tick) {
            redraw(&mut tracker);
            if end.is_some_and(|e| now >= e) {
                return CallbackProgression::Stop;
            }
        }
        CallbackProgression::Continue
    });
    if let Some(e) = failure {
        return Err(e);
    }
    match result {
        Ok(
            WaitSetRunResult::TerminationRequest
            | WaitSetRunResult::Interrupt
            | WaitSetRunResult::StopRequest
            | WaitSetRunResult::AllEventsHandled,
        ) => {}
        Err(e) => anyhow::bail!("WaitSet: {e:?}"),
    }
    tracker.prune(monotonic_ns());
    Ok(tracker.report(cfg))
}
