//! `regrasp-arm bench`: figures of the adapter on this host (a report, not a test).
//!
//! ```text
//! regrasp-arm bench [--seconds S] [--moves N] [--holds M] [--no-realtime]
//! ```
//!
//! 1. Wake-up lateness of the 500 Hz control loop (the real [`RtLoop`] with the simulated
//!    arms, a sequence always running, its reports drained) beside a bare `clock_nanosleep`
//!    loop at the same period and with the same real-time setup, measured in the same run in
//!    alternating rounds of `S` seconds (bare, loop, bare, loop).
//! 2. IPC command → first set-point change: a `regrasp-arm` process started with a private
//!    prefix; `N` small moves published as ArmCommands; for each, the time from the command's
//!    publish stamp to the control period that started it (its first changed set-point; the
//!    JointState of that period carries its time).
//! 3. Watchdog reaction: `M` times a long move, then its commanding node goes away; the time
//!    from then to the period in which the loop holds.
//!
//! Run it beside the pipeline (`regrasp demo` or `regrasp launch`) for figures under load.

use crate::backend::sim::SimBackend;
use crate::control::ToRt;
use crate::process::core;
use crate::rt::{Lateness, RtLoop, RtThread, queues, setup_realtime, sleep_until};
use crate::safety::Checker;
use crate::settings::{ArmSettings, RealtimeSettings};
use iceoryx2::prelude::*;
use robot::timing::Trajectory;
use robot::{JointVector, RobotModel, Side};
use runtime::{BoxError, PipelineConfig, Receiver, Sender};
use shared_types::clock::monotonic_ns;
use shared_types::{
    ArmCommand, ArmCommandMeta, ArmId, ArmMode, CommandKind, Header, JointState, JointWaypoint,
    ServiceNames,
};
use std::time::{Duration, Instant};

struct Options {
    seconds: f64,
    moves: usize,
    holds: usize,
    realtime: bool,
}

fn parse(args: &[String]) -> Result<Options, BoxError> {
    let mut o = Options {
        seconds: 10.0,
        moves: 30,
        holds: 10,
        realtime: true,
    };
    let mut it = args.iter();
    while let Some(a) = it.next() {
        let mut value = |name: &str| -> Result<String, BoxError> {
            it.next()
                .cloned()
                .ok_or_else(|| format!("{name} needs a value").into())
        };
        match a.as_str() {
            "--seconds" => o.seconds = value("--seconds")?.parse()?,
            "--moves" => o.moves = value("--moves")?.parse()?,
            "--holds" => o.holds = value("--holds")?.parse()?,
            "--no-realtime" => o.realtime = false,
            "-h" | "--help" => {
                println!("regrasp-arm bench [--seconds S] [--moves N] [--holds M] [--no-realtime]");
                std::process::exit(0);
            }
            other => return Err(format!("unknown argument `{other}`").into()),
        }
    }
    if !(o.seconds.is_finite() && o.seconds > 0.0) {
        return Err("--seconds must be > 0".into());
    }
    Ok(o)
}

/// Runs the bench with its arguments (those after `bench`).
pub fn main(args: &[String]) -> Result<(), BoxError> {
    let o = parse(args)?;
    let rt = RealtimeSettings {
        enabled: o.realtime,
        ..Default::default()
    };
    println!(
        "# regrasp-arm bench: 500 Hz, real-time setup {}",
        if o.realtime { "requested" } else { "off" }
    );
    let (bare, control) = wakeups(o.seconds, rt)?;
    let row = |name: &str, l: &Lateness| {
        println!(
            "{name:<22} n {:>6}  p50 {:>8.1} us  p99 {:>9.1} us  max {:>9.1} us",
            l.count,
            l.quantile_us(0.5),
            l.quantile_us(0.99),
            l.max_ns as f64 / 1000.0
        )
    };
    println!(
        "## wake-up lateness (alternating rounds of {} s)",
        o.seconds
    );
    row("bare clock_nanosleep", &bare);
    row("control loop", &control);
    println!(
        "control - bare: p50 {:+.1} us, p99 {:+.1} us",
        control.quantile_us(0.5) - bare.quantile_us(0.5),
        control.quantile_us(0.99) - bare.quantile_us(0.99)
    );
    let (latency, reaction) = over_ipc(&o)?;
    let stats = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        let q = |p: f64| v[((v.len() as f64 * p).ceil() as usize).clamp(1, v.len()) - 1];
        (q(0.5), q(0.99), v[v.len() - 1])
    };
    let mut latency = latency;
    let mut reaction = reaction;
    if !latency.is_empty() {
        let (p50, p99, max) = stats(&mut latency);
        println!(
            "## IPC command -> first set-point change: n {}  p50 {p50:.3} ms  p99 {p99:.3} ms  max {max:.3} ms",
            latency.len()
        );
    }
    if !reaction.is_empty() {
        let (p50, p99, max) = stats(&mut reaction);
        println!(
            "## watchdog reaction (commander gone -> holding, watchdog 20 ms): n {}  p50 {p50:.3} ms  p99 {p99:.3} ms  max {max:.3} ms",
            reaction.len()
        );
    }
    Ok(())
}

fn bare_loop(seconds: f64, period: u64, rt: RealtimeSettings) -> Result<Lateness, BoxError> {
    let h = std::thread::Builder::new()
        .name("bare-loop".into())
        .spawn(move || {
            let _ = setup_realtime(&rt);
            let mut l = Lateness::default();
            let n = (seconds * 1e9 / period as f64) as u64;
            let mut next = monotonic_ns() + period;
            for _ in 0..n {
                sleep_until(next);
                let now = monotonic_ns();
                l.record(now.saturating_sub(next));
                next += period;
                if now > next {
                    next += (now - next).div_ceil(period) * period;
                }
            }
            l
        })?;
    h.join().map_err(|_| "the bare loop panicked".into())
}

/// Alternating rounds: bare, loop, bare, loop.
fn wakeups(seconds: f64, rt: RealtimeSettings) -> Result<(Lateness, Lateness), BoxError> {
    let settings = ArmSettings::default();
    let period = settings.period_ns();
    let model = RobotModel::default_herb();
    let mut bare = Vec::new();
    let mut control = Vec::new();
    for _ in 0..2 {
        bare.push(bare_loop(seconds / 2.0, period, rt)?);
        control.push(control_round(seconds / 2.0, &settings, &model, rt)?);
    }
    Ok((Lateness::combine(&bare), Lateness::combine(&control)))
}

fn control_round(
    seconds: f64,
    settings: &ArmSettings,
    model: &RobotModel,
    rt: RealtimeSettings,
) -> Result<Lateness, BoxError> {
    let mut s = settings.clone();
    s.commander = String::new();
    let (mut cmd, lp_side) = queues();
    let lp = RtLoop::new(
        core(&s, model),
        SimBackend::new(model.clone(), s.sim),
        lp_side,
        s.publish_divisor,
    );
    let thread = RtThread::spawn(lp, s.period_ns(), rt)?;
    let checker = Checker::new(model.clone(), s.clone());
    let home = model.arm(Side::Right).home;
    let mut away = home;
    away[0] += 0.1;
    let end = Instant::now() + Duration::from_secs_f64(seconds);
    let mut at_home = true;
    let mut id = 1;
    let mut issued = 0u32;
    while Instant::now() < end {
        while let Ok(r) = cmd.from_rt.pop() {
            if let crate::rt::FromRt::Status(st) = r
                && st.mode == ArmMode::Ready
                && st.sequences_done == issued
            {
                let (from, to) = if at_home { (home, away) } else { (away, home) };
                let c = command(model, Side::Right, from, to, id);
                let measured = [st.measured[0].q, st.measured[1].q];
                if let Ok(seq) = checker.build(&[c], &measured)
                    && cmd.to_rt.push(ToRt::Execute(Box::new(seq))).is_ok()
                {
                    at_home = !at_home;
                    id += 1;
                    issued += 1;
                }
            }
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    let (_, report) = thread.stop().ok_or("the control loop panicked")?;
    Ok(report.lateness)
}

fn command(
    model: &RobotModel,
    side: Side,
    from: JointVector,
    to: JointVector,
    id: u64,
) -> crate::safety::Command {
    let waypoints = waypoints(model, side, from, to);
    crate::safety::Command {
        meta: meta(side, id),
        arm: side.into(),
        waypoints,
    }
}

fn waypoints(
    model: &RobotModel,
    side: Side,
    from: JointVector,
    to: JointVector,
) -> Vec<JointWaypoint> {
    let tr = Trajectory::through(model.arm(side), &[from, to]).expect("a timed move");
    tr.sample(0.02)
        .expect("sampled")
        .into_iter()
        .map(|p| JointWaypoint {
            time_s: p.t,
            q: p.q,
            qd: p.qd,
            hand_close: 0.0,
        })
        .collect()
}

fn meta(side: Side, id: u64) -> ArmCommandMeta {
    ArmCommandMeta {
        header: Header::new(id, 0),
        arm: ArmId::from(side).into(),
        step: 1,
        kind: CommandKind::Trajectory.into(),
        index: 0,
        count: 1,
        _reserved: 0,
        sequence: id,
    }
}

const COMMANDER: &str = "arm_bench_commander";

fn config(prefix: &str, realtime: bool) -> String {
    format!(
        r#"
[pipeline]
prefix = "{prefix}"

[services.arm_command]
type = "ArmCommand"
queue = "fifo"
depth = 16
max_elements = 512

[services.joint_state]
type = "JointState"
queue = "fifo"
depth = 64
max_elements = 2

[[process]]
name = "arm"
command = "regrasp-arm"
inputs = {{ commands = "arm_command" }}
outputs = {{ state = "joint_state" }}

[process.settings]
publish_divisor = 1
commander = "{COMMANDER}"

[process.settings.realtime]
enabled = {realtime}
"#
    )
}

struct Child(std::process::Child);

impl Drop for Child {
    fn drop(&mut self) {
        // SAFETY: kill(2) on our own child's pid.
        unsafe {
            libc::kill(self.0.id() as i32, libc::SIGTERM);
        }
        let _ = self.0.wait();
    }
}

type Sample = (shared_types::JointStateMeta, [JointVector; 2]);

fn next_state(rx: &Receiver<JointState>, deadline: Instant) -> Result<Sample, BoxError> {
    while Instant::now() < deadline {
        if let Some(s) = rx.receive()? {
            let q = [s.payload()[0].q, s.payload()[1].q];
            return Ok((*s.user_header(), q));
        }
        std::thread::sleep(Duration::from_micros(200));
    }
    Err("no JointState from the arm process".into())
}

fn latest(rx: &Receiver<JointState>) -> Result<Sample, BoxError> {
    let deadline = Instant::now() + Duration::from_secs(30);
    let mut last = next_state(rx, deadline)?;
    while let Some(s) = rx.receive()? {
        last = (*s.user_header(), [s.payload()[0].q, s.payload()[1].q]);
    }
    Ok(last)
}

fn wait_state(
    rx: &Receiver<JointState>,
    mut until: impl FnMut(&Sample) -> bool,
) -> Result<Sample, BoxError> {
    let deadline = Instant::now() + Duration::from_secs(30);
    loop {
        let s = next_state(rx, deadline)?;
        if until(&s) {
            return Ok(s);
        }
    }
}

fn node(name: &str) -> Result<Node<runtime::Ipc>, BoxError> {
    Ok(NodeBuilder::new()
        .name(&NodeName::new(name).map_err(|e| format!("{e:?}"))?)
        .create::<runtime::Ipc>()
        .map_err(|e| format!("{e:?}"))?)
}

/// Publishes one command; returns the time just before the publish (ns).
fn publish(
    tx: &Sender<ArmCommand>,
    m: ArmCommandMeta,
    w: &[JointWaypoint],
) -> Result<u64, BoxError> {
    let stamp = monotonic_ns();
    tx.publish(w.len(), |meta, data| -> Result<(), ()> {
        let header = meta.header;
        *meta = m;
        meta.header = header;
        data.copy_from_slice(w);
        Ok(())
    })?
    .map_err(|_| "fill")?;
    Ok(stamp)
}

/// Command latency and watchdog reaction through a `regrasp-arm` process.
fn over_ipc(o: &Options) -> Result<(Vec<f64>, Vec<f64>), BoxError> {
    iceoryx2::prelude::set_log_level(LogLevel::Error);
    let dir = std::env::temp_dir().join(format!("regrasp_arm_bench_{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let prefix = format!("arm_bench_{}", std::process::id());
    let file = dir.join("pipeline.toml");
    std::fs::write(&file, config(&prefix, o.realtime))?;
    let exe = std::env::current_exe()?;
    let _child = Child(
        std::process::Command::new(exe)
            .args([
                "--config",
                file.to_str().ok_or("path")?,
                "--name",
                "arm",
                "--prefix",
                &prefix,
            ])
            .env("RUST_LOG", "warn")
            .spawn()?,
    );
    let cfg = PipelineConfig::load(&file)?;
    let names = ServiceNames::new(&prefix)?;
    let observer = node("arm_bench_observer")?;
    let rx = Receiver::<JointState>::open(&observer, &cfg, &names, "joint_state")?;
    let model = RobotModel::default_herb();
    let mut latency = Vec::new();
    let mut reaction = Vec::new();
    let mut id = 1000u64;
    {
        let commander = node(COMMANDER)?;
        let tx = Sender::<ArmCommand>::open(&commander, &cfg, &names, "arm_command")?;
        let ready = wait_state(&rx, |s| s.0.mode() == Ok(ArmMode::Ready))?;
        let mut q = ready.1[0];
        for k in 0..o.moves {
            let mut to = q;
            to[0] += if k % 2 == 0 { 0.02 } else { -0.02 };
            id += 1;
            let w = waypoints(&model, Side::Right, q, to);
            let sent = publish(&tx, meta(Side::Right, id), &w)?;
            let started = wait_state(&rx, |s| s.0.sequence == id)?;
            latency.push(started.0.header.capture_ns.saturating_sub(sent) as f64 * 1e-6);
            let done = wait_state(&rx, |s| {
                s.0.mode() == Ok(ArmMode::Ready) && (s.1[0][0] - to[0]).abs() < 1e-5
            })?;
            q = done.1[0];
        }
    }
    for _ in 0..o.holds {
        let commander = node(COMMANDER)?;
        let tx = Sender::<ArmCommand>::open(&commander, &cfg, &names, "arm_command")?;
        // the arms come to rest after the last hold
        std::thread::sleep(Duration::from_millis(1500));
        let s = latest(&rx)?;
        let q = s.1[1];
        let mut to = q;
        to[3] += if q[3] > 2.0 { -0.6 } else { 0.6 };
        id += 1;
        publish(
            &tx,
            meta(Side::Left, id),
            &waypoints(&model, Side::Left, q, to),
        )?;
        wait_state(&rx, |s| {
            s.0.sequence == id && s.0.mode() == Ok(ArmMode::Executing)
        })?;
        std::thread::sleep(Duration::from_millis(200));
        // from the moment it starts to go away
        let gone = monotonic_ns();
        drop(tx);
        drop(commander);
        let held = wait_state(&rx, |s| s.0.mode() == Ok(ArmMode::Holding))?;
        reaction.push(held.0.header.capture_ns.saturating_sub(gone) as f64 * 1e-6);
    }
    let _ = std::fs::remove_dir_all(&dir);
    Ok((latency, reaction))
}
