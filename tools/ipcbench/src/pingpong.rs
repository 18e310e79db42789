//! Round trips for criterion: a persistent child answers each message with a 1-byte echo, so
//! one iteration is "publish the payload, be woken by the echo" in wall-clock time.

use crate::hop::{BENCH_CONFIG, ChildCommand, Path, unique_prefix, wait_ready};
use crate::raw::{RawPublisher, RawSubscriber};
use anyhow::{Context as _, Result};
use iceoryx2::prelude::*;
use runtime::config::PipelineConfig;
use runtime::{Ipc, Receiver, Sender};
use shared_types::clock::monotonic_ns;
use shared_types::{Header, ImageEncoding, ServiceNames, StereoFrame, StereoFrameMeta};
use std::time::Duration;

// one per benchmark run, never moved: the variants' sizes do not matter
#[allow(clippy::large_enum_variant)]
enum Ports {
    Raw {
        tx: RawPublisher,
        rx: RawSubscriber,
    },
    Runtime {
        tx: Sender<StereoFrame>,
        rx: Receiver<StereoFrame>,
    },
}

pub struct PingPong {
    child: launcher::child::Child,
    _dir: tempfile::TempDir,
    // Ports before the node: fields drop in order.
    ports: Ports,
    ws: WaitSet<Ipc>,
    _node: Node<Ipc>,
    bytes: usize,
    seq: u64,
}

impl PingPong {
    pub fn start(cmd: &ChildCommand, path: Path, bytes: usize) -> Result<PingPong> {
        let dir = tempfile::tempdir()?;
        let config = dir.path().join("bench.toml");
        std::fs::write(&config, BENCH_CONFIG)?;
        let prefix = unique_prefix();
        let mut args = cmd.leading_args.clone();
        let role = if path == Path::Raw {
            "raw-echo"
        } else {
            "runtime"
        };
        args.extend(
            [
                "--path",
                role,
                "--samples",
                "0",
                "--out",
                &dir.path().join("unused.json").display().to_string(),
                "--config",
                &config.display().to_string(),
                "--name",
                "probe",
                "--prefix",
                &prefix,
            ]
            .map(String::from),
        );
        let mut child =
            launcher::child::spawn(&cmd.exe, &args, true).context("starting the echo process")?;
        wait_ready(&mut child)?;
        let node = NodeBuilder::new()
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<Ipc>()
            .map_err(|e| anyhow::anyhow!("node: {e:?}"))?;
        let ports = match path {
            Path::Raw => Ports::Raw {
                tx: RawPublisher::new(&node, &format!("{prefix}/raw"), bytes)?,
                rx: RawSubscriber::new(&node, &format!("{prefix}/raw_echo"))?,
            },
            Path::Runtime => {
                let cfg = PipelineConfig::parse(BENCH_CONFIG, &config)?;
                let names = ServiceNames::new(&prefix).map_err(anyhow::Error::msg)?;
                Ports::Runtime {
                    tx: Sender::open(&node, &cfg, &names, "hop")?,
                    rx: Receiver::open(&node, &cfg, &names, "sink")?,
                }
            }
        };
        let ws = WaitSetBuilder::new()
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<Ipc>()
            .map_err(|e| anyhow::anyhow!("WaitSet: {e:?}"))?;
        let mut pp = PingPong {
            child,
            _dir: dir,
            ports,
            ws,
            _node: node,
            bytes,
            seq: 0,
        };
        // The first exchanges connect the ports; do not time them.
        for _ in 0..3 {
            pp.round_trip()?;
        }
        Ok(pp)
    }

    /// Publishes one message and waits for its echo; returns the wall-clock round trip.
    pub fn round_trip(&mut self) -> Result<Duration> {
        self.seq += 1;
        let seq = self.seq;
        let t0 = monotonic_ns();
        let listener = match &self.ports {
            Ports::Raw { tx, rx } => {
                tx.send(seq)?;
                rx.listener()
            }
            Ports::Runtime { tx, rx } => {
                let (w, h) = if self.bytes == 2 * 640 * 480 * 3 {
                    (640, 480)
                } else {
                    (self.bytes as u32 / 6, 1)
                };
                tx.publish(self.bytes, |meta: &mut StereoFrameMeta, data: &mut [u8]| {
                    data[0] = seq as u8;
                    *meta = StereoFrameMeta {
                        header: Header::new(seq, t0),
                        width: w,
                        height: h,
                        encoding: ImageEncoding::Rgb8 as u32,
                        ..Default::default()
                    };
                    Ok::<(), std::convert::Infallible>(())
                })?
                .map_err(|e| match e {})?;
                rx.listener()
            }
        };
        let guard = self
            .ws
            .attach_notification(listener)
            .map_err(|e| anyhow::anyhow!("attach: {e:?}"))?;
        let mut got = 0;
        let deadline = t0 + 2_000_000_000;
        while got == 0 {
            anyhow::ensure!(monotonic_ns() < deadline, "no echo within 2 s");
            self.ws
                .wait_and_process_once_with_timeout(
                    |_| CallbackProgression::Stop,
                    Duration::from_millis(100),
                )
                .map_err(|e| anyhow::anyhow!("WaitSet: {e:?}"))?;
            got += match &self.ports {
                Ports::Raw { rx, .. } => rx.drain(),
                Ports::Runtime { rx, .. } => {
                    rx.clear_events();
                    let mut n = 0;
                    while rx.receive()?.is_some() {
                        n += 1;
                    }
                    n
                }
            };
        }
        drop(guard);
        Ok(Duration::from_nanos(monotonic_ns() - t0))
    }
}

impl Drop for PingPong {
    fn drop(&mut self) {
        self.child.signal(launcher::child::Signal::SIGTERM);
        launcher::child::wait(self.child.pid);
    }
}
