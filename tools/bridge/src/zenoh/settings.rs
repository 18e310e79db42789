//! The bridge's `[process.settings]` in `pipeline.toml`: which services cross, in which
//! direction, and the Zenoh session. Every error names the key.

use runtime::config::{ConfigError, PipelineConfig, QueuePolicy};
use serde::Deserialize;
use shared_types::TopicKind;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The Zenoh role of the bridge's session.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Mode {
    /// Talks to other peers directly (two hosts, no router): the default.
    #[default]
    Peer,
    /// Talks through a router only.
    Client,
    /// Is a router itself.
    Router,
}

impl Mode {
    fn name(self) -> &'static str {
        match self {
            Mode::Peer => "peer",
            Mode::Client => "client",
            Mode::Router => "router",
        }
    }
}

/// `[process.settings]` of a `regrasp-zenoh` process.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Settings {
    /// Key expressions are `<key_prefix>/<service>`; both hosts must use the same one. Default:
    /// the file's `pipeline.prefix` (not `--prefix`, which only separates pipelines of one host).
    pub key_prefix: Option<String>,
    /// Services read from local shared memory and published on Zenoh.
    #[serde(default)]
    pub export: Vec<String>,
    /// Services received from Zenoh and published to local shared memory.
    #[serde(default)]
    pub import: Vec<String>,
    /// `peer` (default), `client` or `router`.
    pub mode: Option<Mode>,
    /// Endpoints to listen on, e.g. `tcp/0.0.0.0:7447`.
    #[serde(default)]
    pub listen: Vec<String>,
    /// Endpoints to connect to (retried until they answer), e.g. `tcp/192.168.1.20:7447`.
    #[serde(default)]
    pub connect: Vec<String>,
    /// A Zenoh configuration file (JSON5 or YAML), relative to the pipeline file; `mode`,
    /// `listen`, `connect` and `multicast_scouting` given here override its values.
    pub config_file: Option<PathBuf>,
    /// Zenoh's UDP multicast scouting (finds peers on the LAN without endpoints). Off unless
    /// set, so a bridge only talks to the hosts it names.
    pub multicast_scouting: Option<bool>,
}

/// One service crossing the link.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Route {
    /// The service (config name).
    pub service: String,
    /// Its message type.
    pub kind: TopicKind,
    /// Its queue policy, which the link keeps.
    pub queue: QueuePolicy,
    /// Its subscriber depth (the receive queue of a `fifo` import).
    pub depth: usize,
    /// `<key_prefix>/<service>`.
    pub key: String,
}

/// The validated settings.
#[derive(Debug, Clone)]
pub struct Plan {
    /// The key prefix both hosts share.
    pub key_prefix: String,
    /// Local -> Zenoh.
    pub export: Vec<Route>,
    /// Zenoh -> local.
    pub import: Vec<Route>,
    /// The Zenoh session configuration, as JSON5 pairs applied over the config file.
    pub session: SessionConfig,
}

/// How to build the Zenoh session.
#[derive(Debug, Clone, Default)]
pub struct SessionConfig {
    /// The Zenoh config file (resolved against the pipeline file's folder).
    pub file: Option<PathBuf>,
    /// `(key, JSON5 value)` pairs inserted over the file's config.
    pub overrides: Vec<(String, String)>,
}

impl Settings {
    /// Checks the settings of process `process` against the pipeline `cfg`.
    pub fn plan(&self, cfg: &PipelineConfig, process: &str) -> Result<Plan, ConfigError> {
        let at = |key: &str| format!("process `{process}`.settings.{key}");
        let err = |key: String, message: String| ConfigError {
            file: cfg.file.clone(),
            key,
            message,
        };
        let key_prefix = self
            .key_prefix
            .clone()
            .unwrap_or_else(|| cfg.pipeline.prefix.clone());
        shared_types::names::validate_name(&key_prefix).map_err(|m| err(at("key_prefix"), m))?;
        if self.export.is_empty() && self.import.is_empty() {
            return Err(err(
                at("export"),
                "nothing to bridge: list services under `export` (local -> Zenoh) and/or `import` (Zenoh -> local)".into(),
            ));
        }
        let mut seen: BTreeMap<&str, String> = BTreeMap::new();
        let mut routes = |list: &[String], name: &str| -> Result<Vec<Route>, ConfigError> {
            let mut out = Vec::with_capacity(list.len());
            for (i, service) in list.iter().enumerate() {
                let key = at(&format!("{name}[{i}]"));
                let svc = cfg.services.get(service).ok_or_else(|| {
                    let known: Vec<_> = cfg.services.keys().cloned().collect();
                    err(
                        key.clone(),
                        format!(
                            "no service `{service}` under [services] (known: {})",
                            known.join(", ")
                        ),
                    )
                })?;
                if let Some(first) = seen.get(service.as_str()) {
                    return Err(err(
                        key,
                        format!(
                            "service `{service}` is already bridged at {first}; a service crosses once, in one direction"
                        ),
                    ));
                }
                seen.insert(cfg.services.get_key_value(service).expect("found").0, key);
                out.push(Route {
                    service: service.clone(),
                    kind: svc.kind,
                    queue: svc.queue,
                    depth: svc.depth,
                    key: format!("{key_prefix}/{service}"),
                });
            }
            Ok(out)
        };
        let export = routes(&self.export, "export")?;
        let import = routes(&self.import, "import")?;

        let base = cfg.file.parent().unwrap_or(Path::new("."));
        let file = self.config_file.as_ref().map(|f| base.join(f));
        if let Some(f) = &file
            && !f.is_file()
        {
            return Err(err(
                at("config_file"),
                format!("no Zenoh config file at {}", f.display()),
            ));
        }
        let mut overrides = Vec::new();
        if let Some(m) = self.mode {
            overrides.push(("mode".into(), format!("{:?}", m.name())));
        } else if file.is_none() {
            overrides.push(("mode".into(), "\"peer\"".into()));
        }
        for (name, list) in [("listen", &self.listen), ("connect", &self.connect)] {
            for (i, e) in list.iter().enumerate() {
                check_endpoint(e).map_err(|m| err(at(&format!("{name}[{i}]")), m))?;
            }
            if !list.is_empty() {
                let json: Vec<String> = list.iter().map(|e| format!("{e:?}")).collect();
                overrides.push((
                    format!("{name}/endpoints"),
                    format!("[{}]", json.join(", ")),
                ));
            }
        }
        if file.is_none() {
            // Start at once: the peer may not be up yet, Zenoh keeps dialling in the background
            // (otherwise open() waits for it and warns).
            for k in ["connect_scouted", "declares"] {
                overrides.push((format!("open/return_conditions/{k}"), "false".into()));
            }
        }
        match (self.multicast_scouting, &file) {
            (Some(on), _) => overrides.push(("scouting/multicast/enabled".into(), on.to_string())),
            (None, None) => overrides.push(("scouting/multicast/enabled".into(), "false".into())),
            (None, Some(_)) => {}
        }
        if file.is_none() && self.listen.is_empty() && self.connect.is_empty() {
            return Err(err(
                at("listen"),
                "no Zenoh endpoints: give `listen` and/or `connect` (e.g. listen = [\"tcp/0.0.0.0:7447\"] on one host, connect = [\"tcp/<its address>:7447\"] on the other), or a `config_file`".into(),
            ));
        }
        Ok(Plan {
            key_prefix,
            export,
            import,
            session: SessionConfig { file, overrides },
        })
    }
}

/// A Zenoh endpoint is `<protocol>/<address>`; this build speaks TCP only.
fn check_endpoint(e: &str) -> Result<(), String> {
    let Some((proto, addr)) = e.split_once('/') else {
        return Err(format!(
            "endpoint `{e}` is not `<protocol>/<address>`, e.g. `tcp/127.0.0.1:7447`"
        ));
    };
    if proto != "tcp" {
        return Err(format!(
            "endpoint `{e}`: this build's Zenoh speaks `tcp` only, not `{proto}`"
        ));
    }
    let host_port = addr.split(['?', '#']).next().unwrap_or(addr);
    match host_port.rsplit_once(':') {
        Some((host, port)) if !host.is_empty() && port.parse::<u16>().is_ok() => Ok(()),
        _ => Err(format!(
            "endpoint `{e}`: expected `tcp/<host>:<port>`, e.g. `tcp/127.0.0.1:7447`"
        )),
    }
}

impl SessionConfig {
    /// The Zenoh configuration: the file (if any) with the overrides inserted.
    pub fn build(&self, cfg_file: &Path, process: &str) -> Result<::zenoh::Config, ConfigError> {
        let err = |key: String, message: String| ConfigError {
            file: cfg_file.to_path_buf(),
            key,
            message,
        };
        let mut z = match &self.file {
            Some(f) => ::zenoh::Config::from_file(f).map_err(|e| {
                err(
                    format!("process `{process}`.settings.config_file"),
                    format!("{}: {e}", f.display()),
                )
            })?,
            None => ::zenoh::Config::default(),
        };
        for (k, v) in &self.overrides {
            z.insert_json5(k, v).map_err(|e| {
                err(
                    format!("process `{process}`.settings"),
                    format!("Zenoh refused `{k}` = {v}: {e}"),
                )
            })?;
        }
        Ok(z)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const PIPE: &str = r#"
[pipeline]
prefix = "lab"
[services.point_cloud]
type = "PointCloud"
[services.stereo_frame]
type = "StereoFrame"
[services.arm_command]
type = "ArmCommand"
queue = "fifo"
depth = 16
[[process]]
name = "zenoh"
command = "regrasp-zenoh"
"#;

    fn cfg() -> PipelineConfig {
        PipelineConfig::parse(PIPE, Path::new("/tmp/pipeline.toml")).unwrap()
    }

    fn settings(toml_text: &str) -> Settings {
        toml::from_str(toml_text).unwrap()
    }

    #[test]
    fn routes_keys_and_session() {
        let s = settings(
            r#"
export = ["point_cloud", "stereo_frame"]
import = ["arm_command"]
listen = ["tcp/127.0.0.1:7447"]
"#,
        );
        let p = s.plan(&cfg(), "zenoh").unwrap();
        assert_eq!(p.key_prefix, "lab");
        assert_eq!(p.export[0].key, "lab/point_cloud");
        assert_eq!(p.export[1].kind, TopicKind::StereoFrame);
        assert_eq!(p.import[0].queue, QueuePolicy::Fifo);
        assert_eq!(p.import[0].depth, 16);
        let o = &p.session.overrides;
        assert!(o.contains(&("mode".into(), "\"peer\"".into())), "{o:?}");
        assert!(o.contains(&("listen/endpoints".into(), "[\"tcp/127.0.0.1:7447\"]".into())));
        assert!(o.contains(&("scouting/multicast/enabled".into(), "false".into())));
        let z = p.session.build(Path::new("p.toml"), "zenoh").unwrap();
        drop(z);
    }

    #[test]
    fn unknown_and_twice_bridged_services_name_the_key() {
        let e =
            settings("export = [\"point_cloud\", \"pointcloud\"]\nlisten = [\"tcp/127.0.0.1:1\"]")
                .plan(&cfg(), "zenoh")
                .unwrap_err();
        assert_eq!(e.key, "process `zenoh`.settings.export[1]");
        assert!(
            e.message.contains("pointcloud") && e.message.contains("arm_command"),
            "{e}"
        );
        let e = settings(
            "export = [\"point_cloud\"]\nimport = [\"point_cloud\"]\nlisten = [\"tcp/127.0.0.1:1\"]",
        )
        .plan(&cfg(), "zenoh")
        .unwrap_err();
        assert_eq!(e.key, "process `zenoh`.settings.import[0]");
        assert!(e.message.contains("export[0]"), "{e}");
    }

    #[test]
    fn missing_routes_endpoints_and_bad_values_are_named() {
        let e = settings("listen = [\"tcp/127.0.0.1:1\"]")
            .plan(&cfg(), "zenoh")
            .unwrap_err();
        assert_eq!(e.key, "process `zenoh`.settings.export");
        let e = settings("export = [\"point_cloud\"]")
            .plan(&cfg(), "zenoh")
            .unwrap_err();
        assert_eq!(e.key, "process `zenoh`.settings.listen");
        let e = settings("export = [\"point_cloud\"]\nconnect = [\"udp/1.2.3.4:5\"]")
            .plan(&cfg(), "zenoh")
            .unwrap_err();
        assert_eq!(e.key, "process `zenoh`.settings.connect[0]");
        assert!(e.message.contains("tcp"), "{e}");
        let e = settings("export = [\"point_cloud\"]\nconnect = [\"tcp/1.2.3.4\"]")
            .plan(&cfg(), "zenoh")
            .unwrap_err();
        assert!(e.message.contains("<host>:<port>"), "{e}");
        let e =
            settings("export = [\"point_cloud\"]\nkey_prefix = \"a b\"\nlisten = [\"tcp/h:1\"]")
                .plan(&cfg(), "zenoh")
                .unwrap_err();
        assert_eq!(e.key, "process `zenoh`.settings.key_prefix");
        let e = settings("export = [\"point_cloud\"]\nconfig_file = \"nope.json5\"")
            .plan(&cfg(), "zenoh")
            .unwrap_err();
        assert_eq!(e.key, "process `zenoh`.settings.config_file");
        assert!(e.message.contains("nope.json5"));
        assert!(toml::from_str::<Settings>("mode = \"satellite\"").is_err());
        assert!(toml::from_str::<Settings>("exports = []").is_err());
    }

    #[test]
    fn the_shipped_pipeline_file_has_a_valid_bridge_entry() {
        let file = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/pipeline.toml");
        let cfg = PipelineConfig::load(&file).unwrap();
        let p = cfg.process("zenoh").unwrap();
        assert!(!p.enabled, "off unless a second host is set up");
        let s: Settings = toml::Value::Table(p.settings.clone()).try_into().unwrap();
        let plan = s.plan(&cfg, "zenoh").unwrap();
        assert_eq!(plan.export[0].key, "regrasp/stereo_frame");
        assert_eq!(plan.import[1].queue, QueuePolicy::Fifo);
    }
}
