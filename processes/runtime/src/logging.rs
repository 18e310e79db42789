//! `RUST_LOG`-driven logging for every regrasp binary, on stderr.

use std::io::IsTerminal;

use tracing_subscriber::EnvFilter;

/// Installs a tracing subscriber; `RUST_LOG` overrides `default` (e.g. "info").
/// Calling it twice is harmless.
pub fn init(default: &str) {
    let filter = EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new(default));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        // colour only on a terminal: logs piped to a file or the launcher stay plain text
        .with_ansi(std::io::stderr().is_terminal() && std::env::var_os("NO_COLOR").is_none())
        .with_target(false)
        .try_init();
    // iceoryx2 logs through its own logger; keep it quiet unless asked.
    let level = match std::env::var("RUST_LOG").unwrap_or_default().as_str() {
        s if s.contains("trace") => iceoryx2::prelude::LogLevel::Trace,
        s if s.contains("debug") => iceoryx2::prelude::LogLevel::Debug,
        _ => iceoryx2::prelude::LogLevel::Error,
    };
    iceoryx2::prelude::set_log_level(level);
}
