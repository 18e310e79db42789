//! `regrasp bench soak`: the whole process set fed at 30 Hz for minutes; each process's
//! resident memory sampled along the way (is it flat?), and the messages on every service
//! counted with the gaps in their sequence numbers (a `fifo` service may lose none).

use super::common::PipelineArgs;
use anyhow::Result;
use bridge::record::{SeqStep, seq_step};
use runtime::Receiver;
use runtime::config::QueuePolicy;
use serde::Serialize;
use shared_types::topic::Meta as _;
use shared_types::*;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};

#[derive(Debug, clap::Args)]
pub struct SoakArgs {
    /// Minutes to run.
    #[arg(long, default_value_t = 10.0)]
    pub minutes: f64,
    /// Frames fed in per second.
    #[arg(long, default_value_t = 30.0)]
    pub rate: f64,
    /// Recording to play (default: the demo's generated scenes).
    #[arg(long)]
    pub recording: Option<PathBuf>,
    /// Where the generated recording lives.
    #[arg(long, default_value = "target/regrasp/demo_scenes.mcap")]
    pub sample: PathBuf,
    /// Print the report as JSON.
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub pipeline: PipelineArgs,
}

/// Messages on one service and the sequence numbers they skipped.
trait Counter {
    /// (messages, missing numbers) since the last call.
    fn count(&mut self) -> Result<(u64, u64)>;
}

struct CounterOf<T: Topic> {
    rx: Receiver<T>,
    last: Option<u64>,
}

impl<T: Topic> Counter for CounterOf<T> {
    fn count(&mut self) -> Result<(u64, u64)> {
        let (mut n, mut missing) = (0, 0);
        while let Some(s) = self.rx.receive()? {
            let seq = s.user_header().header().seq;
            if let SeqStep::Gap { missing: m } = seq_step(self.last, seq) {
                missing += m;
            }
            self.last = Some(seq);
            n += 1;
        }
        Ok((n, missing))
    }
}

fn counter(p: &super::common::Pipeline, service: &str) -> Result<Box<dyn Counter>> {
    fn of<T: Topic>(p: &super::common::Pipeline, s: &str) -> Result<Box<dyn Counter>> {
        Ok(Box::new(CounterOf::<T> {
            rx: Receiver::open(&p.node, &p.config, &p.names, s)?,
            last: None,
        }))
    }
    match p.config.services[service].kind {
        TopicKind::StereoFrame => of::<StereoFrame>(p, service),
        TopicKind::PointCloud => of::<PointCloud>(p, service),
        TopicKind::GraspHypothesis => of::<GraspHypothesis>(p, service),
        TopicKind::HandoverPlan => of::<HandoverPlan>(p, service),
        TopicKind::ArmCommand => of::<ArmCommand>(p, service),
        TopicKind::JointState => of::<JointState>(p, service),
        TopicKind::CameraStatus => of::<CameraStatus>(p, service),
    }
}

/// VmRSS of `pid` in KiB.
fn rss_kib(pid: i32) -> Option<u64> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    status
        .lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.split_whitespace().next())
        .and_then(|v| v.parse().ok())
}

#[derive(Debug, Serialize)]
pub struct MemoryRow {
    pub process: String,
    /// After the first tenth of the run (start-up done), MiB.
    pub early_mib: f64,
    /// Half-way through, MiB.
    pub mid_mib: f64,
    pub end_mib: f64,
    pub max_mib: f64,
    /// Growth over the second half, MiB per hour: pools and caches fill early, so a leak
    /// shows here and a warm-up does not.
    pub growth_mib_per_h: f64,
}

#[derive(Debug, Serialize)]
pub struct ServiceRow {
    pub service: String,
    pub queue: String,
    pub messages: u64,
    /// Sequence numbers this subscriber never saw.
    pub missing: u64,
    /// `fifo` and something missing: the queue policy was broken.
    pub violated: bool,
}

#[derive(Debug, Serialize)]
pub struct SoakReport {
    pub minutes: f64,
    pub rate_hz: f64,
    pub memory: Vec<MemoryRow>,
    pub services: Vec<ServiceRow>,
}

impl SoakReport {
    pub fn render(&self) -> String {
        use std::fmt::Write;
        let mut s = String::new();
        let _ = writeln!(
            s,
            "soak: {:.1} min at {:.0} Hz; resident memory (MiB) at 10%, 50% and the end of the run, growth over the second half\n{:<12} {:>8} {:>8} {:>8} {:>8} {:>12}",
            self.minutes, self.rate_hz, "process", "10%", "50%", "end", "max", "MiB/hour"
        );
        for m in &self.memory {
            let _ = writeln!(
                s,
                "{:<12} {:>8.1} {:>8.1} {:>8.1} {:>8.1} {:>+12.2}",
                m.process, m.early_mib, m.mid_mib, m.end_mib, m.max_mib, m.growth_mib_per_h
            );
        }
        let _ = writeln!(
            s,
            "{:<18} {:<7} {:>10} {:>10}",
            "service", "queue", "messages", "missing"
        );
        for r in &self.services {
            let flag = if r.violated {
                "  LOST (fifo)"
            } else if r.missing > 0 {
                "  (latest: newest kept, allowed)"
            } else {
                ""
            };
            let _ = writeln!(
                s,
                "{:<18} {:<7} {:>10} {:>10}{flag}",
                r.service, r.queue, r.messages, r.missing
            );
        }
        s
    }
}

pub fn run(a: SoakArgs) -> Result<ExitCode> {
    anyhow::ensure!(
        a.minutes.is_finite() && a.minutes > 0.0,
        "--minutes must be > 0"
    );
    anyhow::ensure!(
        a.rate.is_finite() && a.rate > 0.0 && a.rate <= 1000.0,
        "--rate must be in (0, 1000]"
    );
    let super::demo::BenchSetup {
        source,
        scan,
        prefix,
        p,
        ..
    } = super::demo::bench_setup(a.recording.as_deref(), &a.sample, &a.pipeline, "soak")?;
    let services: Vec<String> = p.config.services.keys().cloned().collect();
    let mut counters = services
        .iter()
        .map(|s| counter(&p, s))
        .collect::<Result<Vec<_>>>()?;
    let launcher = super::demo::start_launcher(&p.config.file, &prefix)?;
    let replayer = super::bench_faults::start_replay(&p, &source, &scan, a.rate, &prefix)?;
    let procs: Vec<(String, i32)> = p
        .config
        .processes
        .iter()
        .filter_map(|q| {
            super::bench_faults::child_pid(launcher.pid.as_raw(), &q.name)
                .map(|pid| (q.name.clone(), pid))
        })
        .collect();
    let total = Duration::from_secs_f64(a.minutes * 60.0);
    let t0 = Instant::now();
    let mut samples: Vec<Vec<(f64, u64)>> = vec![Vec::new(); procs.len()];
    let mut totals = vec![(0u64, 0u64); counters.len()];
    let bar = if super::common::stderr_is_tty() && !a.json {
        indicatif::ProgressBar::new(total.as_secs())
    } else {
        indicatif::ProgressBar::hidden()
    };
    let mut next_sample = t0;
    let result = (|| -> Result<()> {
        while t0.elapsed() < total {
            for (c, t) in counters.iter_mut().zip(totals.iter_mut()) {
                let (n, m) = c.count()?;
                t.0 += n;
                t.1 += m;
            }
            if Instant::now() >= next_sample {
                let at = t0.elapsed().as_secs_f64();
                for ((_, pid), v) in procs.iter().zip(samples.iter_mut()) {
                    if let Some(kib) = rss_kib(*pid) {
                        v.push((at, kib));
                    }
                }
                next_sample += Duration::from_secs(1);
                bar.set_position(t0.elapsed().as_secs());
            }
            std::thread::sleep(Duration::from_millis(2));
        }
        Ok(())
    })();
    bar.finish_and_clear();
    replayer.signal(launcher::child::Signal::SIGTERM);
    launcher::child::wait(replayer.pid);
    super::demo::stop_launcher(launcher);
    result?;
    let mib = |k: u64| k as f64 / 1024.0;
    let memory = procs
        .iter()
        .zip(&samples)
        .filter(|(_, v)| !v.is_empty())
        .map(|((name, _), v)| {
            let (early, mid) = (v[v.len() / 10], v[v.len() / 2]);
            let end = *v.last().expect("not empty");
            let hours = (end.0 - mid.0).max(1e-9) / 3600.0;
            MemoryRow {
                process: name.clone(),
                early_mib: mib(early.1),
                mid_mib: mib(mid.1),
                end_mib: mib(end.1),
                max_mib: mib(v.iter().map(|s| s.1).max().unwrap_or(0)),
                growth_mib_per_h: (mib(end.1) - mib(mid.1)) / hours,
            }
        })
        .collect();
    let services = services
        .iter()
        .zip(&totals)
        .map(|(s, (n, m))| {
            let queue = p.config.services[s].queue;
            ServiceRow {
                service: s.clone(),
                queue: match queue {
                    QueuePolicy::Fifo => "fifo",
                    QueuePolicy::Latest => "latest",
                }
                .into(),
                messages: *n,
                missing: *m,
                violated: queue == QueuePolicy::Fifo && *m > 0,
            }
        })
        .collect();
    let report = SoakReport {
        minutes: a.minutes,
        rate_hz: a.rate,
        memory,
        services,
    };
    if a.json {
        super::common::print_json(&report)?;
    } else {
        super::common::print_text(&report.render())?;
    }
    Ok(ExitCode::SUCCESS)
}
