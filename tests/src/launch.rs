//! `regrasp launch` run by a test: its stdout and stderr lines (the launcher's status lines
//! and the processes' logs) on one channel, echoed with a name; stopped with SIGTERM when
//! dropped, so a failing test leaves no process set behind.

use std::io::BufRead as _;
use std::path::Path;
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

pub struct Launch {
    name: &'static str,
    child: Child,
    lines: mpsc::Receiver<String>,
    /// Every line read so far, in order.
    pub seen: Vec<String>,
}

impl Launch {
    /// `regrasp launch CONFIG --prefix PREFIX` plus `extra` arguments; `name` tags its echoed
    /// lines.
    pub fn start(name: &'static str, config: &Path, prefix: &str, extra: &[&str]) -> Launch {
        let mut child = Command::new(crate::regrasp_bin())
            .args(["launch", &config.display().to_string(), "--prefix", prefix])
            .args(extra)
            .env("NO_COLOR", "1")
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("spawning regrasp launch");
        let (tx, lines) = mpsc::channel();
        let out = child.stdout.take().expect("piped stdout");
        let err = child.stderr.take().expect("piped stderr");
        for (pipe, tx) in [
            (Box::new(out) as Box<dyn std::io::Read + Send>, tx.clone()),
            (Box::new(err), tx),
        ] {
            std::thread::spawn(move || {
                for line in std::io::BufReader::new(pipe).lines().map_while(Result::ok) {
                    println!("{name}> {line}");
                    if tx.send(line).is_err() {
                        break;
                    }
                }
            });
        }
        Launch {
            name,
            child,
            lines,
            seen: Vec::new(),
        }
    }

    /// The launcher's pid.
    pub fn pid(&self) -> nix::unistd::Pid {
        nix::unistd::Pid::from_raw(self.child.id() as i32)
    }

    /// Waits for an output line containing all of `parts`, seen after line `from`; returns
    /// its index in [`Launch::seen`]. Panics with everything seen after `timeout`.
    pub fn wait_line(&mut self, from: usize, parts: &[&str], timeout: Duration) -> usize {
        let end = Instant::now() + timeout;
        let hit = |l: &String| parts.iter().all(|p| l.contains(p));
        if let Some(i) = self.seen.iter().skip(from).position(hit) {
            return from + i;
        }
        while Instant::now() < end {
            if let Ok(l) = self.lines.recv_timeout(Duration::from_millis(100)) {
                self.seen.push(l);
                if hit(self.seen.last().expect("just pushed")) {
                    return self.seen.len() - 1;
                }
            }
        }
        panic!(
            "{}: no line with {parts:?} within {timeout:?}; saw:\n{}",
            self.name,
            self.seen.join("\n")
        );
    }

    /// The first line (from the start) containing all of `parts`.
    pub fn wait_for(&mut self, parts: &[&str], timeout: Duration) -> String {
        let i = self.wait_line(0, parts, timeout);
        self.seen[i].clone()
    }

    /// Takes the lines printed so far; returns how many were seen before.
    pub fn drain(&mut self) -> usize {
        let before = self.seen.len();
        while let Ok(l) = self.lines.try_recv() {
            self.seen.push(l);
        }
        before
    }

    /// The pid of `process` from its first `[ready]` line.
    pub fn pid_of(&mut self, process: &str) -> i32 {
        let line = self.wait_for(&["[ready]", process], Duration::from_secs(120));
        let after = line.split("pid").nth(1).expect("a pid on the [ready] line");
        after
            .split_whitespace()
            .next()
            .and_then(|p| p.parse().ok())
            .expect("a numeric pid")
    }

    /// Waits up to `timeout` for the launcher to end by itself.
    pub fn wait_exit(&mut self, timeout: Duration) -> Option<ExitStatus> {
        let end = Instant::now() + timeout;
        while Instant::now() < end {
            if let Some(s) = self.child.try_wait().expect("waiting for the launcher") {
                return Some(s);
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        None
    }

    /// SIGTERM, then its exit status (panics if it has not ended within 60 s).
    pub fn stop(mut self) -> ExitStatus {
        let _ = nix::sys::signal::kill(self.pid(), nix::sys::signal::Signal::SIGTERM);
        let name = self.name;
        self.wait_exit(Duration::from_secs(60))
            .unwrap_or_else(|| panic!("{name}: the launcher did not stop within 60 s of SIGTERM"))
    }

    /// [`Launch::stop`], asserting a clean exit.
    pub fn stop_ok(self) {
        let name = self.name;
        let status = self.stop();
        assert!(status.success(), "{name}: launcher exit {status:?}");
    }
}

impl Drop for Launch {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            let _ = nix::sys::signal::kill(self.pid(), nix::sys::signal::Signal::SIGTERM);
            let _ = self.child.wait();
        }
    }
}
