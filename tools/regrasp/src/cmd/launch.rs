use anyhow::{Context as _, Result};
use launcher::{LaunchOptions, LaunchOutcome};
use runtime::config::PipelineConfig;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Pipeline config with the `[[process]]` entries to start.
    #[arg(default_value = "config/pipeline.toml")]
    pub config: PathBuf,
    /// Service-name prefix for the whole set (overrides `pipeline.prefix`).
    #[arg(long, env = "REGRASP_PREFIX")]
    pub prefix: Option<String>,
    /// Seconds to wait for each process to report ready (overrides `pipeline.ready_timeout_s`).
    #[arg(long)]
    pub ready_timeout: Option<f64>,
    /// Stop everything when this process exits, and exit with its status (e.g. `replay`).
    #[arg(long)]
    pub exit_with: Option<String>,
    /// Also start this process although its entry says `enabled = false` (repeatable; e.g.
    /// `--with camera` on the robot PC).
    #[arg(long, value_name = "NAME")]
    pub with: Vec<String>,
}

pub fn run(a: Args) -> Result<ExitCode> {
    let cfg = PipelineConfig::load(&a.config)?;
    if let Some(t) = a.ready_timeout {
        anyhow::ensure!(
            t > 0.0 && t.is_finite(),
            "--ready-timeout must be > 0 s, got {t}"
        );
    }
    let exe = std::env::current_exe().context("locating the regrasp binary")?;
    let opts = LaunchOptions {
        config_path: a.config.clone(),
        prefix: a.prefix,
        ready_timeout: a.ready_timeout.map(Duration::from_secs_f64),
        bin_dir: exe.parent().map(PathBuf::from).unwrap_or_default(),
        exit_with: a.exit_with,
        with: a.with,
    };
    let outcome = launcher::launch(&cfg, &opts)?;
    let code = outcome.exit_code();
    Ok(match outcome {
        LaunchOutcome::Stopped => ExitCode::SUCCESS,
        _ => ExitCode::from(code.clamp(0, 255) as u8),
    })
}
