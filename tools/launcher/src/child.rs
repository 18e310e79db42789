//! One supervised child: spawning with a readiness pipe, and its exit status.

use nix::fcntl::{FcntlArg, FdFlag, fcntl};
pub use nix::sys::signal::Signal;
use nix::sys::signal::kill;
pub use nix::unistd::Pid;
use runtime::readiness::{NOTIFY_FD_ENV, READY_LINE};
use std::io::Read;
use std::os::fd::{AsRawFd, OwnedFd};
use std::path::Path;
use std::process::Command;

/// A running child and the read end of its readiness pipe.
pub struct Child {
    pub pid: Pid,
    pub ready_pipe: Option<std::fs::File>,
    buf: Vec<u8>,
}

/// How a child ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Exit {
    Code(i32),
    Signal(i32),
}

impl Exit {
    pub fn success(self) -> bool {
        self == Exit::Code(0)
    }
}

impl std::fmt::Display for Exit {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Exit::Code(c) => write!(f, "exit code {c}"),
            Exit::Signal(s) => {
                let name = Signal::try_from(*s).map(|s| s.as_str()).unwrap_or("?");
                write!(f, "signal {s} ({name})")
            }
        }
    }
}

fn cloexec(fd: &OwnedFd, on: bool) -> std::io::Result<()> {
    let flags = if on {
        FdFlag::FD_CLOEXEC
    } else {
        FdFlag::empty()
    };
    fcntl(fd, FcntlArg::F_SETFD(flags))
        .map(|_| ())
        .map_err(std::io::Error::from)
}

/// Spawns `binary args...`; with `notify`, passes a pipe in `REGRASP_NOTIFY_FD`.
pub fn spawn(binary: &Path, args: &[String], notify: bool) -> std::io::Result<Child> {
    spawn_with_stdout(binary, args, notify, std::process::Stdio::inherit())
}

/// [`spawn`] with the child's standard output sent to `stdout`.
pub fn spawn_with_stdout(
    binary: &Path,
    args: &[String],
    notify: bool,
    stdout: std::process::Stdio,
) -> std::io::Result<Child> {
    let mut cmd = Command::new(binary);
    cmd.args(args).stdout(stdout);
    spawn_command(cmd, notify)
}

/// Spawns a prepared command (arguments, environment, stdio set by the caller); with
/// `notify`, passes a pipe in `REGRASP_NOTIFY_FD`.
///
/// The child gets SIGTERM when the thread that spawned it ends (Linux's parent-death signal),
/// so a launcher that is SIGKILLed, or panics, takes its stages with it instead of leaving
/// them orphaned; SIGTERM lets each stage release its shared memory on the way out. Spawn
/// from a thread that lives as long as the child should.
pub fn spawn_command(mut cmd: Command, notify: bool) -> std::io::Result<Child> {
    let parent = nix::unistd::getpid();
    // SAFETY: the hook runs in the forked child before exec and only makes two system calls
    // (prctl, getppid) and builds an error from a raw errno: no allocation, no locks.
    unsafe {
        use std::os::unix::process::CommandExt as _;
        cmd.pre_exec(move || {
            nix::sys::prctl::set_pdeathsig(Signal::SIGTERM).map_err(std::io::Error::from)?;
            // The parent may have died between fork and prctl: then no signal will come.
            if nix::unistd::getppid() != parent {
                return Err(std::io::Error::from(nix::errno::Errno::ESRCH));
            }
            Ok(())
        });
    }
    let mut ready_pipe = None;
    let mut write_end = None;
    if notify {
        let (r, w) = nix::unistd::pipe().map_err(std::io::Error::from)?;
        cloexec(&r, true)?;
        cloexec(&w, false)?;
        cmd.env(NOTIFY_FD_ENV, w.as_raw_fd().to_string());
        ready_pipe = Some(std::fs::File::from(r));
        write_end = Some(w);
    }
    let child = cmd.spawn()?;
    // Our copy of the write end must close, so EOF tells us the child died before READY.
    drop(write_end);
    Ok(Child {
        pid: Pid::from_raw(child.id() as i32),
        ready_pipe,
        buf: Vec::new(),
    })
}

/// What the readiness pipe said.
#[derive(Debug, PartialEq, Eq)]
pub enum ReadyState {
    Ready,
    /// The pipe closed without READY: the child exited (or closed it).
    Closed,
    Pending,
}

impl Child {
    /// Reads what is available on the readiness pipe (call when poll says it is readable).
    pub fn read_ready(&mut self) -> ReadyState {
        let Some(pipe) = self.ready_pipe.as_mut() else {
            return ReadyState::Ready;
        };
        let mut chunk = [0u8; 64];
        match pipe.read(&mut chunk) {
            Ok(0) => {
                self.ready_pipe = None;
                ReadyState::Closed
            }
            Ok(n) => {
                self.buf.extend_from_slice(&chunk[..n]);
                if self
                    .buf
                    .windows(READY_LINE.len())
                    .any(|w| w == READY_LINE.as_bytes())
                {
                    self.ready_pipe = None;
                    ReadyState::Ready
                } else {
                    ReadyState::Pending
                }
            }
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => ReadyState::Pending,
            Err(_) => {
                self.ready_pipe = None;
                ReadyState::Closed
            }
        }
    }

    pub fn signal(&self, sig: Signal) {
        let _ = kill(self.pid, sig);
    }
}

/// Blocks until `pid` exits; returns how.
pub fn wait(pid: Pid) -> Option<Exit> {
    match nix::sys::wait::waitpid(pid, None) {
        Ok(nix::sys::wait::WaitStatus::Exited(_, c)) => Some(Exit::Code(c)),
        Ok(nix::sys::wait::WaitStatus::Signaled(_, s, _)) => Some(Exit::Signal(s as i32)),
        _ => None,
    }
}
