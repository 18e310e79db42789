use super::common::{self, PipelineArgs};
use anyhow::Result;
use monitor::MonitorOptions;
use std::process::ExitCode;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Services to watch, comma-separated (default: all).
    #[arg(long, value_delimiter = ',')]
    pub services: Vec<String>,
    /// Sliding window, seconds.
    #[arg(long, default_value_t = 10.0)]
    pub window: f64,
    /// Seconds between refreshes.
    #[arg(long, default_value_t = 1.0)]
    pub refresh: f64,
    /// Stop after S seconds and print the final table (default: at Ctrl-C).
    #[arg(long, value_name = "S")]
    pub duration: Option<f64>,
    /// Print only the final report, as JSON.
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub pipeline: PipelineArgs,
}

pub fn run(a: Args) -> Result<ExitCode> {
    let p = a.pipeline.open("regrasp-monitor")?;
    use std::io::IsTerminal;
    let opts = MonitorOptions {
        services: a.services,
        window_s: a.window,
        refresh_s: a.refresh,
        duration_s: a.duration,
        redraw: std::io::stdout().is_terminal() && !a.json,
        quiet: a.json,
    };
    let _ = common::stderr_is_tty();
    let report = monitor::monitor(&p.node, &p.config, &p.names, &opts)?;
    if a.json {
        super::common::print_json(&report)?;
    } else {
        println!("--- final\n{}", report.render());
    }
    Ok(ExitCode::SUCCESS)
}
