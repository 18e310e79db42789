//! `pipeline.toml`: the process set, its services, queue policies, restart policies and the
//! latency budget of each paper component. Every error names the file, the key and what was
//! expected.

// `!(x > 0.0)` is meant: it rejects NaN too.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use serde::Deserialize;
use shared_types::{Component, TopicKind, names};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// A config problem: which file, which key, what was wrong.
#[derive(Debug, thiserror::Error)]
#[error("{}: {key}: {message}", file.display())]
pub struct ConfigError {
    /// The file.
    pub file: PathBuf,
    /// Dotted key path, e.g. `services.stereo_frame.queue`.
    pub key: String,
    /// What was wrong, and what was expected.
    pub message: String,
}

fn err(file: &Path, key: impl Into<String>, message: impl Into<String>) -> ConfigError {
    ConfigError {
        file: file.to_path_buf(),
        key: key.into(),
        message: message.into(),
    }
}

/// How a subscriber treats samples it has not taken yet.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum QueuePolicy {
    /// Keep only the newest sample: a slow stage never builds a backlog (frames, clouds).
    #[default]
    Latest,
    /// Keep up to `depth` samples and process each in order (commands).
    Fifo,
}

/// What the launcher does when a process exits.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum RestartPolicy {
    #[default]
    /// Never restart it.
    Never,
    /// Restart it when it exits with an error.
    OnFailure,
    /// Restart it whenever it exits.
    Always,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
/// `[pipeline]`: names and timeouts of the whole set.
pub struct PipelineSection {
    /// Prefix of every service name.
    pub prefix: String,
    /// Seconds the launcher waits for each process to report ready.
    #[serde(default = "default_ready_timeout")]
    pub ready_timeout_s: f64,
    /// Seconds between SIGTERM and SIGKILL at shutdown.
    #[serde(default = "default_shutdown_timeout")]
    pub shutdown_timeout_s: f64,
}

fn default_ready_timeout() -> f64 {
    5.0
}
fn default_shutdown_timeout() -> f64 {
    3.0
}

/// Image size limits: stereo pairs and organised clouds are sized from these. Every key is
/// optional: the defaults are [`FrameLimits::default`]'s (a struct whose keys are all optional
/// reads its defaults from its `Default`; one with required keys names a default per field).
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FrameLimits {
    /// Size the shared-memory pools are first made for.
    pub width: u32,
    /// Initial frame height (pixels).
    pub height: u32,
    /// Largest frame accepted; bigger frames are an error, never a silent crop.
    pub max_width: u32,
    /// Largest frame height (pixels).
    pub max_height: u32,
}

impl Default for FrameLimits {
    fn default() -> Self {
        FrameLimits {
            width: 640,
            height: 480,
            max_width: 1280,
            max_height: 960,
        }
    }
}

/// One publish-subscribe service.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ServiceConfig {
    /// Message type: StereoFrame, PointCloud, GraspHypothesis, HandoverPlan, ArmCommand, JointState.
    #[serde(rename = "type")]
    pub kind_name: String,
    #[serde(skip, default = "default_kind")]
    /// The message type, parsed at load time.
    pub kind: TopicKind,
    #[serde(default)]
    /// `latest` or `fifo`.
    pub queue: QueuePolicy,
    /// Samples a subscriber buffers (1 for `latest`).
    #[serde(default = "one")]
    pub depth: usize,
    /// Samples a subscriber may hold at once (a join or a state input holds one).
    #[serde(default = "default_borrowed")]
    pub max_borrowed: usize,
    #[serde(default = "default_subscribers")]
    /// Subscribers the service admits.
    pub max_subscribers: usize,
    #[serde(default = "default_publishers")]
    /// Publishers the service admits.
    pub max_publishers: usize,
    /// Largest element count of one message of a non-image topic.
    #[serde(default = "default_max_elements")]
    pub max_elements: usize,
}

fn default_kind() -> TopicKind {
    TopicKind::StereoFrame
}
fn one() -> usize {
    1
}
fn default_borrowed() -> usize {
    4
}
fn default_subscribers() -> usize {
    6
}
fn default_publishers() -> usize {
    2
}
fn default_max_elements() -> usize {
    64
}

/// A latency budget in milliseconds: the paper's measurement (ceiling) and our target.
#[derive(Debug, Clone, Copy, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Budget {
    /// The paper's Table I value, the ceiling.
    pub paper_ms: f64,
    /// Our target.
    pub target_ms: f64,
}

/// One process of the set.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProcessConfig {
    /// The process's name (its iceoryx2 node name, and `--name`).
    pub name: String,
    /// Binary name (looked up beside the `regrasp` binary, then on PATH) or path.
    pub command: String,
    #[serde(default)]
    /// Arguments before the ones the launcher appends.
    pub args: Vec<String>,
    /// Input ports: port name (the stage's) → service name (`inputs = { frame = "stereo_frame" }`).
    #[serde(default)]
    pub inputs: BTreeMap<String, String>,
    /// Output ports: port name → service name.
    #[serde(default)]
    pub outputs: BTreeMap<String, String>,
    /// Paper components this process computes (stamped around each step), by name.
    #[serde(default, rename = "components")]
    pub component_names: Vec<String>,
    /// The same, parsed at load time.
    #[serde(skip)]
    pub components: Vec<Component>,
    #[serde(default)]
    /// What the launcher does when it exits.
    pub restart: RestartPolicy,
    #[serde(default = "default_max_restarts")]
    /// Restarts before the launcher gives up.
    pub max_restarts: u32,
    #[serde(default = "default_backoff_ms")]
    /// First back-off between restarts (ms), doubling.
    pub backoff_ms: u64,
    #[serde(default = "default_backoff_max_ms")]
    /// Largest back-off (ms).
    pub backoff_max_ms: u64,
    /// Seconds a restarted process must have run for its restart count and back-off to start
    /// again from zero: crashes spread over a long day never add up to `max_restarts`.
    #[serde(default = "default_healthy_after_s")]
    pub healthy_after_s: f64,
    /// A required process that cannot start makes `launch` fail.
    #[serde(default = "yes")]
    pub required: bool,
    /// `false`: `launch` skips it unless asked (`--with NAME`), e.g. the live camera on a PC
    /// that replays recordings.
    #[serde(default = "yes")]
    pub enabled: bool,
    /// Whether the process reports readiness (stages do; a plain tool may not).
    #[serde(default = "yes")]
    pub notify_ready: bool,
    /// Stage-specific settings, parsed by the stage itself.
    #[serde(default)]
    pub settings: toml::Table,
}

fn default_max_restarts() -> u32 {
    5
}
fn default_backoff_ms() -> u64 {
    100
}
fn default_backoff_max_ms() -> u64 {
    5_000
}
fn default_healthy_after_s() -> f64 {
    10.0
}
fn yes() -> bool {
    true
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct PipelineFile {
    pipeline: PipelineSection,
    #[serde(default)]
    frame: FrameLimits,
    #[serde(default)]
    services: BTreeMap<String, ServiceConfig>,
    #[serde(default)]
    budget: BTreeMap<String, Budget>,
    #[serde(default, rename = "process")]
    processes: Vec<ProcessConfig>,
}

/// The validated pipeline configuration.
#[derive(Debug, Clone)]
pub struct PipelineConfig {
    /// The file it was read from.
    pub file: PathBuf,
    /// `[pipeline]`.
    pub pipeline: PipelineSection,
    /// `[frame]`.
    pub frame: FrameLimits,
    /// `[services]`, by name.
    pub services: BTreeMap<String, ServiceConfig>,
    /// Per component name (and `total`).
    pub budget: BTreeMap<String, Budget>,
    /// `[[process]]`, in start order.
    pub processes: Vec<ProcessConfig>,
}

impl PipelineConfig {
    /// Reads and validates a pipeline file.
    pub fn load(path: &Path) -> Result<PipelineConfig, ConfigError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| err(path, "(file)", format!("cannot read: {e}")))?;
        Self::parse(&text, path)
    }

    /// Parses and validates pipeline TOML; `path` is used in messages.
    pub fn parse(text: &str, path: &Path) -> Result<PipelineConfig, ConfigError> {
        let raw: PipelineFile = toml::from_str(text).map_err(|e| {
            let msg = e.message().to_string();
            let key = e
                .span()
                .map(|s| {
                    let line = text[..s.start.min(text.len())].matches('\n').count() + 1;
                    format!("line {line}")
                })
                .unwrap_or_else(|| "(document)".into());
            err(path, key, msg)
        })?;
        let mut cfg = PipelineConfig {
            file: path.to_path_buf(),
            pipeline: raw.pipeline,
            frame: raw.frame,
            services: raw.services,
            budget: raw.budget,
            processes: raw.processes,
        };
        cfg.validate()?;
        Ok(cfg)
    }

    fn validate(&mut self) -> Result<(), ConfigError> {
        let f = self.file.clone();
        let f = f.as_path();
        names::validate_name(&self.pipeline.prefix).map_err(|m| err(f, "pipeline.prefix", m))?;
        if !(self.pipeline.ready_timeout_s > 0.0) {
            return Err(err(
                f,
                "pipeline.ready_timeout_s",
                "expected a number of seconds > 0",
            ));
        }
        if !(self.pipeline.shutdown_timeout_s > 0.0) {
            return Err(err(
                f,
                "pipeline.shutdown_timeout_s",
                "expected a number of seconds > 0",
            ));
        }
        let fr = self.frame;
        if fr.width == 0 || fr.height == 0 || fr.width > fr.max_width || fr.height > fr.max_height {
            return Err(err(
                f,
                "frame",
                format!(
                    "expected 0 < width <= max_width and 0 < height <= max_height, got {}x{} with maximum {}x{}",
                    fr.width, fr.height, fr.max_width, fr.max_height
                ),
            ));
        }
        for (name, svc) in self.services.iter_mut() {
            names::validate_name(name).map_err(|m| err(f, format!("services.{name}"), m))?;
            svc.kind = TopicKind::from_type_name(&svc.kind_name).ok_or_else(|| {
                let known: Vec<_> = TopicKind::ALL.iter().map(|k| k.type_name()).collect();
                err(
                    f,
                    format!("services.{name}.type"),
                    format!(
                        "unknown message type `{}`; expected one of {}",
                        svc.kind_name,
                        known.join(", ")
                    ),
                )
            })?;
            if svc.depth == 0 {
                return Err(err(
                    f,
                    format!("services.{name}.depth"),
                    "expected at least 1",
                ));
            }
            if svc.queue == QueuePolicy::Latest && svc.depth != 1 {
                return Err(err(
                    f,
                    format!("services.{name}.depth"),
                    format!(
                        "queue = \"latest\" keeps one sample; depth must be 1 (got {}), or use queue = \"fifo\"",
                        svc.depth
                    ),
                ));
            }
            for (key, v) in [
                ("max_borrowed", svc.max_borrowed),
                ("max_subscribers", svc.max_subscribers),
                ("max_publishers", svc.max_publishers),
                ("max_elements", svc.max_elements),
            ] {
                if v == 0 {
                    return Err(err(
                        f,
                        format!("services.{name}.{key}"),
                        "expected at least 1",
                    ));
                }
            }
        }
        for key in self.budget.keys() {
            if key != "total" && Component::from_name(key).is_none() {
                let known: Vec<_> = Component::ALL.iter().map(|c| c.name()).collect();
                return Err(err(
                    f,
                    format!("budget.{key}"),
                    format!(
                        "unknown component; expected `total` or one of {}",
                        known.join(", ")
                    ),
                ));
            }
        }
        for (key, b) in &self.budget {
            if !(b.paper_ms > 0.0) || !(b.target_ms > 0.0) {
                return Err(err(
                    f,
                    format!("budget.{key}"),
                    "expected paper_ms > 0 and target_ms > 0",
                ));
            }
        }
        // Components the file leaves out get the paper's value as both ceiling and target.
        for c in Component::ALL {
            self.budget.entry(c.name().to_string()).or_insert(Budget {
                paper_ms: c.paper_budget_ms(),
                target_ms: c.paper_budget_ms(),
            });
        }
        self.budget.entry("total".into()).or_insert(Budget {
            paper_ms: 695.0,
            target_ms: 695.0,
        });

        let mut seen = std::collections::BTreeSet::new();
        for (i, p) in self.processes.iter().enumerate() {
            let at = format!("process[{i}]");
            names::validate_name(&p.name).map_err(|m| err(f, format!("{at}.name"), m))?;
            if !seen.insert(p.name.clone()) {
                return Err(err(
                    f,
                    format!("{at}.name"),
                    format!("process name `{}` is used twice", p.name),
                ));
            }
            if p.command.trim().is_empty() {
                return Err(err(
                    f,
                    format!("{at}.command"),
                    "expected a binary name or path",
                ));
            }
            for (kind, ports) in [("inputs", &p.inputs), ("outputs", &p.outputs)] {
                for (port, s) in ports.iter() {
                    if !self.services.contains_key(s) {
                        let known: Vec<_> = self.services.keys().cloned().collect();
                        return Err(err(
                            f,
                            format!("{at}.{kind}.{port}"),
                            format!(
                                "process `{}` names service `{s}`, which is not under [services] (known: {})",
                                p.name,
                                known.join(", ")
                            ),
                        ));
                    }
                }
            }
            if p.backoff_ms > p.backoff_max_ms {
                return Err(err(
                    f,
                    format!("{at}.backoff_ms"),
                    "expected backoff_ms <= backoff_max_ms",
                ));
            }
            if !(p.healthy_after_s.is_finite() && p.healthy_after_s >= 0.0) {
                return Err(err(
                    f,
                    format!("{at}.healthy_after_s"),
                    format!(
                        "expected a finite number of seconds >= 0, got {}",
                        p.healthy_after_s
                    ),
                ));
            }
        }
        for (i, p) in self.processes.iter_mut().enumerate() {
            let mut parsed = Vec::with_capacity(p.component_names.len());
            for c in &p.component_names {
                let component = Component::from_name(c).ok_or_else(|| {
                    let known: Vec<_> = Component::ALL.iter().map(|c| c.name()).collect();
                    err(
                        f,
                        format!("process[{i}].components"),
                        format!(
                            "unknown paper component `{c}`; expected one of {}",
                            known.join(", ")
                        ),
                    )
                })?;
                parsed.push(component);
            }
            p.components = parsed;
        }
        Ok(())
    }

    /// The `[[process]]` entry called `name`.
    pub fn process(&self, name: &str) -> Result<&ProcessConfig, ConfigError> {
        self.processes
            .iter()
            .find(|p| p.name == name)
            .ok_or_else(|| {
                let known: Vec<_> = self.processes.iter().map(|p| p.name.as_str()).collect();
                err(
                    &self.file,
                    "process",
                    format!("no process named `{name}` (known: {})", known.join(", ")),
                )
            })
    }

    /// The service called `name`, checked to carry `kind`.
    pub fn service(&self, name: &str, kind: TopicKind) -> Result<&ServiceConfig, ConfigError> {
        let svc = self.services.get(name).ok_or_else(|| {
            err(
                &self.file,
                format!("services.{name}"),
                "no such service under [services]",
            )
        })?;
        if svc.kind != kind {
            return Err(err(
                &self.file,
                format!("services.{name}.type"),
                format!(
                    "expected {} here, the config says {}",
                    kind.type_name(),
                    svc.kind_name
                ),
            ));
        }
        Ok(svc)
    }

    /// The services of a given message type, in name order.
    pub fn services_of(&self, kind: TopicKind) -> Vec<&str> {
        self.services
            .iter()
            .filter(|(_, s)| s.kind == kind)
            .map(|(n, _)| n.as_str())
            .collect()
    }

    /// Largest number of elements a message on `service` may carry.
    pub fn max_elements(&self, svc: &ServiceConfig) -> usize {
        let px = self.frame.max_width as usize * self.frame.max_height as usize;
        match svc.kind {
            TopicKind::StereoFrame => 2 * 3 * px,
            TopicKind::PointCloud => px,
            _ => svc.max_elements,
        }
    }

    /// Elements of a message at the initial frame size (what the pools are first sized for).
    pub fn initial_elements(&self, svc: &ServiceConfig) -> usize {
        let px = self.frame.width as usize * self.frame.height as usize;
        match svc.kind {
            TopicKind::StereoFrame => 2 * 3 * px,
            TopicKind::PointCloud => px,
            _ => svc.max_elements,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MINIMAL: &str = r#"
[pipeline]
prefix = "t"
[services.stereo_frame]
type = "StereoFrame"
[services.point_cloud]
type = "PointCloud"
[[process]]
name = "stereo"
command = "regrasp-stereo"
inputs = { frame = "stereo_frame" }
outputs = { cloud = "point_cloud" }
components = ["acquisition"]
restart = "on-failure"
"#;

    fn parse(s: &str) -> Result<PipelineConfig, ConfigError> {
        PipelineConfig::parse(s, Path::new("pipeline.toml"))
    }

    #[test]
    fn minimal_file_gets_defaults() {
        let c = parse(MINIMAL).unwrap();
        assert_eq!(c.pipeline.ready_timeout_s, 5.0);
        assert_eq!(c.services["stereo_frame"].kind, TopicKind::StereoFrame);
        assert_eq!(
            c.process("stereo").unwrap().restart,
            RestartPolicy::OnFailure
        );
        assert_eq!(c.budget["optimization"].paper_ms, 366.0);
        assert_eq!(c.budget["total"].paper_ms, 695.0);
        assert_eq!(
            c.max_elements(&c.services["stereo_frame"]),
            2 * 3 * 1280 * 960
        );
    }

    #[test]
    fn unknown_key_names_the_key() {
        let e = parse(&MINIMAL.replace("queue_x", "").replace(
            "[services.point_cloud]",
            "[services.point_cloud]\nqueu = \"latest\"",
        ))
        .unwrap_err()
        .to_string();
        assert!(e.contains("pipeline.toml") && e.contains("queu"), "{e}");
    }

    #[test]
    fn unknown_type_and_service_are_named() {
        let e = parse(&MINIMAL.replace("\"PointCloud\"", "\"Cloud\"")).unwrap_err();
        assert_eq!(e.key, "services.point_cloud.type");
        assert!(e.message.contains("Cloud") && e.message.contains("PointCloud"));
        let e = parse(&MINIMAL.replace("cloud = \"point_cloud\"", "cloud = \"pointcloud\""))
            .unwrap_err();
        assert_eq!(e.key, "process[0].outputs.cloud");
        assert!(e.message.contains("pointcloud"));
    }

    #[test]
    fn bad_values_are_rejected() {
        let e = parse(&MINIMAL.replace("restart = \"on-failure\"", "restart = \"sometimes\""))
            .unwrap_err();
        assert!(e.message.contains("sometimes"), "{e}");
        let e = parse(&MINIMAL.replace(
            "[services.point_cloud]",
            "[services.point_cloud]\ndepth = 3",
        ))
        .unwrap_err();
        assert_eq!(e.key, "services.point_cloud.depth");
        let e = parse(&MINIMAL.replace("prefix = \"t\"", "prefix = \"has space\"")).unwrap_err();
        assert_eq!(e.key, "pipeline.prefix");
        let e = parse(&format!(
            "{MINIMAL}\n[budget.optimisation]\npaper_ms = 1\ntarget_ms = 1\n"
        ))
        .unwrap_err();
        assert_eq!(e.key, "budget.optimisation");
        let e = parse(&format!("{MINIMAL}\n[frame]\nwidth = 2000\n")).unwrap_err();
        assert_eq!(e.key, "frame");
        let e = parse(&MINIMAL.replace(
            "components = [\"acquisition\"]",
            "components = [\"stereo\"]",
        ))
        .unwrap_err();
        assert_eq!(e.key, "process[0].components");
    }

    #[test]
    fn lookups_check_the_type() {
        let c = parse(MINIMAL).unwrap();
        assert!(c.service("point_cloud", TopicKind::PointCloud).is_ok());
        assert!(c.service("point_cloud", TopicKind::StereoFrame).is_err());
        assert!(c.process("planner").unwrap_err().message.contains("stereo"));
    }
}
