//! `regrasp bench faults`: each process of the set killed with SIGKILL in turn while frames
//! flow; how long until the launcher's restart has it publishing again (a message on one of
//! its outputs captured after the kill) and until plans come out again.

use super::common::PipelineArgs;
use anyhow::{Context as _, Result};
use iceoryx2::prelude::*;
use runtime::{Ipc, Receiver};
use serde::Serialize;
use shared_types::clock::monotonic_ns;
use shared_types::topic::Meta as _;
use shared_types::*;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};

#[derive(Debug, clap::Args)]
pub struct FaultBenchArgs {
    /// Frames fed in per second.
    #[arg(long, default_value_t = 10.0)]
    pub rate: f64,
    /// Seconds the pipeline runs before the first kill and between kills.
    #[arg(long, default_value_t = 3.0)]
    pub settle_s: f64,
    /// Seconds to wait for a killed process to publish again before calling it not resumed.
    #[arg(long, default_value_t = 20.0)]
    pub timeout_s: f64,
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

/// The newest capture stamp on a service since the last look.
trait Probe {
    fn newest_capture(&self) -> Result<Option<u64>>;
}

impl<T: Topic> Probe for Receiver<T> {
    fn newest_capture(&self) -> Result<Option<u64>> {
        let mut newest = None;
        while let Some(s) = self.receive()? {
            let c = s.user_header().header().capture_ns;
            newest = Some(newest.map_or(c, |n: u64| n.max(c)));
        }
        Ok(newest)
    }
}

fn probe(
    node: &Node<Ipc>,
    cfg: &runtime::config::PipelineConfig,
    names: &ServiceNames,
    service: &str,
) -> Result<Box<dyn Probe>> {
    let kind = cfg.services[service].kind;
    Ok(match kind {
        TopicKind::StereoFrame => {
            Box::new(Receiver::<StereoFrame>::open(node, cfg, names, service)?)
        }
        TopicKind::PointCloud => Box::new(Receiver::<PointCloud>::open(node, cfg, names, service)?),
        TopicKind::GraspHypothesis => Box::new(Receiver::<GraspHypothesis>::open(
            node, cfg, names, service,
        )?),
        TopicKind::HandoverPlan => {
            Box::new(Receiver::<HandoverPlan>::open(node, cfg, names, service)?)
        }
        TopicKind::ArmCommand => Box::new(Receiver::<ArmCommand>::open(node, cfg, names, service)?),
        TopicKind::JointState => Box::new(Receiver::<JointState>::open(node, cfg, names, service)?),
        TopicKind::CameraStatus => {
            Box::new(Receiver::<CameraStatus>::open(node, cfg, names, service)?)
        }
    })
}

/// The pid of the launcher child started with `--name NAME` (from /proc: parent and command
/// line).
pub(super) fn child_pid(launcher: i32, name: &str) -> Option<i32> {
    let needle = format!("\0--name\0{name}\0");
    for e in std::fs::read_dir("/proc").ok()?.flatten() {
        let Ok(pid) = e.file_name().to_string_lossy().parse::<i32>() else {
            continue;
        };
        let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap_or_default();
        // "pid (comm) state ppid ...": comm may hold spaces, so split after the last ')'
        let ppid = stat
            .rsplit(')')
            .next()
            .and_then(|rest| rest.split_whitespace().nth(1))
            .and_then(|p| p.parse::<i32>().ok());
        if ppid != Some(launcher) {
            continue;
        }
        let cmdline = std::fs::read(format!("/proc/{pid}/cmdline")).unwrap_or_default();
        if format!("\0{}", String::from_utf8_lossy(&cmdline)).contains(&needle) {
            return Some(pid);
        }
    }
    None
}

#[derive(Debug, Serialize)]
pub struct FaultRow {
    pub process: String,
    pub killed_pid: i32,
    pub new_pid: Option<i32>,
    /// SIGKILL to its first output message captured after it (ms); None: not within the
    /// timeout.
    pub own_output_ms: Option<f64>,
    /// SIGKILL to the first plan captured after it (ms).
    pub plans_ms: Option<f64>,
}

#[derive(Debug, Serialize)]
pub struct FaultReport {
    pub rate_hz: f64,
    pub rows: Vec<FaultRow>,
    pub target_ms: f64,
}

impl FaultReport {
    pub fn render(&self) -> String {
        use std::fmt::Write;
        let mut s = String::new();
        let _ = writeln!(
            s,
            "SIGKILL of each process in turn, frames at {:.0} Hz: time until it publishes again and until plans come out again",
            self.rate_hz
        );
        let _ = writeln!(
            s,
            "{:<12} {:>8} {:>8} {:>14} {:>12}",
            "process", "pid", "new pid", "own output", "plans"
        );
        let ms = |v: Option<f64>| v.map_or("not resumed".into(), |v| format!("{v:.0} ms"));
        for r in &self.rows {
            let _ = writeln!(
                s,
                "{:<12} {:>8} {:>8} {:>14} {:>12}",
                r.process,
                r.killed_pid,
                r.new_pid.map_or("-".into(), |p| p.to_string()),
                ms(r.own_output_ms),
                ms(r.plans_ms)
            );
        }
        let worst = self
            .rows
            .iter()
            .map(|r| r.own_output_ms.unwrap_or(f64::INFINITY))
            .fold(0.0, f64::max);
        let _ = writeln!(
            s,
            "worst {} against the target {:.0} ms (the restart back-off, start-up and the first frame through)",
            ms(worst.is_finite().then_some(worst)),
            self.target_ms
        );
        s
    }
}

pub fn run(a: FaultBenchArgs) -> Result<ExitCode> {
    anyhow::ensure!(
        a.rate.is_finite() && a.rate > 0.0 && a.rate <= 100.0,
        "--rate must be in (0, 100] frames per second"
    );
    anyhow::ensure!(
        a.settle_s >= 0.5 && a.timeout_s > 0.0,
        "--settle-s must be >= 0.5 and --timeout-s > 0"
    );
    let super::demo::BenchSetup {
        source,
        scan,
        prefix,
        p,
        ..
    } = super::demo::bench_setup(a.recording.as_deref(), &a.sample, &a.pipeline, "faults")?;
    let victims: Vec<_> = p
        .config
        .processes
        .iter()
        .filter(|q| q.enabled && !q.outputs.is_empty())
        .cloned()
        .collect();
    anyhow::ensure!(
        !victims.is_empty(),
        "{}: no enabled process with outputs",
        p.config.file.display()
    );
    let mut probes = Vec::new();
    for v in &victims {
        let ports = v
            .outputs
            .values()
            .map(|s| probe(&p.node, &p.config, &p.names, s))
            .collect::<Result<Vec<_>>>()?;
        probes.push(ports);
    }
    let plan_service = p
        .config
        .services_of(TopicKind::HandoverPlan)
        .first()
        .map(|s| s.to_string())
        .context("no HandoverPlan service in the config")?;
    let plans = probe(&p.node, &p.config, &p.names, &plan_service)?;

    let launcher = super::demo::start_launcher(&p.config.file, &prefix)?;
    let replayer = start_replay(&p, &source, &scan, a.rate, &prefix)?;
    let result = kill_each(&a, &victims, &probes, plans.as_ref(), launcher.pid.as_raw());
    replayer.signal(launcher::child::Signal::SIGTERM);
    launcher::child::wait(replayer.pid);
    super::demo::stop_launcher(launcher);
    let report = FaultReport {
        rate_hz: a.rate,
        rows: result?,
        target_ms: 1000.0,
    };
    if a.json {
        super::common::print_json(&report)?;
    } else {
        super::common::print_text(&report.render())?;
    }
    Ok(ExitCode::SUCCESS)
}

/// `regrasp replay SOURCE --loop` at `rate` frames per second as a child (stopped with
/// SIGTERM by the caller).
pub(super) fn start_replay(
    p: &super::common::Pipeline,
    source: &std::path::Path,
    scan: &super::demo::Scan,
    rate: f64,
    prefix: &str,
) -> Result<launcher::child::Child> {
    let recorded_hz = scan.rate_hz(rate);
    let exe = std::env::current_exe().context("locating the regrasp binary")?;
    let args: Vec<String> = [
        "replay".to_string(),
        source.display().to_string(),
        "--loop".into(),
        "--rate".into(),
        (rate / recorded_hz).to_string(),
        "--fps".into(),
        rate.to_string(),
        "--config".into(),
        p.config.file.display().to_string(),
        "--prefix".into(),
        prefix.to_string(),
    ]
    .into();
    Ok(launcher::child::spawn(&exe, &args, false)?)
}

fn sleep_draining(d: Duration, probes: &[Vec<Box<dyn Probe>>], plans: &dyn Probe) -> Result<u64> {
    let end = Instant::now() + d;
    let mut seen = 0;
    while Instant::now() < end {
        for ports in probes {
            for port in ports {
                port.newest_capture()?;
            }
        }
        seen += plans.newest_capture()?.is_some() as u64;
        std::thread::sleep(Duration::from_millis(5));
    }
    Ok(seen)
}

fn kill_each(
    a: &FaultBenchArgs,
    victims: &[runtime::config::ProcessConfig],
    probes: &[Vec<Box<dyn Probe>>],
    plans: &dyn Probe,
    launcher: i32,
) -> Result<Vec<FaultRow>> {
    let settle = Duration::from_secs_f64(a.settle_s);
    anyhow::ensure!(
        sleep_draining(settle, probes, plans)? > 0,
        "no plan came out in the first {:.1} s: the pipeline is not running (see above)",
        a.settle_s
    );
    let mut rows = Vec::new();
    for (v, ports) in victims.iter().zip(probes) {
        let Some(pid) = child_pid(launcher, &v.name) else {
            eprintln!("faults: `{}` is not running; skipped", v.name);
            continue;
        };
        eprintln!("faults: SIGKILL to `{}` (pid {pid})", v.name);
        let killed_at = monotonic_ns();
        nix::sys::signal::kill(
            nix::unistd::Pid::from_raw(pid),
            nix::sys::signal::Signal::SIGKILL,
        )
        .with_context(|| format!("killing `{}`", v.name))?;
        let (mut own, mut plan) = (None, None);
        let end = Instant::now() + Duration::from_secs_f64(a.timeout_s);
        while (own.is_none() || plan.is_none()) && Instant::now() < end {
            let now = monotonic_ns();
            let after = |c: Option<u64>| c.is_some_and(|c| c > killed_at);
            for port in ports {
                if own.is_none() && after(port.newest_capture()?) {
                    own = Some(now - killed_at);
                }
            }
            if plan.is_none() && after(plans.newest_capture()?) {
                plan = Some(now - killed_at);
            }
            std::thread::sleep(Duration::from_millis(2));
        }
        rows.push(FaultRow {
            process: v.name.clone(),
            killed_pid: pid,
            new_pid: child_pid(launcher, &v.name),
            own_output_ms: own.map(|n| n as f64 / 1e6),
            plans_ms: plan.map(|n| n as f64 / 1e6),
        });
        sleep_draining(settle, probes, plans)?;
    }
    Ok(rows)
}
