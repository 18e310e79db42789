//! What the monitor tracks and how it reports it: pure bookkeeping over headers.

use crate::stats::{Summary, Window};
use runtime::config::PipelineConfig;
use shared_types::{Component, Header};
use std::collections::{BTreeMap, HashMap};

#[derive(Debug, Clone, serde::Serialize)]
pub struct ServiceRow {
    pub service: String,
    pub message: String,
    /// Capture to arrival here.
    pub latency: Summary,
    /// Publish to arrival (the IPC hop).
    pub hop: Summary,
}

#[derive(Debug, Clone, serde::Serialize)]
pub struct BudgetRow {
    pub name: String,
    pub time: Summary,
    pub target_ms: f64,
    pub paper_ms: f64,
    /// p99 above the target.
    pub over_budget: bool,
}

/// The newest status a device process published (the camera today).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct DeviceStatus {
    pub service: String,
    pub state: String,
    pub fps: f64,
    pub published: u64,
    /// Frames dropped: overwritten by newer ones, stale, corrupt, unpaired, by the driver.
    pub dropped: [u64; 5],
    pub failures: u64,
    pub reopens: u64,
    /// Capture to publish, p50 (ms).
    pub latency_p50_ms: f64,
    pub last_error: String,
    /// Seconds since this status arrived (filled in by the report).
    pub age_s: f64,
}

impl DeviceStatus {
    /// The row of a camera status message.
    pub fn of_camera(m: &shared_types::CameraStatusMeta, error: &[u8]) -> DeviceStatus {
        DeviceStatus {
            service: "camera".into(),
            state: m.state().map_or("unknown", |s| s.name()).to_string(),
            fps: m.fps,
            published: m.published,
            dropped: [
                m.overwritten,
                m.stale,
                m.corrupt,
                m.unpaired,
                m.driver_dropped,
            ],
            failures: m.failures,
            reopens: m.reopens,
            latency_p50_ms: m.latency_p50_ns as f64 / 1e6,
            last_error: String::from_utf8_lossy(error).into_owned(),
            age_s: 0.0,
        }
    }
}

/// A status older than this is shown as `silent`: its process stopped publishing.
const SILENT_AFTER_S: f64 = 3.0;

#[derive(Debug, Clone, serde::Serialize)]
pub struct MonitorReport {
    pub window_s: f64,
    pub services: Vec<ServiceRow>,
    /// One row per process that computes paper components.
    pub stages: Vec<BudgetRow>,
    pub components: Vec<BudgetRow>,
    /// Capture to the last stamped end, per frame.
    pub total: BudgetRow,
    /// Device processes' statuses (the camera).
    pub devices: Vec<DeviceStatus>,
    /// Crossings of the Zenoh bridge (out to another host, back), when messages carry them:
    /// sending bridge took the message -> receiving bridge published it.
    pub links: Vec<LinkRow>,
}

/// The time of one bridge crossing, per frame.
#[derive(Debug, Clone, serde::Serialize)]
pub struct LinkRow {
    /// 1 for the first crossing, 2 for the way back.
    pub crossing: usize,
    pub time: Summary,
}

/// Accumulates headers as they arrive.
pub struct Tracker {
    span_ns: u64,
    services: BTreeMap<String, (String, Window, Window)>,
    components: HashMap<Component, (Window, u64)>,
    total: (Window, u64),
    /// (process name, its components, budget target and paper sums).
    stages: Vec<(String, Vec<Component>, Window, u64)>,
    /// The newest status of each device, and when it arrived.
    devices: Vec<(DeviceStatus, u64)>,
    /// Per bridge crossing: its times and the last frame counted.
    links: Vec<(Window, u64)>,
    now_ns: u64,
}

/// Adds `value` for frame `seq`, or raises the frame's value when `seq` was the last one added.
fn once_per_frame(w: &mut Window, last_seq: &mut u64, seq: u64, now_ns: u64, value: u64) {
    if seq > *last_seq {
        w.push(now_ns, value);
        *last_seq = seq;
    } else if seq == *last_seq
        && let Some(last) = w.items_mut_last()
    {
        *last = (*last).max(value);
    }
}

impl Tracker {
    pub fn new(cfg: &PipelineConfig, services: &[String], window_s: f64) -> Tracker {
        let span_ns = (window_s * 1e9) as u64;
        let services = services
            .iter()
            .map(|s| {
                (
                    s.clone(),
                    (
                        cfg.services[s].kind.type_name().to_string(),
                        Window::new(span_ns),
                        Window::new(span_ns),
                    ),
                )
            })
            .collect();
        let stages = cfg
            .processes
            .iter()
            .filter(|p| !p.components.is_empty())
            .map(|p| {
                (
                    p.name.clone(),
                    p.components.clone(),
                    Window::new(span_ns),
                    0,
                )
            })
            .collect();
        Tracker {
            span_ns,
            services,
            components: Component::ALL
                .iter()
                .map(|c| (*c, (Window::new(span_ns), 0)))
                .collect(),
            total: (Window::new(span_ns), 0),
            stages,
            devices: Vec::new(),
            links: (0..shared_types::MAX_LINKS)
                .map(|_| (Window::new(span_ns), 0))
                .collect(),
            now_ns: 0,
        }
    }

    /// Records a header seen on `service` at `now_ns`.
    pub fn observe(&mut self, service: &str, h: &Header, now_ns: u64) {
        if let Some((_, lat, hop)) = self.services.get_mut(service) {
            lat.push(now_ns, now_ns.saturating_sub(h.capture_ns));
            hop.push(now_ns, now_ns.saturating_sub(h.publish_ns));
        }
        // Each frame counts once per component, however many services carry it; a later
        // service may carry a longer span of the same frame (acquisition: replay, then stereo),
        // so the frame's value is the longest seen.
        for c in Component::ALL {
            let s = h.stamp(c);
            if s.is_set() {
                let (w, last_seq) = self
                    .components
                    .get_mut(&c)
                    .expect("all components are tracked");
                once_per_frame(w, last_seq, h.seq, now_ns, s.duration_ns());
            }
        }
        for (_, comps, w, last_seq) in self.stages.iter_mut() {
            if comps.iter().all(|c| h.stamp(*c).is_set()) {
                // A stage's time: from its first component's start to its last's end.
                let start = comps
                    .iter()
                    .map(|c| h.stamp(*c).start_ns)
                    .min()
                    .unwrap_or(0);
                let end = comps.iter().map(|c| h.stamp(*c).end_ns).max().unwrap_or(0);
                once_per_frame(w, last_seq, h.seq, now_ns, end.saturating_sub(start));
            }
        }
        for (s, (w, last_seq)) in h.links.iter().zip(self.links.iter_mut()) {
            if s.is_set() {
                once_per_frame(w, last_seq, h.seq, now_ns, s.duration_ns());
            }
        }
        let latency = h.latency_ns();
        if latency > 0 {
            once_per_frame(&mut self.total.0, &mut self.total.1, h.seq, now_ns, latency);
        }
    }

    /// Keeps the newest status of its service.
    pub fn device_status(&mut self, status: DeviceStatus, now_ns: u64) {
        match self
            .devices
            .iter_mut()
            .find(|(d, _)| d.service == status.service)
        {
            Some(slot) => *slot = (status, now_ns),
            None => self.devices.push((status, now_ns)),
        }
    }

    pub fn prune(&mut self, now_ns: u64) {
        self.now_ns = now_ns;
        for (_, a, b) in self.services.values_mut() {
            a.prune(now_ns);
            b.prune(now_ns);
        }
        for (w, _) in self.components.values_mut() {
            w.prune(now_ns);
        }
        for (_, _, w, _) in self.stages.iter_mut() {
            w.prune(now_ns);
        }
        for (w, _) in self.links.iter_mut() {
            w.prune(now_ns);
        }
        self.total.0.prune(now_ns);
    }

    pub fn report(&self, cfg: &PipelineConfig) -> MonitorReport {
        let budget = |name: &str| {
            cfg.budget
                .get(name)
                .copied()
                .map(|b| (b.target_ms, b.paper_ms))
                .unwrap_or((f64::INFINITY, f64::INFINITY))
        };
        let row = |name: &str, w: &Window, (target_ms, paper_ms): (f64, f64)| {
            let time = w.summary();
            BudgetRow {
                name: name.to_string(),
                time,
                target_ms,
                paper_ms,
                over_budget: time.count > 0 && time.p99_ms > target_ms,
            }
        };
        MonitorReport {
            window_s: self.span_ns as f64 / 1e9,
            services: self
                .services
                .iter()
                .map(|(s, (m, lat, hop))| ServiceRow {
                    service: s.clone(),
                    message: m.clone(),
                    latency: lat.summary(),
                    hop: hop.summary(),
                })
                .collect(),
            stages: self
                .stages
                .iter()
                .map(|(name, comps, w, _)| {
                    let (t, p) = comps
                        .iter()
                        .map(|c| budget(c.name()))
                        .fold((0.0, 0.0), |a, b| (a.0 + b.0, a.1 + b.1));
                    row(name, w, (t, p))
                })
                .collect(),
            components: Component::ALL
                .iter()
                .map(|c| row(c.name(), &self.components[c].0, budget(c.name())))
                .collect(),
            total: row("total", &self.total.0, budget("total")),
            devices: self
                .devices
                .iter()
                .map(|(d, at)| {
                    let age_s = self.now_ns.saturating_sub(*at) as f64 / 1e9;
                    let mut d = d.clone();
                    d.age_s = age_s;
                    if age_s > SILENT_AFTER_S {
                        d.state = "silent".into();
                    }
                    d
                })
                .collect(),
            links: self
                .links
                .iter()
                .enumerate()
                .map(|(i, (w, _))| LinkRow {
                    crossing: i + 1,
                    time: w.summary(),
                })
                .filter(|r| r.time.count > 0)
                .collect(),
        }
    }
}

impl MonitorReport {
    /// A fixed-width text table.
    pub fn render(&self) -> String {
        use std::fmt::Write;
        let mut s = String::new();
        let _ = writeln!(s, "window {:.0} s", self.window_s);
        let _ = writeln!(
            s,
            "{:<18} {:<16} {:>8} {:>10} {:>10} {:>10} {:>10}",
            "service", "type", "rate Hz", "age p50", "age p99", "age max", "hop p50"
        );
        for r in &self.services {
            let _ = writeln!(
                s,
                "{:<18} {:<16} {:>8.1} {:>8.2}ms {:>8.2}ms {:>8.2}ms {:>8.3}ms",
                r.service,
                r.message,
                r.latency.rate_hz,
                r.latency.p50_ms,
                r.latency.p99_ms,
                r.latency.max_ms,
                r.hop.p50_ms
            );
        }
        // budgets: whole milliseconds, but a sub-millisecond target keeps its decimal
        let budget = |ms: f64| {
            if ms < 10.0 && ms.fract() != 0.0 {
                format!("{ms:.1}ms")
            } else {
                format!("{ms:.0}ms")
            }
        };
        let table = |s: &mut String, title: &str, rows: &[BudgetRow]| {
            let _ = writeln!(
                s,
                "\n{:<18} {:>8} {:>10} {:>10} {:>10} {:>10} {:>10}",
                title, "rate Hz", "p50", "p99", "max", "target", "paper"
            );
            for r in rows {
                let flag = if r.over_budget { "  OVER BUDGET" } else { "" };
                let t = &r.time;
                if t.count == 0 {
                    let _ = writeln!(
                        s,
                        "{:<18} {:>8} {:>10} {:>10} {:>10} {:>10} {:>10}",
                        r.name,
                        "-",
                        "-",
                        "-",
                        "-",
                        budget(r.target_ms),
                        budget(r.paper_ms)
                    );
                } else {
                    let _ = writeln!(
                        s,
                        "{:<18} {:>8.1} {:>8.2}ms {:>8.2}ms {:>8.2}ms {:>10} {:>10}{flag}",
                        r.name,
                        t.rate_hz,
                        t.p50_ms,
                        t.p99_ms,
                        t.max_ms,
                        budget(r.target_ms),
                        budget(r.paper_ms)
                    );
                }
            }
        };
        if !self.stages.is_empty() {
            table(&mut s, "stage", &self.stages);
        }
        table(&mut s, "paper component", &self.components);
        table(&mut s, "end to end", std::slice::from_ref(&self.total));
        if !self.links.is_empty() {
            let _ = writeln!(
                s,
                "\n{:<18} {:>8} {:>10} {:>10} {:>10}",
                "zenoh bridge", "rate Hz", "p50", "p99", "max"
            );
            for r in &self.links {
                let t = &r.time;
                let _ = writeln!(
                    s,
                    "{:<18} {:>8.1} {:>8.2}ms {:>8.2}ms {:>8.2}ms",
                    format!("crossing {}", r.crossing),
                    t.rate_hz,
                    t.p50_ms,
                    t.p99_ms,
                    t.max_ms
                );
            }
        }
        for d in &self.devices {
            let _ = writeln!(
                s,
                "\n{}: {}  {:.1} fps, {} published, capture to publish p50 {:.2} ms; dropped {} newer, {} stale, {} corrupt, {} unpaired, {} by the driver; {} failure(s), {} re-open(s){}",
                d.service,
                d.state.to_uppercase(),
                d.fps,
                d.published,
                d.latency_p50_ms,
                d.dropped[0],
                d.dropped[1],
                d.dropped[2],
                d.dropped[3],
                d.dropped[4],
                d.failures,
                d.reopens,
                if d.last_error.is_empty() {
                    String::new()
                } else {
                    format!("\n  last error: {}", d.last_error)
                }
            );
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    fn cfg() -> PipelineConfig {
        PipelineConfig::parse(
            r#"
[pipeline]
prefix = "t"
[services.frames]
type = "StereoFrame"
[services.cloud]
type = "PointCloud"
[budget.acquisition]
paper_ms = 40
target_ms = 10
[[process]]
name = "stereo"
command = "x"
inputs = { frame = "frames" }
outputs = { cloud = "cloud" }
components = ["acquisition"]
"#,
            Path::new("p.toml"),
        )
        .unwrap()
    }

    #[test]
    fn flags_over_budget_and_counts_each_frame_once() {
        let c = cfg();
        let mut t = Tracker::new(&c, &["frames".into(), "cloud".into()], 10.0);
        for seq in 1..=20u64 {
            let base = seq * 100_000_000;
            let mut h = Header::new(seq, base);
            // acquisition takes 25 ms: over the 10 ms target, under the paper's 40.
            h.set_stamp(Component::Acquisition, base, base + 25_000_000);
            h.publish_ns = base + 25_000_000;
            t.observe("frames", &h, base + 26_000_000);
            // The cloud of the same frame carries acquisition extended by the stereo stage.
            h.set_stamp(Component::Acquisition, base, base + 30_000_000);
            t.observe("cloud", &h, base + 31_000_000);
        }
        let r = t.report(&c);
        let acq = &r.components[Component::Acquisition as usize];
        assert_eq!(acq.time.count, 20, "one count per frame, not per service");
        assert!(
            (acq.time.p50_ms - 30.0).abs() < 1e-9,
            "the longest span of each frame: {}",
            acq.time.p50_ms
        );
        assert!(acq.over_budget);
        assert_eq!(r.stages[0].name, "stereo");
        assert!(r.stages[0].over_budget);
        assert!((r.services[0].latency.rate_hz - 10.0).abs() < 1e-6);
        assert!(r.render().contains("OVER BUDGET"));
        assert!(!r.components[Component::Optimization as usize].over_budget);
        assert!(r.links.is_empty() && !r.render().contains("zenoh bridge"));
    }

    #[test]
    fn bridge_crossings_are_shown_per_crossing() {
        let c = cfg();
        let mut t = Tracker::new(&c, &["frames".into()], 10.0);
        for seq in 1..=10u64 {
            let base = seq * 100_000_000;
            let mut h = Header::new(seq, base);
            h.add_link(base + 1_000_000, base + 3_000_000);
            h.publish_ns = base + 3_000_000;
            t.observe("frames", &h, base + 3_100_000);
        }
        let r = t.report(&c);
        assert_eq!(r.links.len(), 1);
        assert_eq!(r.links[0].time.count, 10);
        assert!((r.links[0].time.p50_ms - 2.0).abs() < 1e-9);
        assert!(r.render().contains("crossing 1"), "{}", r.render());
    }

    #[test]
    fn a_camera_status_is_shown_and_goes_silent() {
        let c = cfg();
        let mut t = Tracker::new(&c, &["frames".into()], 10.0);
        let meta = shared_types::CameraStatusMeta {
            left_state: shared_types::CameraState::Reopening as u32,
            right_state: shared_types::CameraState::Streaming as u32,
            published: 120,
            reopens: 2,
            stale: 3,
            latency_p50_ns: 2_500_000,
            fps: 29.5,
            ..Default::default()
        };
        let mut st = DeviceStatus::of_camera(&meta, b"/dev/video0: no frame for 1000 ms");
        st.service = "camera_status".into();
        t.device_status(st, 1_000_000_000);
        t.prune(2_000_000_000);
        let text = t.report(&c).render();
        // The worse of the two devices' states, the counters and the last error.
        assert!(text.contains("camera_status: REOPENING"), "{text}");
        assert!(
            text.contains("29.5 fps") && text.contains("3 stale") && text.contains("2 re-open"),
            "{text}"
        );
        assert!(text.contains("last error: /dev/video0: no frame"), "{text}");
        // No status for longer than 3 s: the camera process stopped publishing.
        t.prune(5_000_000_000);
        assert!(t.report(&c).render().contains("camera_status: SILENT"));
    }
}
