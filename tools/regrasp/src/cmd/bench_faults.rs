//! `regrasp bench faults`: each process of the set killed with SIGKILL in turn while frames
//! flow; how long until the launcher's restart has it publishing again (a message on one of
//! its outputs captured after the kill) and until plans come out again, and what the arms did
//! meanwhile (modes, speed, motion, commands received).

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
    /// Run with the planner executing its plans (its `execute` switched on in a copy of the
    /// config written beside it for the run): the arms move, and the report shows what they do
    /// while each process is down (with the planner down: holding, no commands).
    #[arg(long)]
    pub execute: bool,
    #[command(flatten)]
    pub pipeline: PipelineArgs,
}

/// A copy of a pipeline config with the planner's `execute` on, beside the original (so its
/// relative paths resolve the same), removed when dropped.
struct ExecutingConfig(PathBuf);

impl ExecutingConfig {
    fn write(config: &std::path::Path) -> Result<ExecutingConfig> {
        let text = std::fs::read_to_string(config)
            .with_context(|| format!("reading {}", config.display()))?;
        let mut doc: toml::Table = text
            .parse()
            .with_context(|| format!("{}: not TOML", config.display()))?;
        let planner = doc
            .get_mut("process")
            .and_then(|v| v.as_array_mut())
            .and_then(|ps| {
                ps.iter_mut()
                    .filter_map(|p| p.as_table_mut())
                    .find(|p| p.get("name").and_then(|n| n.as_str()) == Some("planner"))
            })
            .with_context(|| format!("{}: no [[process]] named `planner`", config.display()))?;
        let settings = planner
            .entry("settings")
            .or_insert_with(|| toml::Value::Table(Default::default()))
            .as_table_mut()
            .with_context(|| format!("{}: process.settings of `planner`", config.display()))?;
        settings.insert("execute".into(), toml::Value::Boolean(true));
        let name = config
            .file_name()
            .map_or("pipeline.toml".into(), |n| n.to_string_lossy().into_owned());
        let path = config.with_file_name(format!(".{name}.execute-{}.toml", std::process::id()));
        std::fs::write(&path, toml::to_string(&doc)?)
            .with_context(|| format!("writing {}", path.display()))?;
        Ok(ExecutingConfig(path))
    }
}

impl Drop for ExecutingConfig {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.0);
    }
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
    /// What the arms did from the SIGKILL until the process (or the plans) were back.
    pub arms: ArmsDuringOutage,
}

/// The arms from a SIGKILL until the process publishes again (or plans come out again), from
/// the adapter's joint states and the arm commands on the wire: with the planner down nothing
/// may command them, and the adapter, which supervises the planner, holds a running sequence.
#[derive(Debug, Default, Clone, Serialize)]
pub struct ArmsDuringOutage {
    /// Joint states received.
    pub states: u64,
    /// Modes reported (snake_case names, in the order first seen).
    pub modes: Vec<String>,
    /// Largest joint speed reported (rad/s).
    pub max_speed_rad_s: f64,
    /// Largest joint displacement from the first state after the SIGKILL (rad).
    pub max_motion_rad: f64,
    /// Arm commands published.
    pub commands: u64,
    /// The first state after the SIGKILL, which the motion counts from.
    #[serde(skip)]
    start: Option<Vec<ArmJointState>>,
}

impl ArmsDuringOutage {
    fn add_state(&mut self, mode: Result<ArmMode, UnknownValue>, arms: &[ArmJointState]) {
        self.states += 1;
        let name = mode.map_or("unknown", ArmMode::name).to_string();
        if !self.modes.contains(&name) {
            self.modes.push(name);
        }
        let start = self.start.get_or_insert_with(|| arms.to_vec());
        for (a, s) in arms.iter().zip(start.iter()) {
            for j in 0..a.q.len() {
                self.max_speed_rad_s = self.max_speed_rad_s.max(a.qd[j].abs());
                self.max_motion_rad = self.max_motion_rad.max((a.q[j] - s.q[j]).abs());
            }
        }
    }

    fn summary(&self) -> String {
        if self.states == 0 {
            return format!("no joint state, {} cmds", self.commands);
        }
        format!(
            "{} ≤{:.3} rad/s Δq {:.3} rad, {} cmds",
            self.modes.join("/"),
            self.max_speed_rad_s,
            self.max_motion_rad,
            self.commands
        )
    }
}

/// Subscriptions to the arms' joint states and commands.
struct ArmWatch {
    states: Option<Receiver<JointState>>,
    commands: Option<Receiver<ArmCommand>>,
}

impl ArmWatch {
    fn open(p: &super::common::Pipeline) -> Result<ArmWatch> {
        let first = |kind| p.config.services_of(kind).first().map(|s| s.to_string());
        Ok(ArmWatch {
            states: first(TopicKind::JointState)
                .map(|s| Receiver::open(&p.node, &p.config, &p.names, &s))
                .transpose()?,
            commands: first(TopicKind::ArmCommand)
                .map(|s| Receiver::open(&p.node, &p.config, &p.names, &s))
                .transpose()?,
        })
    }

    /// Takes what arrived since the last look into `out` (or drops it, with `None`).
    fn drain(&self, mut out: Option<&mut ArmsDuringOutage>) -> Result<()> {
        if let Some(rx) = &self.states {
            while let Some(s) = rx.receive()? {
                if let Some(o) = out.as_mut() {
                    o.add_state(s.user_header().mode(), s.payload());
                }
            }
        }
        if let Some(rx) = &self.commands {
            while rx.receive()?.is_some() {
                if let Some(o) = out.as_mut() {
                    o.commands += 1;
                }
            }
        }
        Ok(())
    }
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
            "{:<12} {:>8} {:>8} {:>14} {:>12}  arms until it is back",
            "process", "pid", "new pid", "own output", "plans"
        );
        let ms = |v: Option<f64>| v.map_or("not resumed".into(), |v| format!("{v:.0} ms"));
        for r in &self.rows {
            let _ = writeln!(
                s,
                "{:<12} {:>8} {:>8} {:>14} {:>12}  {}",
                r.process,
                r.killed_pid,
                r.new_pid.map_or("-".into(), |p| p.to_string()),
                ms(r.own_output_ms),
                ms(r.plans_ms),
                r.arms.summary()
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
    // kept to the end of the run: the launched stages read it
    let executing = a
        .execute
        .then(|| ExecutingConfig::write(&a.pipeline.config))
        .transpose()?;
    let mut pipeline = a.pipeline.clone();
    if let Some(c) = &executing {
        pipeline.config = c.0.clone();
    }
    let super::demo::BenchSetup {
        source,
        scan,
        prefix,
        p,
        ..
    } = super::demo::bench_setup(a.recording.as_deref(), &a.sample, &pipeline, "faults")?;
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
    let arms = ArmWatch::open(&p)?;

    let launcher = super::demo::start_launcher(&p.config.file, &prefix)?;
    let replayer = start_replay(&p, &source, &scan, a.rate, &prefix)?;
    let result = kill_each(
        &a,
        &victims,
        &probes,
        plans.as_ref(),
        &arms,
        launcher.pid.as_raw(),
    );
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

fn sleep_draining(
    d: Duration,
    probes: &[Vec<Box<dyn Probe>>],
    plans: &dyn Probe,
    arms: &ArmWatch,
) -> Result<u64> {
    let end = Instant::now() + d;
    let mut seen = 0;
    while Instant::now() < end {
        arms.drain(None)?;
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
    arms: &ArmWatch,
    launcher: i32,
) -> Result<Vec<FaultRow>> {
    let settle = Duration::from_secs_f64(a.settle_s);
    anyhow::ensure!(
        sleep_draining(settle, probes, plans, arms)? > 0,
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
        let mut outage = ArmsDuringOutage::default();
        let end = Instant::now() + Duration::from_secs_f64(a.timeout_s);
        while (own.is_none() || plan.is_none()) && Instant::now() < end {
            // the arms until the process (or the plans) are back
            let watching = own.is_none() && plan.is_none();
            let commands_before = outage.commands;
            if watching {
                arms.drain(Some(&mut outage))?;
            }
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
            // a planner publishes its plan, then the plan's commands: commands taken in the
            // look that first sees the restarted planner's plan are its own
            if watching && (own.is_some() || plan.is_some()) {
                outage.commands = commands_before;
            }
            std::thread::sleep(Duration::from_millis(2));
        }
        rows.push(FaultRow {
            process: v.name.clone(),
            killed_pid: pid,
            new_pid: child_pid(launcher, &v.name),
            own_output_ms: own.map(|n| n as f64 / 1e6),
            plans_ms: plan.map(|n| n as f64 / 1e6),
            arms: outage,
        });
        sleep_draining(settle, probes, plans, arms)?;
    }
    Ok(rows)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn arm(q0: f64, qd0: f64) -> ArmJointState {
        let mut s = ArmJointState::default();
        s.q[0] = q0;
        s.qd[0] = qd0;
        s
    }

    #[test]
    fn the_executing_copy_of_the_config_loads_with_execute_on_and_is_removed() {
        let shipped =
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/pipeline.toml");
        let planner = |cfg: &std::path::Path| {
            let cfg = runtime::PipelineConfig::load(cfg).unwrap();
            super::super::perceive::settings::<planner::stage::PlannerSettings>(&cfg, "planner")
                .unwrap()
        };
        assert!(
            !planner(&shipped).execute,
            "the shipped config does not execute"
        );
        let copy = ExecutingConfig::write(&shipped).unwrap();
        let path = copy.0.clone();
        assert_eq!(path.parent(), shipped.parent());
        let s = planner(&path);
        assert!(s.execute);
        // everything else as shipped
        assert_eq!(s.max_pairs, planner(&shipped).max_pairs);
        drop(copy);
        assert!(!path.exists());
        // a config without a planner is named
        let dir = tempfile::tempdir().unwrap();
        let bare = dir.path().join("p.toml");
        std::fs::write(&bare, "[pipeline]\nprefix = \"x\"\n").unwrap();
        let e = ExecutingConfig::write(&bare).err().unwrap().to_string();
        assert!(e.contains("`planner`"), "{e}");
    }

    #[test]
    fn the_outage_keeps_modes_in_order_and_the_largest_speed_and_motion() {
        let mut o = ArmsDuringOutage::default();
        o.add_state(Ok(ArmMode::Executing), &[arm(0.5, 0.3), arm(0.0, 0.0)]);
        o.add_state(Ok(ArmMode::Holding), &[arm(0.6, -0.4), arm(-0.2, 0.1)]);
        o.add_state(Ok(ArmMode::Executing), &[arm(0.55, 0.0), arm(-0.1, 0.0)]);
        assert_eq!(o.states, 3);
        assert_eq!(o.modes, ["executing", "holding"]);
        assert!((o.max_speed_rad_s - 0.4).abs() < 1e-12);
        assert!((o.max_motion_rad - 0.2).abs() < 1e-12);
        assert!(o.summary().starts_with("executing/holding"));
        assert_eq!(
            ArmsDuringOutage::default().summary(),
            "no joint state, 0 cmds"
        );
    }
}
