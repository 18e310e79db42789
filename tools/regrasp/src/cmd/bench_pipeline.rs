//! `regrasp bench pipeline`: frame in → HandoverPlan out through the whole process set, per
//! paper component and in total, from the stamps the messages carry, beside Table I and a bare
//! timer loop's lateness measured in the same run (the machine's own stalls).
//!
//! The process set of the config runs under a launcher child with a prefix of its own; the
//! recording is replayed at `--rate` frames per second, each frame's capture stamp set when it
//! is published (frame in); the bench subscribes to the plan service and stamps each plan's
//! arrival (plan out).

use super::common::PipelineArgs;
use anyhow::{Context as _, Result};
use bridge::replay::{ReplayOptions, replay};
use iceoryx2::prelude::*;
use monitor::report::{BudgetRow, Tracker};
use runtime::Receiver;
use serde::Serialize;
use shared_types::clock::monotonic_ns;
use shared_types::topic::Meta as _;
use shared_types::{HandoverPlan, TopicKind};
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

#[derive(Debug, clap::Args)]
pub struct PipelineBenchArgs {
    /// Plans to measure (after the warm-up).
    #[arg(long, default_value_t = 100)]
    pub frames: u64,
    /// Frames fed in per second. The default lets each frame through alone, so the figure is
    /// latency, not queueing; at 30 Hz the `latest` queues drop what the stages cannot take.
    #[arg(long, default_value_t = 5.0)]
    pub rate: f64,
    /// Plans at the start not counted (models loading, caches filling).
    #[arg(long, default_value_t = 5)]
    pub warmup: u64,
    /// Recording to play (default: the demo's generated scenes of the four paper objects).
    #[arg(long)]
    pub recording: Option<PathBuf>,
    /// Where the generated recording lives.
    #[arg(long, default_value = "target/regrasp/demo_scenes.mcap")]
    pub sample: PathBuf,
    /// Print the report as JSON.
    #[arg(long)]
    pub json: bool,
    /// Also draw the latency distributions (frame in → plan out, the bare loop) to this PNG.
    #[arg(long, value_name = "PNG")]
    pub plot: Option<PathBuf>,
    #[command(flatten)]
    pub pipeline: PipelineArgs,
}

/// Percentiles of one measured quantity, ms.
#[derive(Debug, Clone, Copy, Serialize, Default)]
pub struct Spread {
    pub count: usize,
    pub p50_ms: f64,
    pub p99_ms: f64,
    pub max_ms: f64,
}

impl Spread {
    fn of(ns: &[u64]) -> Spread {
        let mut v = ns.to_vec();
        v.sort_unstable();
        let q = |q| monitor::stats::quantile(&v, q) as f64 / 1e6;
        Spread {
            count: v.len(),
            p50_ms: q(0.5),
            p99_ms: q(0.99),
            max_ms: v.last().map_or(0.0, |x| *x as f64 / 1e6),
        }
    }
}

#[derive(Debug, Serialize)]
pub struct PipelineReport {
    pub recording: String,
    pub width: u32,
    pub height: u32,
    pub rate_hz: f64,
    pub frames_in: u64,
    pub plans_out: u64,
    pub warmup: u64,
    /// Measured plans by status (`Feasible`, `NoHypothesis`, ...): a plan without a grasp
    /// pair skips the optimisation, so this says what the optimisation figure covers.
    pub statuses: std::collections::BTreeMap<String, u64>,
    /// Frame published → plan received, per plan.
    pub frame_in_to_plan_out: Spread,
    /// Per paper component, from the stamps the plans carry (Table I beside each).
    pub components: Vec<BudgetRow>,
    /// Capture to the last stamped end (the monitor's total).
    pub stamped_total: BudgetRow,
    /// A bare 500 Hz timer loop beside the pipeline: how late it woke.
    pub bare_loop_lateness: Spread,
    pub target_p50_ms: f64,
    pub paper_total_ms: f64,
    #[serde(skip)]
    pub in_to_out_us: Vec<f64>,
    #[serde(skip)]
    pub lateness_us: Vec<f64>,
}

impl PipelineReport {
    pub fn render(&self) -> String {
        use std::fmt::Write;
        let mut s = String::new();
        let _ = writeln!(
            s,
            "frame in -> HandoverPlan out, {}x{}, {} plans of {} frames at {:.1} Hz ({} warm-up plans not counted)",
            self.width,
            self.height,
            self.frame_in_to_plan_out.count,
            self.frames_in,
            self.rate_hz,
            self.warmup
        );
        let _ = writeln!(
            s,
            "{:<22} {:>9} {:>9} {:>9} {:>10} {:>9}",
            "component", "p50", "p99", "max", "Table I", "target"
        );
        let ms = |v: f64| {
            if v.is_finite() {
                format!("{v:.2}ms")
            } else {
                "-".into()
            }
        };
        for r in self.components.iter().filter(|r| r.time.count > 0) {
            let _ = writeln!(
                s,
                "{:<22} {:>9} {:>9} {:>9} {:>10} {:>9}",
                r.name,
                ms(r.time.p50_ms),
                ms(r.time.p99_ms),
                ms(r.time.max_ms),
                ms(r.paper_ms),
                ms(r.target_ms)
            );
        }
        let t = &self.frame_in_to_plan_out;
        let _ = writeln!(
            s,
            "{:<22} {:>9} {:>9} {:>9} {:>10} {:>9}",
            "total: in -> out",
            ms(t.p50_ms),
            ms(t.p99_ms),
            ms(t.max_ms),
            ms(self.paper_total_ms),
            ms(self.target_p50_ms)
        );
        let statuses: Vec<String> = self
            .statuses
            .iter()
            .map(|(k, v)| format!("{v} {k}"))
            .collect();
        let _ = writeln!(s, "plans: {}", statuses.join(", "));
        let b = &self.bare_loop_lateness;
        let _ = writeln!(
            s,
            "bare 500 Hz timer loop, same run: woke late by p50 {:.3} ms, p99 {:.2} ms, max {:.2} ms ({} ticks)",
            b.p50_ms, b.p99_ms, b.max_ms, b.count
        );
        let _ = writeln!(
            s,
            "p50 {:.1} ms against the target {:.0} ms (stretch: 33 ms, one frame at 30 Hz); the paper's {:.0} ms is {:.1}x this",
            t.p50_ms,
            self.target_p50_ms,
            self.paper_total_ms,
            self.paper_total_ms / t.p50_ms.max(1e-9)
        );
        s
    }
}

/// A 500 Hz `sleep`-paced loop until `stop`: how late each tick woke (ns).
fn bare_timer_loop(stop: Arc<AtomicBool>) -> Vec<u64> {
    const PERIOD: Duration = Duration::from_millis(2);
    let mut late = Vec::new();
    let mut next = std::time::Instant::now() + PERIOD;
    while !stop.load(Ordering::Relaxed) {
        let now = std::time::Instant::now();
        if next > now {
            std::thread::sleep(next - now);
        }
        let woke = std::time::Instant::now();
        late.push(woke.saturating_duration_since(next).as_nanos() as u64);
        next += PERIOD;
        // after a long stall, start again from now rather than catch up in a burst
        if woke > next + PERIOD * 10 {
            next = woke + PERIOD;
        }
    }
    late
}

pub fn run(a: PipelineBenchArgs) -> Result<ExitCode> {
    anyhow::ensure!(a.frames > 0, "--frames must be at least 1");
    anyhow::ensure!(
        a.rate.is_finite() && a.rate > 0.0 && a.rate <= 1000.0,
        "--rate must be in (0, 1000] frames per second"
    );
    let super::demo::BenchSetup {
        source,
        scan,
        args,
        prefix,
        p,
    } = super::demo::bench_setup(a.recording.as_deref(), &a.sample, &a.pipeline, "bench")?;
    anyhow::ensure!(
        !p.config.processes.is_empty(),
        "{}: no [[process]] entries: nothing to measure",
        p.config.file.display()
    );
    let frame_service = super::common::pick_service(&p, &args, None, TopicKind::StereoFrame, true)?;
    let plan_service =
        super::common::pick_service(&p, &args, None, TopicKind::HandoverPlan, false)?;
    let plans: Receiver<HandoverPlan> =
        Receiver::open(&p.node, &p.config, &p.names, &plan_service)?;
    let launcher = super::demo::start_launcher(&p.config.file, &prefix)?;

    // The recording's own pace is replaced by --rate: its time stamps scaled to that rate.
    let recorded_hz = scan.rate_hz(a.rate);
    let frames_in = a.frames + a.warmup;
    let opts = ReplayOptions {
        source: source.clone(),
        rate: a.rate / recorded_hz,
        looped: frames_in > scan.frames,
        start_offset_s: 0.0,
        paused: false,
        folder_fps: a.rate,
        wait_subscribers: Some(1),
        max_frames: Some(frames_in),
        progress: false,
        mounted_pose: super::common::mounted_pose(&a.pipeline.config, None)?,
    };
    let (cfg, names) = (p.config.clone(), p.names.clone());
    let replayer = std::thread::spawn(move || -> Result<bridge::replay::ReplayReport> {
        let node = NodeBuilder::new()
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<runtime::Ipc>()
            .map_err(|e| anyhow::anyhow!("{e:?}"))?;
        replay(&node, &cfg, &names, &frame_service, &opts, || Ok(()))
    });
    let stop = Arc::new(AtomicBool::new(false));
    let stop_loop = stop.clone();
    let baseline = std::thread::spawn(move || bare_timer_loop(stop_loop));

    let measured = collect(&p, &plans, &plan_service, frames_in, &a, &replayer);
    stop.store(true, Ordering::Relaxed);
    let lateness = baseline
        .join()
        .map_err(|_| anyhow::anyhow!("the timer loop thread panicked"))?;
    let replayed = replayer
        .join()
        .map_err(|_| anyhow::anyhow!("the replay thread panicked"));
    super::demo::stop_launcher(launcher);
    let Collected {
        tracker,
        in_to_out,
        seen: plans_out,
        statuses,
    } = measured?;
    let replayed = replayed??;
    anyhow::ensure!(
        !in_to_out.is_empty(),
        "no plan came out of {} frames in (after {} warm-up plans): see the processes' logs above",
        replayed.frames,
        a.warmup
    );
    let monitor = tracker.report(&p.config);
    let total_budget = p.config.budget.get("total").copied();
    let report = PipelineReport {
        recording: source.display().to_string(),
        width: scan.width,
        height: scan.height,
        rate_hz: a.rate,
        frames_in: replayed.frames,
        plans_out,
        warmup: a.warmup,
        statuses,
        frame_in_to_plan_out: Spread::of(&in_to_out),
        components: monitor.components,
        stamped_total: monitor.total,
        bare_loop_lateness: Spread::of(&lateness),
        target_p50_ms: total_budget.map_or(50.0, |b| b.target_ms),
        paper_total_ms: total_budget.map_or(695.0, |b| b.paper_ms),
        in_to_out_us: in_to_out.iter().map(|n| *n as f64 / 1e3).collect(),
        lateness_us: lateness.iter().map(|n| *n as f64 / 1e3).collect(),
    };
    if let Some(path) = &a.plot {
        let panels = [crate::plot::Panel {
            title: format!(
                "frame in -> plan out p50 {:.1} ms ({} plans)",
                report.frame_in_to_plan_out.p50_ms, report.frame_in_to_plan_out.count
            ),
            series: vec![
                crate::plot::Series {
                    name: "frame in -> plan out",
                    samples_us: &report.in_to_out_us,
                },
                crate::plot::Series {
                    name: "bare 500 Hz loop lateness",
                    samples_us: &report.lateness_us,
                },
            ],
        }];
        crate::plot::latency_cdfs(path, "regrasp bench pipeline", &panels)?;
        eprintln!("wrote {}", path.display());
    }
    if a.json {
        super::common::print_json(&report)?;
    } else {
        super::common::print_text(&report.render())?;
    }
    Ok(ExitCode::SUCCESS)
}

struct Collected {
    tracker: Tracker,
    in_to_out: Vec<u64>,
    seen: u64,
    statuses: std::collections::BTreeMap<String, u64>,
}

/// Receives plans until `frames_in` came out, or the replay ended and no plan came for 3 s.
fn collect(
    p: &super::common::Pipeline,
    plans: &Receiver<HandoverPlan>,
    service: &str,
    frames_in: u64,
    a: &PipelineBenchArgs,
    replayer: &std::thread::JoinHandle<Result<bridge::replay::ReplayReport>>,
) -> Result<Collected> {
    let mut tracker = Tracker::new(&p.config, &[service.to_string()], 24.0 * 3600.0);
    let mut in_to_out = Vec::new();
    let mut seen = 0u64;
    let mut statuses = std::collections::BTreeMap::new();
    let ws = WaitSetBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<runtime::Ipc>()
        .map_err(|e| anyhow::anyhow!("WaitSet: {e:?}"))?;
    let _guard = ws
        .attach_notification(plans.listener())
        .map_err(|e| anyhow::anyhow!("WaitSet attach: {e:?}"))?;
    let bar = if super::common::stderr_is_tty() && !a.json {
        indicatif::ProgressBar::new(frames_in)
    } else {
        indicatif::ProgressBar::hidden()
    };
    bar.set_style(
        indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} plans {msg}")
            .context("progress style")?,
    );
    let mut idle_since = None;
    while seen < frames_in {
        ws.wait_and_process_once_with_timeout(
            |_| CallbackProgression::Continue,
            Duration::from_millis(100),
        )
        .map_err(|e| anyhow::anyhow!("WaitSet: {e:?}"))?;
        plans.clear_events();
        let mut got = false;
        while let Some(s) = plans.receive()? {
            let now = monotonic_ns();
            let h = *s.user_header().header();
            seen += 1;
            got = true;
            bar.inc(1);
            if seen > a.warmup {
                in_to_out.push(now.saturating_sub(h.capture_ns));
                tracker.observe(service, &h, now);
                let status = s
                    .user_header()
                    .status()
                    .map_or_else(|e| format!("{e}"), |st| format!("{st:?}"));
                *statuses.entry(status).or_insert(0) += 1;
            }
        }
        if got {
            idle_since = None;
        } else if replayer.is_finished() {
            let since = *idle_since.get_or_insert_with(std::time::Instant::now);
            if since.elapsed() > Duration::from_secs(3) {
                break;
            }
        }
    }
    bar.finish_and_clear();
    tracker.prune(monotonic_ns());
    Ok(Collected {
        tracker,
        in_to_out,
        seen,
        statuses,
    })
}
