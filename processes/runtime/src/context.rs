//! A stage process's context: its config entry, its node, service names, readiness.

use crate::args::ProcessArgs;
use crate::config::{ConfigError, PipelineConfig, ProcessConfig};
use crate::error::{PortOpenError, RunError};
use crate::ports::{Receiver, Sender};
use crate::stage::Port;
use crate::{Ipc, hygiene, readiness};
use iceoryx2::prelude::*;
use shared_types::{Component, ServiceNames, Topic};

/// What a stage process knows about itself: the pipeline config, its own entry, the service
/// names under its prefix, and its iceoryx2 node.
pub struct Context {
    /// The whole pipeline config.
    pub config: PipelineConfig,
    /// This process's `[[process]]` entry.
    pub process: ProcessConfig,
    /// Service names under the prefix in use.
    pub names: ServiceNames,
    /// The process's iceoryx2 node.
    pub node: Node<Ipc>,
}

impl Context {
    /// Loads the config, finds this process's entry, cleans up dead nodes, creates the node.
    pub fn new(args: &ProcessArgs) -> Result<Context, RunError> {
        let config = PipelineConfig::load(&args.config)?;
        let process = config.process(&args.name)?.clone();
        let prefix = args
            .prefix
            .clone()
            .unwrap_or_else(|| config.pipeline.prefix.clone());
        let names = ServiceNames::new(&prefix).map_err(|m| ConfigError {
            file: config.file.clone(),
            key: "--prefix".into(),
            message: m,
        })?;
        hygiene::cleanup_dead_nodes();
        let node_name =
            NodeName::new(&process.name).map_err(|_| RunError::NodeName(process.name.clone()))?;
        let node = NodeBuilder::new()
            .name(&node_name)
            .create::<Ipc>()
            .map_err(|source| RunError::Node {
                name: process.name.clone(),
                source,
            })?;
        Ok(Context {
            config,
            process,
            names,
            node,
        })
    }

    fn config_error(&self, key: String, message: String) -> ConfigError {
        ConfigError {
            file: self.config.file.clone(),
            key,
            message,
        }
    }

    /// The services this process's `inputs` and `outputs` map the stage's ports to, in port
    /// order (`None` for an unmapped optional output). A missing required port or a port the
    /// stage does not have is an error naming the key.
    pub fn port_services(
        &self,
        inputs: &[Port],
        outputs: &[Port],
    ) -> Result<(Vec<String>, Vec<Option<String>>), ConfigError> {
        let ins = self.map_ports("inputs", inputs, &self.process.inputs)?;
        let ins = ins
            .into_iter()
            .zip(inputs)
            .map(|(s, p)| s.ok_or_else(|| self.missing("inputs", p, inputs)))
            .collect::<Result<Vec<_>, _>>()?;
        let outs = self.map_ports("outputs", outputs, &self.process.outputs)?;
        Ok((ins, outs))
    }

    fn map_ports(
        &self,
        kind: &str,
        ports: &[Port],
        mapped: &std::collections::BTreeMap<String, String>,
    ) -> Result<Vec<Option<String>>, ConfigError> {
        if let Some(unknown) = mapped.keys().find(|k| !ports.iter().any(|p| p.name == *k)) {
            return Err(self.config_error(
                format!("process `{}`.{kind}.{unknown}", self.process.name),
                format!(
                    "this stage has no {kind} port `{unknown}`; its {kind} are {}",
                    port_list(ports)
                ),
            ));
        }
        let mut out = Vec::with_capacity(ports.len());
        for p in ports {
            match mapped.get(p.name) {
                Some(s) => out.push(Some(s.clone())),
                None if p.required => return Err(self.missing(kind, p, ports)),
                None => out.push(None),
            }
        }
        Ok(out)
    }

    fn missing(&self, kind: &str, port: &Port, ports: &[Port]) -> ConfigError {
        self.config_error(
            format!("process `{}`.{kind}", self.process.name),
            format!(
                "port `{}` is not mapped to a service; this stage's {kind} are {} (e.g. {kind} = {{ {} = \"<service>\" }})",
                port.name,
                port_list(ports),
                port.name
            ),
        )
    }

    /// Opens a receiver on `service`.
    pub fn receiver<T: Topic>(&self, service: &str) -> Result<Receiver<T>, PortOpenError> {
        Receiver::open(&self.node, &self.config, &self.names, service)
    }

    /// Opens a sender on `service`.
    pub fn sender<T: Topic>(&self, service: &str) -> Result<Sender<T>, PortOpenError> {
        Sender::open(&self.node, &self.config, &self.names, service)
    }

    /// The paper components this process stamps.
    pub fn components(&self) -> &[Component] {
        &self.process.components
    }

    /// Parses this process's `settings` table into the stage's own config type; errors name the
    /// file, the process and the key.
    pub fn settings<S: serde::de::DeserializeOwned>(&self) -> Result<S, ConfigError> {
        let table = toml::Value::Table(self.process.settings.clone());
        S::deserialize(table).map_err(|e| {
            self.config_error(
                format!("process `{}`.settings", self.process.name),
                e.to_string().trim().to_string(),
            )
        })
    }

    /// Tells the launcher this process is ready.
    pub fn notify_ready(&self) -> Result<(), RunError> {
        readiness::notify_ready().map_err(RunError::Readiness)?;
        tracing::info!(process = %self.process.name, prefix = %self.names.prefix(), "ready");
        Ok(())
    }
}

fn port_list(ports: &[Port]) -> String {
    let names: Vec<String> = ports
        .iter()
        .map(|p| {
            if p.required {
                format!("`{}`", p.name)
            } else {
                format!("`{}` (optional)", p.name)
            }
        })
        .collect();
    if names.is_empty() {
        "none".into()
    } else {
        names.join(", ")
    }
}
