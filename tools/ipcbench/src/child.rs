//! The subscriber process of a hop: bare iceoryx2, or the runtime's stage loop whose stage
//! records the latency at the moment it is called.

use crate::raw::RawSubscriber;
use anyhow::Result;
use iceoryx2::prelude::*;
use runtime::{In, Ipc, Msg, Out, Port, ProcessArgs, Stage, StepContext, Writer};
use shared_types::StereoFrame;
use shared_types::clock::monotonic_ns;
use shared_types::topic::Meta as _;
use std::path::PathBuf;

#[derive(Debug, Clone, clap::Args)]
pub struct ChildArgs {
    /// `raw`, `raw-echo`, `runtime` (which also answers each frame on `sink`) or `zenoh-raw`.
    #[arg(long)]
    pub path: String,
    #[arg(long)]
    pub samples: usize,
    /// Where to write the latencies (JSON array of ns).
    #[arg(long)]
    pub out: PathBuf,
    /// `zenoh-raw`: the endpoint to listen on.
    #[arg(long)]
    pub endpoint: Option<String>,
    /// `zenoh-raw`: the key expression to subscribe to.
    #[arg(long)]
    pub key: Option<String>,
    #[command(flatten)]
    pub process: ProcessArgs,
}

/// The stage of the runtime path: notes `now - publish time` of each frame.
struct Probe {
    latencies: Vec<u64>,
    out: PathBuf,
}

impl Stage for Probe {
    type Input = In<StereoFrame>;
    type Output = Out<StereoFrame>;
    type Error = std::convert::Infallible;
    const INPUTS: &'static [Port] = &[Port::new("frame")];
    const OUTPUTS: &'static [Port] = &[Port::new("echo")];

    fn process(
        &mut self,
        _ctx: &StepContext,
        input: Msg<'_, StereoFrame>,
        out: &mut Writer<'_, StereoFrame>,
    ) -> Result<(), Self::Error> {
        // Measured here: after the wake-up, the receive and the output loan of the runtime.
        out.publish(1, |m| {
            self.latencies
                .push(monotonic_ns().saturating_sub(input.meta.header().publish_ns));
            m.data[0] = input.data[0];
        });
        Ok(())
    }
}

impl Drop for Probe {
    fn drop(&mut self) {
        let _ = std::fs::write(
            &self.out,
            serde_json::to_vec(&self.latencies).unwrap_or_default(),
        );
    }
}

/// The node and service prefix of the bare-iceoryx2 roles.
fn raw_node(a: &ChildArgs) -> Result<(Node<Ipc>, String)> {
    let node = NodeBuilder::new()
        .create::<Ipc>()
        .map_err(|e| anyhow::anyhow!("node: {e:?}"))?;
    Ok((
        node,
        a.process
            .prefix
            .clone()
            .unwrap_or_else(|| "ipcbench".into()),
    ))
}

pub fn main(a: &ChildArgs) -> Result<()> {
    runtime::logging::init("warn");
    match a.path.as_str() {
        "raw" => {
            let (node, prefix) = raw_node(a)?;
            let sub = RawSubscriber::new(&node, &format!("{prefix}/raw"))?;
            let v = sub.collect(a.samples)?;
            std::fs::write(&a.out, serde_json::to_vec(&v)?)?;
            Ok(())
        }
        "runtime" => {
            let ctx = runtime::Context::new(&a.process)?;
            // Ends at SIGTERM from the parent; the probe writes its file when dropped.
            runtime::run(
                &ctx,
                Probe {
                    latencies: Vec::with_capacity(a.samples),
                    out: a.out.clone(),
                },
            )?;
            Ok(())
        }
        "raw-echo" => {
            let (node, prefix) = raw_node(a)?;
            let sub = RawSubscriber::new(&node, &format!("{prefix}/raw"))?;
            let echo = crate::raw::RawPublisher::new(&node, &format!("{prefix}/raw_echo"), 1)?;
            sub.echo(&echo)
        }
        "zenoh-raw" => {
            let (Some(endpoint), Some(key)) = (&a.endpoint, &a.key) else {
                anyhow::bail!("--path zenoh-raw needs --endpoint and --key");
            };
            crate::bridged::raw_child(endpoint, key, a.samples, &a.out)
        }
        other => anyhow::bail!("--path must be raw, raw-echo, runtime or zenoh-raw, got `{other}`"),
    }
}
