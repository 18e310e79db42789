//! A stage process's context: its config entry, its node, service names, readiness.

use crate::args::ProcessArgs;
use crate::config::{PipelineConfig, ProcessConfig};
use crate::ports::{Receiver, Sender};
use crate::{Ipc, hygiene, readiness};
use anyhow::{Context as _, Result};
use iceoryx2::prelude::*;
use shared_types::{Component, ServiceNames, Topic};

pub struct Context {
    pub config: PipelineConfig,
    pub process: ProcessConfig,
    pub names: ServiceNames,
    pub node: Node<Ipc>,
}

impl Context {
    /// Loads the config, finds this process's entry, cleans up dead nodes, creates the node.
    pub fn new(args: &ProcessArgs) -> Result<Context> {
        let config = PipelineConfig::load(&args.config)?;
        let process = config.process(&args.name)?.clone();
        let prefix = args
            .prefix
            .clone()
            .unwrap_or_else(|| config.pipeline.prefix.clone());
        let names = ServiceNames::new(&prefix).map_err(|m| anyhow::anyhow!("--prefix: {m}"))?;
        hygiene::cleanup_dead_nodes();
        let node_name = NodeName::new(&process.name).map_err(|e| {
            anyhow::anyhow!(
                "process name `{}` is not a valid node name: {e:?}",
                process.name
            )
        })?;
        let node = NodeBuilder::new()
            .name(&node_name)
            .create::<Ipc>()
            .map_err(|e| anyhow::anyhow!("cannot create iceoryx2 node: {e:?}"))?;
        Ok(Context {
            config,
            process,
            names,
            node,
        })
    }

    /// The `i`-th input service of this process.
    pub fn input_name(&self, i: usize) -> Result<&str> {
        self.process
            .inputs
            .get(i)
            .map(String::as_str)
            .with_context(|| {
                format!(
                    "{}: process `{}` needs at least {} input(s) in `inputs`",
                    self.config.file.display(),
                    self.process.name,
                    i + 1
                )
            })
    }

    /// The `i`-th output service of this process.
    pub fn output_name(&self, i: usize) -> Result<&str> {
        self.process
            .outputs
            .get(i)
            .map(String::as_str)
            .with_context(|| {
                format!(
                    "{}: process `{}` needs at least {} output(s) in `outputs`",
                    self.config.file.display(),
                    self.process.name,
                    i + 1
                )
            })
    }

    pub fn receiver<T: Topic>(&self, service: &str) -> Result<Receiver<T>> {
        Receiver::open(&self.node, &self.config, &self.names, service)
    }

    pub fn sender<T: Topic>(&self, service: &str) -> Result<Sender<T>> {
        Sender::open(&self.node, &self.config, &self.names, service)
    }

    /// The paper components this process stamps.
    pub fn components(&self) -> Vec<Component> {
        self.process
            .components
            .iter()
            .filter_map(|c| Component::from_name(c))
            .collect()
    }

    /// Parses this process's `settings` table into the stage's own config type; errors name the key.
    pub fn settings<S: serde::de::DeserializeOwned>(&self) -> Result<S> {
        let table = toml::Value::Table(self.process.settings.clone());
        S::deserialize(table).map_err(|e| {
            anyhow::anyhow!(
                "{}: process `{}` settings: {e}",
                self.config.file.display(),
                self.process.name
            )
        })
    }

    /// Tells the launcher this process is ready.
    pub fn notify_ready(&self) -> Result<()> {
        readiness::notify_ready().context("reporting readiness to the launcher")?;
        tracing::info!(process = %self.process.name, prefix = %self.names.prefix(), "ready");
        Ok(())
    }
}
