//! Readiness reporting: the launcher passes a pipe's write end in `REGRASP_NOTIFY_FD`; a process
//! writes `READY\n` once its ports exist, then the launcher starts the next process.

use std::io::Write;
use std::os::fd::FromRawFd;
use std::sync::atomic::{AtomicBool, Ordering};

static SENT: AtomicBool = AtomicBool::new(false);

/// Environment variable carrying the notification file descriptor.
pub const NOTIFY_FD_ENV: &str = "REGRASP_NOTIFY_FD";
/// The line a ready process writes.
pub const READY_LINE: &str = "READY\n";

/// Tells the launcher (if any) that this process is ready. Without a launcher, does nothing.
pub fn notify_ready() -> std::io::Result<()> {
    let Some(fd) = std::env::var(NOTIFY_FD_ENV)
        .ok()
        .and_then(|v| v.parse::<i32>().ok())
    else {
        return Ok(());
    };
    // Only once: after the first call the descriptor is closed and its number may be reused.
    if SENT.swap(true, Ordering::SeqCst) {
        return Ok(());
    }
    // SAFETY: the launcher created `fd` for this process alone and nothing else owns it.
    let mut f = unsafe { std::fs::File::from_raw_fd(fd) };
    f.write_all(READY_LINE.as_bytes())?;
    Ok(())
}
