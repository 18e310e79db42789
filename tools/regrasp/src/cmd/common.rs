//! What several verbs share: the pipeline config, the prefix, a node.

use anyhow::{Context as _, Result};
use iceoryx2::prelude::*;
use runtime::Ipc;
use runtime::config::PipelineConfig;
use shared_types::ServiceNames;
use std::path::{Path, PathBuf};

#[derive(Debug, Clone, clap::Args)]
pub struct PipelineArgs {
    /// Pipeline config file.
    #[arg(long, default_value = "config/pipeline.toml", env = "REGRASP_CONFIG")]
    pub config: PathBuf,
    /// Service-name prefix (overrides `pipeline.prefix`), so two pipelines never collide.
    #[arg(long, env = "REGRASP_PREFIX")]
    pub prefix: Option<String>,
    /// This process's `[[process]]` name when started by `regrasp launch`.
    #[arg(long)]
    pub name: Option<String>,
}

pub struct Pipeline {
    pub config: PipelineConfig,
    pub names: ServiceNames,
    pub node: Node<Ipc>,
}

impl PipelineArgs {
    pub fn open(&self, default_node_name: &str) -> Result<Pipeline> {
        let config = PipelineConfig::load(&self.config)?;
        if let Some(n) = &self.name {
            config.process(n)?;
        }
        let prefix = self
            .prefix
            .clone()
            .unwrap_or_else(|| config.pipeline.prefix.clone());
        let names = ServiceNames::new(&prefix).map_err(|m| anyhow::anyhow!("--prefix: {m}"))?;
        runtime::hygiene::cleanup_dead_nodes();
        let node_name = self.name.as_deref().unwrap_or(default_node_name);
        let node = NodeBuilder::new()
            .name(
                &NodeName::new(node_name)
                    .map_err(|e| anyhow::anyhow!("node name `{node_name}`: {e:?}"))?,
            )
            .create::<Ipc>()
            .map_err(|e| anyhow::anyhow!("cannot create iceoryx2 node: {e:?}"))?;
        Ok(Pipeline {
            config,
            names,
            node,
        })
    }
}

/// The service a tool publishes on or reads: `--service`, else the launched process's first
/// output (or input), else the config's only service of that type.
pub fn pick_service(
    p: &Pipeline,
    args: &PipelineArgs,
    explicit: Option<&str>,
    kind: shared_types::TopicKind,
    output: bool,
) -> Result<String> {
    if let Some(s) = explicit {
        p.config.service(s, kind)?;
        return Ok(s.to_string());
    }
    if let Some(n) = &args.name {
        let proc_ = p.config.process(n)?;
        let ports = if output {
            &proc_.outputs
        } else {
            &proc_.inputs
        };
        // The process's port carrying this message type (a tool has one per type).
        if let Some(s) = ports
            .values()
            .find(|s| p.config.services.get(*s).is_some_and(|c| c.kind == kind))
        {
            return Ok(s.clone());
        }
    }
    let of_kind = p.config.services_of(kind);
    match of_kind.as_slice() {
        [one] => Ok(one.to_string()),
        [] => anyhow::bail!(
            "{}: no service of type {} under [services]",
            p.config.file.display(),
            kind.type_name()
        ),
        many => anyhow::bail!(
            "{}: several {} services ({}); choose one with --service",
            p.config.file.display(),
            kind.type_name(),
            many.join(", ")
        ),
    }
}

pub fn stderr_is_tty() -> bool {
    use std::io::IsTerminal;
    std::io::stderr().is_terminal()
}

/// The camera's mounted pose (`torso <- camera`) for sources that carry none: from `camera`,
/// else `camera.toml` beside the pipeline config, else the built-in camera (said in the log).
pub fn mounted_pose(pipeline_config: &Path, camera: Option<&Path>) -> Result<shared_types::Pose> {
    let beside = pipeline_config
        .parent()
        .unwrap_or(Path::new("."))
        .join("camera.toml");
    let path = match camera {
        Some(p) => p.to_path_buf(),
        None if beside.is_file() => beside,
        None => {
            tracing::info!(
                "no {}: sources without a camera pose take the built-in camera's",
                beside.display()
            );
            return Ok(synth::StereoCamera::default_bumblebee().pose());
        }
    };
    let camera = synth::StereoCamera::load(&path)
        .with_context(|| format!("camera file {}", path.display()))?;
    Ok(camera.pose())
}

/// Writes `text` to stdout; a closed pipe (`| head`) ends the output, not the process with a
/// panic as `println!` would.
pub fn print_text(text: &str) -> Result<()> {
    use std::io::Write as _;
    match std::io::stdout().lock().write_all(text.as_bytes()) {
        Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => Err(e.into()),
        _ => Ok(()),
    }
}

/// A report on stdout: pretty JSON with `json`, else its table.
pub fn print_report<T: serde::Serialize + std::fmt::Display>(report: &T, json: bool) -> Result<()> {
    if json {
        print_json(report)
    } else {
        print_text(&report.to_string())
    }
}

/// `value` as pretty JSON on stdout, through [`print_text`].
pub fn print_json<T: serde::Serialize + ?Sized>(value: &T) -> Result<()> {
    print_text(&format!("{}\n", serde_json::to_string_pretty(value)?))
}
