//! `regrasp bench ipc --zenoh`: a 640x480 RGB stereo frame (1.8 MB) through two Zenoh bridges on
//! loopback (publisher -> shared memory -> `regrasp-zenoh` A -> Zenoh over TCP ->
//! `regrasp-zenoh` B -> shared memory -> subscriber), beside raw Zenoh publish/subscribe of the
//! same bytes between two processes with the bridge's QoS, in the same run (interleaved rounds).
//! Everything runs on one machine, so the one-way latency is `receive time - send time` of
//! CLOCK_MONOTONIC.

use crate::hop::{ChildCommand, unique_prefix, wait_ready};
use crate::report::Latency;
use ::zenoh::Wait as _;
use anyhow::{Context as _, Result, anyhow};
use iceoryx2::prelude::*;
use runtime::config::PipelineConfig;
use runtime::{Ipc, Receiver, Sender};
use serde::Serialize;
use shared_types::clock::monotonic_ns;
use shared_types::topic::Meta as _;
use shared_types::{Header, ImageEncoding, ServiceNames, StereoFrame, StereoFrameMeta};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// Bytes of one 640x480 RGB stereo pair.
pub const FRAME_BYTES: usize = 2 * 640 * 480 * 3;

#[derive(Debug, Clone)]
pub struct ZenohOptions {
    /// Samples per path (split over `rounds`).
    pub samples: usize,
    pub rounds: usize,
    /// Warm-up samples dropped from each run.
    pub warmup: usize,
    pub interval: Duration,
    /// The `regrasp-zenoh` binary.
    pub bridge: PathBuf,
}

#[derive(Debug, Clone, Serialize)]
pub struct ZenohReport {
    pub bytes: usize,
    pub interval_us: u64,
    pub raw: Latency,
    pub bridged: Latency,
    /// Where the bridged time goes, from the stamps in each frame's header.
    pub segments: Segments,
    /// bridged / raw.
    pub ratio_p50: f64,
    pub ratio_p99: f64,
    #[serde(skip)]
    pub raw_us: Vec<f64>,
    #[serde(skip)]
    pub bridged_us: Vec<f64>,
}

impl ZenohReport {
    pub fn render(&self) -> String {
        use std::fmt::Write;
        let mut s = String::new();
        let _ = writeln!(
            s,
            "{:.1} MB stereo frame over Zenoh, TCP on loopback, one every {} us",
            self.bytes as f64 / 1e6,
            self.interval_us
        );
        let _ = writeln!(
            s,
            "{:<44} {:>8} {:>10} {:>10} {:>10}",
            "path", "samples", "p50", "p99", "max"
        );
        for (name, l) in [
            ("raw zenoh pub/sub (process -> process)", &self.raw),
            ("shm -> bridge -> zenoh -> bridge -> shm", &self.bridged),
        ] {
            let _ = writeln!(
                s,
                "{:<44} {:>8} {:>8.1}us {:>8.1}us {:>8.1}us",
                name, l.samples, l.p50_us, l.p99_us, l.max_us
            );
        }
        let g = &self.segments;
        let _ = writeln!(
            s,
            "  of which (p50): into bridge A {:.1}us, bridge A -> Zenoh -> into shared memory on B {:.1}us, out of bridge B {:.1}us",
            g.into_bridge.p50_us, g.across.p50_us, g.out_of_bridge.p50_us
        );
        let _ = writeln!(
            s,
            "bridged / raw: p50 {:.2}x, p99 {:.2}x",
            self.ratio_p50, self.ratio_p99
        );
        s
    }
}

/// The bridged path cut at the stamps every frame carries: the publisher's capture stamp, the
/// link stamp (bridge A taking the frame out of shared memory, bridge B having copied it into a
/// loaned sample) and the subscriber's receive time.
#[derive(Debug, Clone, Copy, Serialize, Default)]
pub struct Segments {
    /// Publish on A to bridge A taking the sample: one shared-memory hop and a wake-up.
    pub into_bridge: Latency,
    /// Bridge A's put to bridge B's copy into shared memory: Zenoh plus the one copy.
    pub across: Latency,
    /// Bridge B's publish to the subscriber on B: one shared-memory hop and a wake-up.
    pub out_of_bridge: Latency,
}

/// One bridged frame's times, ns.
#[derive(Debug, Clone, Copy)]
struct BridgedSample {
    total: u64,
    into_bridge: u64,
    across: u64,
    out_of_bridge: u64,
}

impl BridgedSample {
    fn of(h: &Header, now: u64) -> BridgedSample {
        let link = h.link_stamps().next().unwrap_or_default();
        BridgedSample {
            total: now.saturating_sub(h.capture_ns),
            into_bridge: link.start_ns.saturating_sub(h.capture_ns),
            across: link.end_ns.saturating_sub(link.start_ns),
            out_of_bridge: now.saturating_sub(link.end_ns),
        }
    }
}

/// The bridge's QoS for a `latest` service, which the raw path uses too.
fn bench_publisher(
    session: &::zenoh::Session,
    key: &str,
) -> Result<::zenoh::pubsub::Publisher<'static>> {
    session
        .declare_publisher(key.to_string())
        .congestion_control(::zenoh::qos::CongestionControl::Drop)
        .express(true)
        .wait()
        .map_err(|e| anyhow!("Zenoh publisher: {e}"))
}

fn peer_config(listen: Option<&str>, connect: Option<&str>) -> Result<::zenoh::Config> {
    let mut c = ::zenoh::Config::default();
    let set = |c: &mut ::zenoh::Config, k: &str, v: String| {
        c.insert_json5(k, &v)
            .map_err(|e| anyhow!("Zenoh config {k} = {v}: {e}"))
    };
    set(&mut c, "mode", "\"peer\"".into())?;
    set(&mut c, "scouting/multicast/enabled", "false".into())?;
    if let Some(l) = listen {
        set(&mut c, "listen/endpoints", format!("[{l:?}]"))?;
    }
    if let Some(e) = connect {
        set(&mut c, "connect/endpoints", format!("[{e:?}]"))?;
    }
    Ok(c)
}

/// A TCP port nobody listens on now (the OS picks it).
fn free_port() -> Result<u16> {
    Ok(std::net::TcpListener::bind("127.0.0.1:0")?
        .local_addr()?
        .port())
}

/// The subscriber process of the raw path: listens on `endpoint`, records `now - stamp` (the
/// first 8 payload bytes) of `samples` messages on `key`, writes them to `out`.
pub fn raw_child(endpoint: &str, key: &str, samples: usize, out: &Path) -> Result<()> {
    let session = ::zenoh::open(peer_config(Some(endpoint), None)?)
        .wait()
        .map_err(|e| anyhow!("Zenoh session: {e}"))?;
    let sub = session
        .declare_subscriber(key.to_string())
        .with(::zenoh::handlers::RingChannel::new(1))
        .wait()
        .map_err(|e| anyhow!("Zenoh subscriber: {e}"))?;
    runtime::readiness::notify_ready()?;
    let mut v = Vec::with_capacity(samples);
    let mut deadline = Instant::now() + Duration::from_secs(60);
    while v.len() < samples && Instant::now() < deadline {
        if let Some(s) = sub
            .recv_timeout(Duration::from_millis(200))
            .map_err(|e| anyhow!("Zenoh receive: {e}"))?
        {
            // What an application does to use the bytes: one contiguous view (a copy when
            // Zenoh delivered the message in fragments).
            let bytes = s.payload().to_bytes();
            let now = monotonic_ns();
            let stamp = u64::from_le_bytes(bytes[..8].try_into().context("8-byte stamp")?);
            if stamp != 0 {
                v.push(now.saturating_sub(stamp));
            }
            deadline = Instant::now() + Duration::from_secs(5);
        }
    }
    std::fs::write(out, serde_json::to_vec(&v)?)?;
    Ok(())
}

fn run_raw(
    cmd: &ChildCommand,
    dir: &Path,
    samples: usize,
    opts: &ZenohOptions,
) -> Result<Vec<u64>> {
    let prefix = unique_prefix();
    let out = dir.join(format!("{prefix}.json"));
    let endpoint = format!("tcp/127.0.0.1:{}", free_port()?);
    let key = format!("{prefix}/raw");
    let total = samples + opts.warmup;
    let mut args = cmd.leading_args.clone();
    args.extend(
        [
            "--path",
            "zenoh-raw",
            "--samples",
            &total.to_string(),
            "--out",
            &out.display().to_string(),
            "--name",
            "probe",
            "--endpoint",
            &endpoint,
            "--key",
            &key,
        ]
        .map(String::from),
    );
    let mut child =
        launcher::child::spawn(&cmd.exe, &args, true).context("starting the subscriber process")?;
    let result = (|| -> Result<()> {
        wait_ready(&mut child)?;
        let session = ::zenoh::open(peer_config(None, Some(&endpoint))?)
            .wait()
            .map_err(|e| anyhow!("Zenoh session: {e}"))?;
        let publisher = bench_publisher(&session, &key)?;
        let end = Instant::now() + Duration::from_secs(30);
        while !publisher
            .matching_status()
            .wait()
            .map_err(|e| anyhow!("{e}"))?
            .matching()
        {
            anyhow::ensure!(Instant::now() < end, "the raw subscriber never matched");
            std::thread::sleep(Duration::from_millis(10));
        }
        let frame = vec![7u8; FRAME_BYTES];
        for _ in 0..total {
            let mut v = frame.clone();
            v[..8].copy_from_slice(&monotonic_ns().to_le_bytes());
            publisher.put(v).wait().map_err(|e| anyhow!("put: {e}"))?;
            std::thread::sleep(opts.interval);
        }
        Ok(())
    })();
    if result.is_err() {
        child.signal(nix::sys::signal::Signal::SIGTERM);
    }
    let status = nix::sys::wait::waitpid(child.pid, None);
    result?;
    if !matches!(status, Ok(nix::sys::wait::WaitStatus::Exited(_, 0))) {
        anyhow::bail!("the raw Zenoh subscriber ended with {status:?}");
    }
    let v: Vec<u64> = serde_json::from_slice(&std::fs::read(&out)?)?;
    anyhow::ensure!(
        v.len() > opts.warmup,
        "the raw subscriber received only {} of {total} samples",
        v.len()
    );
    Ok(v[opts.warmup..].to_vec())
}

const BRIDGE_CONFIG: &str = r#"
[pipeline]
prefix = "ipcbench"
ready_timeout_s = 30.0
[frame]
width = 640
height = 480
[services.hop]
type = "StereoFrame"
queue = "latest"
[[process]]
name = "zenoh_a"
command = "regrasp-zenoh"
[process.settings]
key_prefix = "KEY"
export = ["hop"]
listen = ["ENDPOINT"]
[[process]]
name = "zenoh_b"
command = "regrasp-zenoh"
[process.settings]
key_prefix = "KEY"
import = ["hop"]
connect = ["ENDPOINT"]
"#;

/// Stops a bridge process with SIGTERM and checks it ended well.
fn stop(child: launcher::child::Child, name: &str) -> Result<()> {
    child.signal(nix::sys::signal::Signal::SIGTERM);
    match nix::sys::wait::waitpid(child.pid, None) {
        Ok(nix::sys::wait::WaitStatus::Exited(_, 0)) => Ok(()),
        other => Err(anyhow!("bridge {name} ended with {other:?}")),
    }
}

fn run_bridged(dir: &Path, samples: usize, opts: &ZenohOptions) -> Result<Vec<BridgedSample>> {
    let prefix = unique_prefix();
    let endpoint = format!("tcp/127.0.0.1:{}", free_port()?);
    let config = dir.join(format!("{prefix}.toml"));
    let text = BRIDGE_CONFIG
        .replace("KEY", &prefix)
        .replace("ENDPOINT", &endpoint);
    std::fs::write(&config, &text)?;
    let cfg = PipelineConfig::parse(&text, &config)?;
    let (a, b) = (format!("{prefix}/a"), format!("{prefix}/b"));
    let spawn = |name: &str, p: &str| -> Result<launcher::child::Child> {
        let args = [
            "--config",
            &config.display().to_string(),
            "--name",
            name,
            "--prefix",
            p,
        ]
        .map(String::from);
        let mut command = std::process::Command::new(&opts.bridge);
        // The bridges' own reports (peers up and gone, counts) would bury the table: errors
        // only, unless RUST_LOG asks for more.
        command.args(args).env(
            "RUST_LOG",
            std::env::var("RUST_LOG").unwrap_or("error".into()),
        );
        let mut c = launcher::child::spawn_command(command, true)
            .with_context(|| format!("starting {}", opts.bridge.display()))?;
        wait_ready(&mut c).with_context(|| format!("bridge {name}"))?;
        Ok(c)
    };
    let bridge_a = spawn("zenoh_a", &a)?;
    let bridge_b = match spawn("zenoh_b", &b) {
        Ok(c) => c,
        Err(e) => {
            let _ = stop(bridge_a, "zenoh_a");
            return Err(e);
        }
    };
    let result = measure_bridged(&cfg, &a, &b, samples, opts);
    let stopped = stop(bridge_a, "zenoh_a").and(stop(bridge_b, "zenoh_b"));
    let v = result?;
    stopped?;
    Ok(v)
}

fn measure_bridged(
    cfg: &PipelineConfig,
    a: &str,
    b: &str,
    samples: usize,
    opts: &ZenohOptions,
) -> Result<Vec<BridgedSample>> {
    let node = NodeBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<Ipc>()
        .map_err(|e| anyhow!("node: {e:?}"))?;
    let names_a = ServiceNames::new(a).map_err(anyhow::Error::msg)?;
    let names_b = ServiceNames::new(b).map_err(anyhow::Error::msg)?;
    let rx: Receiver<StereoFrame> = Receiver::open(&node, cfg, &names_b, "hop")?;
    let ws = WaitSetBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<Ipc>()
        .map_err(|e| anyhow!("WaitSet: {e:?}"))?;
    let guard = ws
        .attach_notification(rx.listener())
        .map_err(|e| anyhow!("attach: {e:?}"))?;
    let total = samples + opts.warmup;
    // Frames 1..: probes until the path is up (the bridges found each other); then the
    // measured ones, numbered from FIRST.
    const FIRST: u64 = 1_000_000;
    let cfg_pub = cfg.clone();
    let names = names_a.clone();
    let interval = opts.interval;
    let (up_tx, up_rx) = std::sync::mpsc::channel::<()>();
    let publisher = std::thread::spawn(move || -> Result<()> {
        let node = NodeBuilder::new()
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<Ipc>()
            .map_err(|e| anyhow!("node: {e:?}"))?;
        let tx: Sender<StereoFrame> = Sender::open(&node, &cfg_pub, &names, "hop")?;
        let frame = vec![7u8; FRAME_BYTES];
        let send = |seq: u64| -> Result<()> {
            // SAFETY: the whole frame is copied over the payload first.
            unsafe {
                tx.publish_overwriting(
                    FRAME_BYTES,
                    |meta: &mut StereoFrameMeta, data: &mut [u8]| {
                        // Written like the raw path's frame (a camera writes its frame before it
                        // publishes), so the bridge reads it from the cache as Zenoh does there.
                        data.copy_from_slice(&frame);
                        data[0] = seq as u8;
                        *meta = StereoFrameMeta {
                            header: Header::new(seq, monotonic_ns()),
                            width: 640,
                            height: 480,
                            encoding: ImageEncoding::Rgb8 as u32,
                            ..Default::default()
                        };
                        Ok::<(), std::convert::Infallible>(())
                    },
                )
            }?
            .map_err(|e| match e {})?;
            Ok(())
        };
        let end = Instant::now() + Duration::from_secs(30);
        let mut probe = 1;
        while up_rx.try_recv().is_err() {
            anyhow::ensure!(Instant::now() < end, "no frame crossed the bridges in 30 s");
            send(probe)?;
            probe += 1;
            std::thread::sleep(Duration::from_millis(20));
        }
        for seq in FIRST..FIRST + total as u64 {
            send(seq)?;
            std::thread::sleep(interval);
        }
        Ok(())
    });
    let mut up = false;
    let mut v = Vec::with_capacity(total);
    let mut deadline = Instant::now() + Duration::from_secs(40);
    let mut publisher_done: Option<Instant> = None;
    while v.len() < total && Instant::now() < deadline {
        // Once the publisher is done, wait a little for frames still on their way.
        if publisher.is_finished()
            && publisher_done.get_or_insert_with(Instant::now).elapsed()
                > Duration::from_millis(500)
        {
            break;
        }
        ws.wait_and_process_once_with_timeout(
            |_| CallbackProgression::Continue,
            Duration::from_millis(50),
        )
        .map_err(|e| anyhow!("WaitSet: {e:?}"))?;
        rx.clear_events();
        while let Some(s) = rx.receive()? {
            let now = monotonic_ns();
            let h = s.user_header().header();
            if h.seq >= FIRST {
                v.push(BridgedSample::of(h, now));
                deadline = Instant::now() + Duration::from_secs(5);
            } else if !up {
                up = true;
                let _ = up_tx.send(());
            }
        }
    }
    drop(guard);
    publisher
        .join()
        .map_err(|_| anyhow!("the publisher thread panicked"))??;
    anyhow::ensure!(
        v.len() > opts.warmup,
        "only {} of {total} frames crossed the bridges",
        v.len()
    );
    Ok(v[opts.warmup..].to_vec())
}

/// Runs both paths, interleaved in rounds so drift hits both alike.
pub fn run(
    cmd: &ChildCommand,
    opts: &ZenohOptions,
    mut progress: impl FnMut(&str),
) -> Result<ZenohReport> {
    anyhow::ensure!(
        opts.bridge.is_file(),
        "{} not found: build it beside regrasp (cargo build --release -p bridge --bin regrasp-zenoh)",
        opts.bridge.display()
    );
    let dir = tempfile::tempdir()?;
    let per_round = opts.samples.div_ceil(opts.rounds.max(1));
    let (mut raw, mut bridged) = (Vec::new(), Vec::new());
    for round in 0..opts.rounds.max(1) {
        progress(&format!("round {}/{}: raw zenoh", round + 1, opts.rounds));
        raw.extend(run_raw(cmd, dir.path(), per_round, opts)?);
        progress(&format!("round {}/{}: two bridges", round + 1, opts.rounds));
        bridged.extend(run_bridged(dir.path(), per_round, opts)?);
    }
    runtime::hygiene::cleanup_dead_nodes();
    let of = |f: fn(&BridgedSample) -> u64| Latency::of(&bridged.iter().map(f).collect::<Vec<_>>());
    let segments = Segments {
        into_bridge: of(|s| s.into_bridge),
        across: of(|s| s.across),
        out_of_bridge: of(|s| s.out_of_bridge),
    };
    let bridged: Vec<u64> = bridged.iter().map(|s| s.total).collect();
    let (r, b) = (Latency::of(&raw), Latency::of(&bridged));
    let to_us = |ns: &[u64]| -> Vec<f64> { ns.iter().map(|n| *n as f64 / 1e3).collect() };
    Ok(ZenohReport {
        bytes: FRAME_BYTES,
        interval_us: opts.interval.as_micros() as u64,
        raw: r,
        bridged: b,
        segments,
        ratio_p50: b.p50_us / r.p50_us.max(1e-9),
        ratio_p99: b.p99_us / r.p99_us.max(1e-9),
        raw_us: to_us(&raw),
        bridged_us: to_us(&bridged),
    })
}
