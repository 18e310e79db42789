use anyhow::{Context as _, Result};
use std::process::ExitCode;

#[derive(Debug, clap::Subcommand)]
pub enum Bench {
    /// One IPC hop through the stage runtime vs bare iceoryx2, 1 KB and 640x480 stereo frames.
    Ipc(IpcArgs),
    /// Frame in -> HandoverPlan out through the whole process set, per paper component and in
    /// total, beside Table I and a bare timer loop's stalls in the same run.
    Pipeline(super::bench_pipeline::PipelineBenchArgs),
    /// SIGKILL of each process in turn while frames flow: time until the launcher has it
    /// publishing again, and until plans come out again (target: within 1 s).
    Faults(super::bench_faults::FaultBenchArgs),
    /// The whole process set fed at 30 Hz for minutes: each process's memory over time, and
    /// every service's messages and sequence gaps (a `fifo` service may lose none).
    Soak(super::bench_soak::SoakArgs),
    /// (internal) the subscriber process of `bench ipc`.
    #[command(hide = true)]
    IpcChild(ipcbench::child::ChildArgs),
}

#[derive(Debug, clap::Args)]
pub struct IpcArgs {
    /// Samples per payload size and path (default 2000; 300 with --zenoh).
    #[arg(long)]
    pub samples: Option<usize>,
    /// Interleaved rounds (raw, runtime, raw, runtime, ...), so machine drift hits both alike: on a noisy host more rounds steady the p99 ratio.
    #[arg(long, default_value_t = 10)]
    pub rounds: usize,
    /// Microseconds between samples (default 1000; 20000 with --zenoh, a fast camera's rate).
    #[arg(long)]
    pub interval_us: Option<u64>,
    /// Across hosts instead: a 640x480 stereo frame (1.8 MB) through two `regrasp-zenoh`
    /// bridges on loopback beside raw Zenoh publish/subscribe of the same bytes.
    #[arg(long)]
    pub zenoh: bool,
    /// Print the report as JSON.
    #[arg(long)]
    pub json: bool,
    /// Also draw the latency distributions (CDF per payload, runtime vs raw) to this PNG.
    #[arg(long, value_name = "PNG")]
    pub plot: Option<std::path::PathBuf>,
}

pub fn run(b: Bench) -> Result<ExitCode> {
    match b {
        Bench::Pipeline(a) => super::bench_pipeline::run(a),
        Bench::Faults(a) => super::bench_faults::run(a),
        Bench::Soak(a) => super::bench_soak::run(a),
        Bench::Ipc(a) if a.zenoh => zenoh(&a),
        Bench::Ipc(a) => {
            let (samples, interval_us) = (a.samples.unwrap_or(2000), a.interval_us.unwrap_or(1000));
            anyhow::ensure!(
                samples > 0 && a.rounds > 0,
                "--samples and --rounds must be at least 1"
            );
            let cmd = ipcbench::ChildCommand {
                exe: std::env::current_exe().context("locating the regrasp binary")?,
                leading_args: vec!["bench".into(), "ipc-child".into()],
            };
            let opts = ipcbench::HopOptions {
                samples,
                rounds: a.rounds,
                interval: std::time::Duration::from_micros(interval_us),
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

/// `bench ipc --zenoh`: two bridges on loopback beside raw Zenoh.
fn zenoh(a: &IpcArgs) -> Result<ExitCode> {
    let (samples, interval_us) = (a.samples.unwrap_or(300), a.interval_us.unwrap_or(20_000));
    anyhow::ensure!(
        samples > 0 && a.rounds > 0,
        "--samples and --rounds must be at least 1"
    );
    let exe = std::env::current_exe().context("locating the regrasp binary")?;
    let bridge = exe.with_file_name("regrasp-zenoh");
    let cmd = ipcbench::ChildCommand {
        exe,
        leading_args: vec!["bench".into(), "ipc-child".into()],
    };
    let opts = ipcbench::bridged::ZenohOptions {
        samples,
        rounds: a.rounds,
        warmup: 10,
        interval: std::time::Duration::from_micros(interval_us),
        bridge,
    };
    let bar = indicatif::ProgressBar::new_spinner();
    let report = ipcbench::bridged::run(&cmd, &opts, |m| bar.set_message(m.to_string()))?;
    bar.finish_and_clear();
    if let Some(path) = &a.plot {
        let panels = [crate::plot::Panel {
            title: format!(
                "1.8 MB stereo frame: bridged / raw Zenoh p50 {:.2}x",
                report.ratio_p50
            ),
            series: vec![
                crate::plot::Series {
                    name: "raw zenoh",
                    samples_us: &report.raw_us,
                },
                crate::plot::Series {
                    name: "two bridges",
                    samples_us: &report.bridged_us,
                },
            ],
        }];
        crate::plot::latency_cdfs(path, "across hosts: Zenoh on loopback", &panels)?;
        eprintln!("wrote {}", path.display());
    }
    if a.json {
        super::common::print_json(&report)?;
    } else {
        print!("{}", report.render());
        println!("target: p50 through the two bridges within 1.2x of raw Zenoh");
    }
    Ok(ExitCode::SUCCESS)
}
