//! Start, supervise, stop.

use crate::backoff;
use crate::child::{self, Child, Exit, ReadyState};
use crate::resolve::resolve;
use anyhow::{Context as _, Result};
use nix::poll::{PollFd, PollFlags, PollTimeout, poll};
use nix::sys::signal::Signal;
use nix::sys::wait::{WaitPidFlag, WaitStatus, waitpid};
use nix::unistd::Pid;
use runtime::config::{PipelineConfig, ProcessConfig, RestartPolicy};
use std::io::Read;
use std::os::fd::AsFd;
use std::os::unix::net::UnixStream;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

#[derive(Debug, Clone)]
pub struct LaunchOptions {
    pub config_path: PathBuf,
    /// Service-name prefix for the whole set (overrides `pipeline.prefix`).
    pub prefix: Option<String>,
    /// Overrides `pipeline.ready_timeout_s`.
    pub ready_timeout: Option<Duration>,
    /// Where sibling binaries live (the directory of the `regrasp` executable).
    pub bin_dir: PathBuf,
    /// Stop the whole set when this process exits, and exit with its status.
    pub exit_with: Option<String>,
    /// Processes to start although their entry says `enabled = false`.
    pub with: Vec<String>,
}

#[derive(Debug, Clone, PartialEq, Eq)]
pub enum LaunchOutcome {
    /// SIGINT/SIGTERM asked for shutdown; everything stopped.
    Stopped,
    /// The `exit_with` process ended.
    ExitedWith(String, Exit),
    /// A required process could not start or gave up restarting.
    Failed(String),
}

impl LaunchOutcome {
    pub fn exit_code(&self) -> i32 {
        match self {
            LaunchOutcome::Stopped => 0,
            LaunchOutcome::ExitedWith(_, Exit::Code(c)) => *c,
            LaunchOutcome::ExitedWith(_, Exit::Signal(s)) => 128 + s,
            LaunchOutcome::Failed(_) => 1,
        }
    }
}

#[derive(Debug)]
enum State {
    Running,
    Backoff(Instant),
    Down,
}

struct Proc {
    cfg: ProcessConfig,
    binary: PathBuf,
    args: Vec<String>,
    child: Option<Child>,
    state: State,
    restarts: u32,
    /// When the current run reported ready (or started, without readiness).
    ready_at: Option<Instant>,
}

struct Signals {
    stop: Arc<AtomicBool>,
    wake: UnixStream,
}

impl Signals {
    fn install() -> Result<Signals> {
        let stop = Arc::new(AtomicBool::new(false));
        let (wake, writer) = UnixStream::pair()?;
        wake.set_nonblocking(true)?;
        for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
            signal_hook::flag::register(sig, stop.clone())?;
        }
        for sig in [
            signal_hook::consts::SIGINT,
            signal_hook::consts::SIGTERM,
            signal_hook::consts::SIGCHLD,
        ] {
            signal_hook::low_level::pipe::register(sig, writer.try_clone()?)?;
        }
        Ok(Signals { stop, wake })
    }

    fn drain(&self) {
        let mut buf = [0u8; 64];
        while let Ok(n) = (&self.wake).read(&mut buf) {
            if n == 0 {
                break;
            }
        }
    }

    fn stopping(&self) -> bool {
        self.stop.load(Ordering::SeqCst)
    }
}

fn status(tag: &str, name: &str, pid: Option<Pid>, detail: &str) {
    let pid = pid
        .map(|p| format!("pid {:<7}", p.as_raw()))
        .unwrap_or_else(|| " ".repeat(11));
    println!(
        "  {:<10} {:<16} {} {}",
        format!("[{tag}]"),
        name,
        pid,
        detail
    );
}

struct Supervisor {
    procs: Vec<Proc>,
    signals: Signals,
    ready_timeout: Duration,
    shutdown_timeout: Duration,
    exit_with: Option<String>,
    /// What another process's exit decided while one was starting (the first such).
    pending: Option<LaunchOutcome>,
}

enum StartResult {
    Ready,
    Failed(String),
    Stopping,
}

impl Supervisor {
    /// Reaps every exited child; returns (index, exit) pairs.
    fn reap(&mut self) -> Vec<(usize, Exit)> {
        let mut out = Vec::new();
        loop {
            match waitpid(Pid::from_raw(-1), Some(WaitPidFlag::WNOHANG)) {
                Ok(WaitStatus::Exited(pid, code)) => {
                    self.note_exit(pid, Exit::Code(code), &mut out)
                }
                Ok(WaitStatus::Signaled(pid, sig, _)) => {
                    self.note_exit(pid, Exit::Signal(sig as i32), &mut out)
                }
                Ok(WaitStatus::StillAlive) | Err(_) => break,
                Ok(_) => continue,
            }
        }
        out
    }

    fn note_exit(&mut self, pid: Pid, exit: Exit, out: &mut Vec<(usize, Exit)>) {
        if let Some(i) = self
            .procs
            .iter()
            .position(|p| p.child.as_ref().is_some_and(|c| c.pid == pid))
        {
            self.procs[i].child = None;
            self.procs[i].state = State::Down;
            out.push((i, exit));
        }
    }

    /// Spawns process `i` and waits for its readiness.
    fn start(&mut self, i: usize) -> StartResult {
        let started = Instant::now();
        let p = &mut self.procs[i];
        let child = match child::spawn(&p.binary, &p.args, p.cfg.notify_ready) {
            Ok(c) => c,
            Err(e) => {
                return StartResult::Failed(format!("cannot start {}: {e}", p.binary.display()));
            }
        };
        let pid = child.pid;
        p.child = Some(child);
        p.state = State::Running;
        let deadline = started + self.ready_timeout;
        loop {
            if self.signals.stopping() {
                return StartResult::Stopping;
            }
            let Some(child) = self.procs[i].child.as_mut() else {
                return StartResult::Failed("exited before reporting ready".into());
            };
            let Some(pipe) = child.ready_pipe.as_ref() else {
                break;
            };
            let now = Instant::now();
            if now >= deadline {
                child.signal(Signal::SIGKILL);
                let _ = waitpid(pid, None);
                self.procs[i].child = None;
                self.procs[i].state = State::Down;
                return StartResult::Failed(format!(
                    "not ready within {:.1} s (pipeline.ready_timeout_s)",
                    self.ready_timeout.as_secs_f64()
                ));
            }
            let timeout = PollTimeout::try_from(deadline - now).unwrap_or(PollTimeout::MAX);
            let mut fds = [
                PollFd::new(pipe.as_fd(), PollFlags::POLLIN),
                PollFd::new(self.signals.wake.as_fd(), PollFlags::POLLIN),
            ];
            let _ = poll(&mut fds, timeout);
            let pipe_ready = fds[0].revents().is_some_and(|r| !r.is_empty());
            let woke = fds[1].revents().is_some_and(|r| !r.is_empty());
            if pipe_ready {
                match child.read_ready() {
                    ReadyState::Ready => break,
                    ReadyState::Pending => {}
                    ReadyState::Closed => {
                        // Closed without READY: it is exiting. SIGKILL is a no-op on a process
                        // that already exited and guarantees the wait below returns.
                        child.signal(Signal::SIGKILL);
                        let how = match waitpid(pid, None) {
                            Ok(WaitStatus::Exited(_, c)) => Exit::Code(c).to_string(),
                            Ok(WaitStatus::Signaled(_, s, _)) => Exit::Signal(s as i32).to_string(),
                            _ => "closed its readiness pipe".to_string(),
                        };
                        self.procs[i].child = None;
                        self.procs[i].state = State::Down;
                        return StartResult::Failed(format!("{how} before reporting ready"));
                    }
                }
            }
            if woke {
                self.signals.drain();
                for (j, exit) in self.reap() {
                    if j == i {
                        return StartResult::Failed(format!("{exit} before reporting ready"));
                    }
                    // Another process ended meanwhile: what that decides (a required stage
                    // failed, the `--exit-with` process ended) stops the launch as it would
                    // have outside a start.
                    if let Some(o) = self.handle_exit(j, exit) {
                        self.pending.get_or_insert(o);
                    }
                }
                if self.pending.is_some() {
                    return StartResult::Stopping;
                }
            }
        }
        self.procs[i].ready_at = Some(Instant::now());
        let p = &self.procs[i];
        let restart = if p.restarts > 0 {
            format!(" (restart {})", p.restarts)
        } else {
            String::new()
        };
        status(
            "ready",
            &p.cfg.name,
            Some(pid),
            &format!("{:.2} s{restart}", started.elapsed().as_secs_f64()),
        );
        StartResult::Ready
    }

    /// Decides what happens after process `i` exited.
    fn handle_exit(&mut self, i: usize, exit: Exit) -> Option<LaunchOutcome> {
        let p = &mut self.procs[i];
        let ran = p.ready_at.take().map(|t| t.elapsed());
        p.restarts = restarts_after_run(p.restarts, ran, p.cfg.healthy_after_s);
        if self.exit_with.as_deref() == Some(p.cfg.name.as_str()) {
            status("exited", &p.cfg.name, None, &exit.to_string());
            return Some(LaunchOutcome::ExitedWith(p.cfg.name.clone(), exit));
        }
        let restart = match p.cfg.restart {
            RestartPolicy::Never => false,
            RestartPolicy::OnFailure => !exit.success(),
            RestartPolicy::Always => true,
        };
        if !restart {
            status(
                "exited",
                &p.cfg.name,
                None,
                &format!("{exit}; restart = {:?}: not restarted", p.cfg.restart),
            );
            if p.cfg.required && !exit.success() {
                return Some(LaunchOutcome::Failed(format!(
                    "required process `{}` failed ({exit})",
                    p.cfg.name
                )));
            }
            return None;
        }
        if p.restarts >= p.cfg.max_restarts {
            status(
                "failed",
                &p.cfg.name,
                None,
                &format!(
                    "{exit}; gave up after {} restarts (max_restarts)",
                    p.restarts
                ),
            );
            if p.cfg.required {
                return Some(LaunchOutcome::Failed(format!(
                    "required process `{}` kept failing",
                    p.cfg.name
                )));
            }
            return None;
        }
        let delay = backoff::delay(p.cfg.backoff_ms, p.cfg.backoff_max_ms, p.restarts);
        status(
            "exited",
            &p.cfg.name,
            None,
            &format!(
                "{exit}; restarting in {:.2} s ({}/{})",
                delay.as_secs_f64(),
                p.restarts + 1,
                p.cfg.max_restarts
            ),
        );
        p.state = State::Backoff(Instant::now() + delay);
        None
    }

    fn supervise(&mut self) -> LaunchOutcome {
        loop {
            if self.signals.stopping() {
                return LaunchOutcome::Stopped;
            }
            // Restarts that are due.
            let now = Instant::now();
            for i in 0..self.procs.len() {
                if let State::Backoff(at) = self.procs[i].state
                    && at <= now
                {
                    self.procs[i].restarts += 1;
                    match self.start(i) {
                        StartResult::Ready => {}
                        StartResult::Stopping => {
                            return self.pending.take().unwrap_or(LaunchOutcome::Stopped);
                        }
                        StartResult::Failed(why) => {
                            status("failed", &self.procs[i].cfg.name, None, &why);
                            if let Some(o) = self.handle_exit(i, Exit::Code(-1)) {
                                return o;
                            }
                        }
                    }
                }
            }
            let next = self
                .procs
                .iter()
                .filter_map(|p| {
                    if let State::Backoff(at) = p.state {
                        Some(at)
                    } else {
                        None
                    }
                })
                .min();
            let timeout = match next {
                Some(at) => PollTimeout::try_from(at.saturating_duration_since(Instant::now()))
                    .unwrap_or(PollTimeout::MAX),
                None => PollTimeout::NONE,
            };
            let mut fds = [PollFd::new(self.signals.wake.as_fd(), PollFlags::POLLIN)];
            let _ = poll(&mut fds, timeout);
            self.signals.drain();
            for (i, exit) in self.reap() {
                if let Some(o) = self.handle_exit(i, exit) {
                    return o;
                }
            }
        }
    }

    /// SIGTERM to every child (last started first), SIGKILL after the timeout, reap all.
    fn shutdown(&mut self) {
        let live: Vec<usize> = (0..self.procs.len())
            .filter(|&i| self.procs[i].child.is_some())
            .collect();
        if live.is_empty() {
            return;
        }
        for &i in live.iter().rev() {
            if let Some(c) = &self.procs[i].child {
                c.signal(Signal::SIGTERM);
            }
        }
        let deadline = Instant::now() + self.shutdown_timeout;
        while self.procs.iter().any(|p| p.child.is_some()) && Instant::now() < deadline {
            let timeout = PollTimeout::try_from(deadline.saturating_duration_since(Instant::now()))
                .unwrap_or(PollTimeout::MAX);
            let mut fds = [PollFd::new(self.signals.wake.as_fd(), PollFlags::POLLIN)];
            let _ = poll(&mut fds, timeout);
            self.signals.drain();
            for (i, exit) in self.reap() {
                status("stopped", &self.procs[i].cfg.name, None, &exit.to_string());
            }
        }
        for p in self.procs.iter_mut() {
            if let Some(c) = p.child.take() {
                c.signal(Signal::SIGKILL);
                let _ = waitpid(c.pid, None);
                status(
                    "killed",
                    &p.cfg.name,
                    Some(c.pid),
                    &format!(
                        "did not stop within {:.1} s",
                        self.shutdown_timeout.as_secs_f64()
                    ),
                );
            }
        }
    }
}

/// Launches the process set of `cfg` and supervises it until a signal, a failure, or the
/// `exit_with` process ends.
pub fn launch(cfg: &PipelineConfig, opts: &LaunchOptions) -> Result<LaunchOutcome> {
    let prefix = opts
        .prefix
        .clone()
        .unwrap_or_else(|| cfg.pipeline.prefix.clone());
    shared_types::names::validate_name(&prefix).map_err(|m| anyhow::anyhow!("--prefix: {m}"))?;
    if cfg.processes.is_empty() {
        anyhow::bail!("{}: no [[process]] entries to launch", cfg.file.display());
    }
    if let Some(name) = &opts.exit_with {
        cfg.process(name)?;
    }
    for name in &opts.with {
        cfg.process(name)?;
    }
    let config_abs = std::fs::canonicalize(&opts.config_path)
        .with_context(|| format!("{}", opts.config_path.display()))?;
    let mut procs = Vec::new();
    for p in &cfg.processes {
        if !p.enabled && !opts.with.contains(&p.name) {
            println!(
                "regrasp launch: skipping `{}` (enabled = false; `--with {}` starts it)",
                p.name, p.name
            );
            continue;
        }
        let binary = resolve(&p.command, &opts.bin_dir).ok_or_else(|| {
            anyhow::anyhow!(
                "{}: process `{}`: command `{}` not found beside {} or on PATH",
                cfg.file.display(),
                p.name,
                p.command,
                opts.bin_dir.display()
            )
        })?;
        let mut args = p.args.clone();
        args.extend([
            "--config".into(),
            config_abs.display().to_string(),
            "--name".into(),
            p.name.clone(),
            "--prefix".into(),
            prefix.clone(),
        ]);
        procs.push(Proc {
            cfg: p.clone(),
            binary,
            args,
            child: None,
            state: State::Down,
            restarts: 0,
            ready_at: None,
        });
    }
    runtime::hygiene::cleanup_dead_nodes();
    let mut sup = Supervisor {
        procs,
        signals: Signals::install()?,
        ready_timeout: opts
            .ready_timeout
            .unwrap_or(Duration::from_secs_f64(cfg.pipeline.ready_timeout_s)),
        shutdown_timeout: Duration::from_secs_f64(cfg.pipeline.shutdown_timeout_s),
        exit_with: opts.exit_with.clone(),
        pending: None,
    };
    println!(
        "regrasp launch: {} process(es) from {} with prefix `{prefix}`",
        sup.procs.len(),
        cfg.file.display()
    );
    let t0 = Instant::now();
    let mut outcome = None;
    for i in 0..sup.procs.len() {
        match sup.start(i) {
            StartResult::Ready => {}
            StartResult::Stopping => {
                outcome = Some(sup.pending.take().unwrap_or(LaunchOutcome::Stopped));
                break;
            }
            StartResult::Failed(why) => {
                let name = sup.procs[i].cfg.name.clone();
                status("failed", &name, None, &why);
                if sup.procs[i].cfg.required {
                    outcome = Some(LaunchOutcome::Failed(format!(
                        "required process `{name}` could not start: {why}"
                    )));
                    break;
                }
            }
        }
    }
    let outcome = match outcome {
        Some(o) => o,
        None => {
            let running = sup.procs.iter().filter(|p| p.child.is_some()).count();
            println!(
                "  {running} of {} process(es) ready in {:.2} s; Ctrl-C stops them all",
                sup.procs.len(),
                t0.elapsed().as_secs_f64()
            );
            // A launcher started by another launcher (or by `regrasp demo`) reports ready too.
            if let Err(e) = runtime::readiness::notify_ready() {
                tracing::warn!("could not report readiness: {e}");
            }
            sup.supervise()
        }
    };
    sup.shutdown();
    runtime::hygiene::cleanup_dead_nodes();
    match &outcome {
        LaunchOutcome::Stopped => println!("regrasp launch: stopped"),
        LaunchOutcome::ExitedWith(n, e) => {
            println!("regrasp launch: `{n}` ended ({e}); stopped the rest")
        }
        LaunchOutcome::Failed(why) => eprintln!("regrasp launch: {why}"),
    }
    Ok(outcome)
}

/// The restart count after a run of `ran` (None: it never reported ready): a run of at least
/// `healthy_after_s` seconds starts the count, and with it the back-off, again from zero.
fn restarts_after_run(restarts: u32, ran: Option<Duration>, healthy_after_s: f64) -> u32 {
    match ran {
        Some(d) if d.as_secs_f64() >= healthy_after_s => 0,
        _ => restarts,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_healthy_run_resets_the_restart_count() {
        let s = Duration::from_secs_f64;
        assert_eq!(restarts_after_run(4, Some(s(10.0)), 10.0), 0);
        assert_eq!(restarts_after_run(4, Some(s(9.9)), 10.0), 4);
        // never ready: a crash loop keeps counting
        assert_eq!(restarts_after_run(4, None, 10.0), 4);
        assert_eq!(restarts_after_run(0, Some(s(0.0)), 0.0), 0);
    }
}
