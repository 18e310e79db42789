use anyhow::{Context as _, Result};
use std::process::ExitCode;

#[derive(Debug, clap::Subcommand)]
pub enum Bench {
    /// One IPC hop through the stage runtime vs bare iceoryx2, 1 KB and 640x480 stereo frames.
    Ipc(IpcArgs),
    /// (internal) the subscriber process of `bench ipc`.
    #[command(hide = true)]
    IpcChild(ipcbench::child::ChildArgs),
}

#[derive(Debug, clap::Args)]
pub struct IpcArgs {
    /// Samples per payload size and path.
    #[arg(long, default_value_t = 2000)]
    pub samples: usize,
    /// Interleaved rounds (raw, runtime, raw, runtime, ...), so machine drift hits both alike: on a noisy host more rounds steady the p99 ratio.
    #[arg(long, default_value_t = 10)]
    pub rounds: usize,
    /// Microseconds between samples.
    #[arg(long, default_value_t = 1000)]
    pub interval_us: u64,
    /// Print the report as JSON.
    #[arg(long)]
    pub json: bool,
    /// Also draw the latency distributions (CDF per payload, runtime vs raw) to this PNG.
    #[arg(long, value_name = "PNG")]
    pub plot: Option<std::path::PathBuf>,
}

pub fn run(b: Bench) -> Result<ExitCode> {
    match b {
        Bench::Ipc(a) => {
            anyhow::ensure!(
                a.samples > 0 && a.rounds > 0,
                "--samples and --rounds must be at least 1"
            );
            let cmd = ipcbench::ChildCommand {
                exe: std::env::current_exe().context("locating the regrasp binary")?,
                leading_args: vec!["bench".into(), "ipc-child".into()],
            };
            let opts = ipcbench::HopOptions {
                samples: a.samples,
                rounds: a.rounds,
                interval: std::time::Duration::from_micros(a.interval_us),
                ..Default::default()
            };
            let bar = indicatif::ProgressBar::new_spinner();
            let report = ipcbench::run(&cmd, &opts, |m| bar.set_message(m.to_string()))?;
            bar.finish_and_clear();
            if let Some(path) = &a.plot {
                let panels: Vec<crate::plot::Panel> = report
                    .sizes
                    .iter()
                    .map(|s| crate::plot::Panel {
                        title: format!("{}: runtime / raw p50 {:.2}x", s.label, s.ratio_p50),
                        series: vec![
                            crate::plot::Series {
                                name: "raw iceoryx2",
                                samples_us: &s.raw_us,
                            },
                            crate::plot::Series {
                                name: "stage runtime",
                                samples_us: &s.runtime_us,
                            },
                        ],
                    })
                    .collect();
                crate::plot::latency_cdfs(
                    path,
                    "one IPC hop, publisher -> subscriber process",
                    &panels,
                )?;
                eprintln!("wrote {}", path.display());
            }
            if a.json {
                super::common::print_json(&report)?;
            } else {
                print!("{}", report.render());
                println!(
                    "target: 640x480 stereo hop through the runtime within 1.25x of raw at p50 and 1.5x at p99"
                );
            }
            Ok(ExitCode::SUCCESS)
        }
        Bench::IpcChild(a) => {
            ipcbench::child::main(&a)?;
            Ok(ExitCode::SUCCESS)
        }
    }
}
