//! The parent side: spawn the subscriber, publish at a steady interval, collect its latencies.

use crate::raw::RawPublisher;
use crate::report::{HopReport, Latency, SizeReport};
use anyhow::{Context as _, Result};
use iceoryx2::prelude::*;
use runtime::config::PipelineConfig;
use runtime::{Ipc, Sender};
use shared_types::clock::monotonic_ns;
use shared_types::{Header, ImageEncoding, ServiceNames, StereoFrame, StereoFrameMeta};
use std::path::PathBuf;
use std::time::Duration;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Path {
    Raw,
    Runtime,
}

#[derive(Debug, Clone)]
pub struct Case {
    pub label: String,
    pub bytes: usize,
}

/// How to start this program again as the subscriber child.
#[derive(Debug, Clone)]
pub struct ChildCommand {
    pub exe: PathBuf,
    /// Arguments before the child's own (e.g. `bench ipc-child`).
    pub leading_args: Vec<String>,
}

#[derive(Debug, Clone)]
pub struct HopOptions {
    pub cases: Vec<Case>,
    /// Samples per case and path (split over `rounds`).
    pub samples: usize,
    pub rounds: usize,
    /// Warm-up samples dropped from each run.
    pub warmup: usize,
    pub interval: Duration,
}

impl Default for HopOptions {
    fn default() -> Self {
        HopOptions {
            cases: vec![
                Case {
                    label: "1 KB message".into(),
                    bytes: 1024,
                },
                Case {
                    label: "640x480 RGB stereo".into(),
                    bytes: 2 * 640 * 480 * 3,
                },
            ],
            samples: 2000,
            rounds: 10,
            warmup: 20,
            interval: Duration::from_millis(1),
        }
    }
}

pub(crate) const BENCH_CONFIG: &str = r#"
[pipeline]
prefix = "ipcbench"
[frame]
width = 640
height = 480
[services.hop]
type = "StereoFrame"
[services.sink]
type = "StereoFrame"
[[process]]
name = "probe"
command = "unused"
inputs = { frame = "hop" }
outputs = { echo = "sink" }
"#;

pub(crate) fn unique_prefix() -> String {
    static N: std::sync::atomic::AtomicU32 = std::sync::atomic::AtomicU32::new(0);
    format!(
        "ipcbench_{}_{}",
        std::process::id(),
        N.fetch_add(1, std::sync::atomic::Ordering::SeqCst)
    )
}

pub(crate) fn wait_ready(child: &mut launcher::child::Child) -> Result<()> {
    use launcher::child::ReadyState;
    loop {
        match child.read_ready() {
            ReadyState::Ready => return Ok(()),
            ReadyState::Closed => {
                anyhow::bail!("the subscriber process exited before it was ready")
            }
            ReadyState::Pending => {}
        }
    }
}

/// Runs one path for one case; returns latencies in ns, warm-up dropped.
fn run_once(
    cmd: &ChildCommand,
    dir: &std::path::Path,
    path: Path,
    case: &Case,
    samples: usize,
    opts: &HopOptions,
) -> Result<Vec<u64>> {
    let prefix = unique_prefix();
    let out = dir.join(format!("{prefix}.json"));
    let config = dir.join("bench.toml");
    std::fs::write(&config, BENCH_CONFIG)?;
    let total = samples + opts.warmup;
    let mut args = cmd.leading_args.clone();
    args.extend([
        "--path".into(),
        if path == Path::Raw {
            "raw".into()
        } else {
            "runtime".into()
        },
        "--samples".into(),
        total.to_string(),
        "--out".into(),
        out.display().to_string(),
        "--config".into(),
        config.display().to_string(),
        "--name".into(),
        "probe".into(),
        "--prefix".into(),
        prefix.clone(),
    ]);
    let mut child =
        launcher::child::spawn(&cmd.exe, &args, true).context("starting the subscriber process")?;
    let result = (|| -> Result<()> {
        wait_ready(&mut child)?;
        let node = NodeBuilder::new()
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<Ipc>()
            .map_err(|e| anyhow::anyhow!("node: {e:?}"))?;
        match path {
            Path::Raw => {
                let p = RawPublisher::new(&node, &format!("{prefix}/raw"), case.bytes)?;
                for seq in 1..=total as u64 {
                    p.send(seq)?;
                    std::thread::sleep(opts.interval);
                }
            }
            Path::Runtime => {
                let cfg = PipelineConfig::parse(BENCH_CONFIG, &config)?;
                let names = ServiceNames::new(&prefix).map_err(anyhow::Error::msg)?;
                let tx: Sender<StereoFrame> = Sender::open(&node, &cfg, &names, "hop")?;
                // A 1 KB "frame" is 1024 payload bytes; the meta block travels in both sizes.
                let (w, h) = if case.bytes == 2 * 640 * 480 * 3 {
                    (640, 480)
                } else {
                    (case.bytes as u32 / 6, 1)
                };
                for seq in 1..=total as u64 {
                    // SAFETY: the whole frame is written (before the stamp, as on the raw path).
                    unsafe {
                        tx.publish_overwriting(
                            case.bytes,
                            |meta: &mut StereoFrameMeta, data: &mut [u8]| {
                                data.fill(seq as u8);
                                *meta = StereoFrameMeta {
                                    header: Header::new(seq, monotonic_ns()),
                                    width: w,
                                    height: h,
                                    encoding: ImageEncoding::Rgb8 as u32,
                                    ..Default::default()
                                };
                                Ok::<(), std::convert::Infallible>(())
                            },
                        )
                    }?
                    .map_err(|e| match e {})?;
                    std::thread::sleep(opts.interval);
                }
            }
        }
        // Let the last sample land, then stop the subscriber (the runtime path exits on SIGTERM).
        std::thread::sleep(Duration::from_millis(50));
        Ok(())
    })();
    child.signal(nix::sys::signal::Signal::SIGTERM);
    let status = nix::sys::wait::waitpid(child.pid, None);
    result?;
    if !matches!(status, Ok(nix::sys::wait::WaitStatus::Exited(_, 0))) {
        anyhow::bail!("the subscriber process ended with {status:?}");
    }
    let v: Vec<u64> = serde_json::from_slice(
        &std::fs::read(&out).with_context(|| format!("reading {}", out.display()))?,
    )?;
    anyhow::ensure!(
        v.len() > opts.warmup,
        "the subscriber received only {} of {total} samples",
        v.len()
    );
    Ok(v[opts.warmup..].to_vec())
}

/// Runs every case through both paths, interleaved in rounds so drift hits both alike.
pub fn run(
    cmd: &ChildCommand,
    opts: &HopOptions,
    mut progress: impl FnMut(&str),
) -> Result<HopReport> {
    let dir = tempfile::tempdir()?;
    let per_round = opts.samples.div_ceil(opts.rounds.max(1));
    let mut sizes = Vec::new();
    let mut all: Vec<(Vec<u64>, Vec<u64>)> = vec![(Vec::new(), Vec::new()); opts.cases.len()];
    for round in 0..opts.rounds.max(1) {
        for (i, case) in opts.cases.iter().enumerate() {
            progress(&format!(
                "round {}/{}: {} raw",
                round + 1,
                opts.rounds,
                case.label
            ));
            all[i]
                .0
                .extend(run_once(cmd, dir.path(), Path::Raw, case, per_round, opts)?);
            progress(&format!(
                "round {}/{}: {} runtime",
                round + 1,
                opts.rounds,
                case.label
            ));
            all[i].1.extend(run_once(
                cmd,
                dir.path(),
                Path::Runtime,
                case,
                per_round,
                opts,
            )?);
        }
    }
    let to_us = |ns: &[u64]| -> Vec<f64> { ns.iter().map(|n| *n as f64 / 1e3).collect() };
    for (case, (raw_ns, rt_ns)) in opts.cases.iter().zip(all) {
        let raw = Latency::of(&raw_ns);
        let runtime = Latency::of(&rt_ns);
        sizes.push(SizeReport {
            label: case.label.clone(),
            bytes: case.bytes,
            raw,
            runtime,
            ratio_p50: runtime.p50_us / raw.p50_us.max(1e-9),
            ratio_p99: runtime.p99_us / raw.p99_us.max(1e-9),
            raw_us: to_us(&raw_ns),
            runtime_us: to_us(&rt_ns),
        });
    }
    runtime::hygiene::cleanup_dead_nodes();
    Ok(HopReport {
        sizes,
        interval_us: opts.interval.as_micros() as u64,
    })
}
