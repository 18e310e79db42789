//! `[process.settings]` of the arm entry in pipeline.toml, key by key (every key is optional;
//! the defaults are those below).
//!
//! ```toml
//! [process.settings]
//! robot = "robot.toml"          # robot model: joint limits, velocity and acceleration limits
//! backend = "sim"               # "sim" (simulated WAMs and hands) or "udp" (a controller)
//! rate_hz = 500.0               # control rate (the WAM's 500 Hz)
//! publish_divisor = 5           # JointState every 5th control period (100 Hz)
//! watchdog_ms = 20.0            # no fresh feedback / no live commander this long -> hold
//! start_tolerance_rad = 0.02    # a trajectory must start this close to the measured joints
//! join_tolerance_rad = 0.001    # two commands of one arm must join this closely
//! velocity_tolerance = 0.05     # velocities may exceed the limits by this fraction
//! acceleration_margin = 1.25    # set-point accelerations are clamped to margin x the limit
//! collision_margin_m = 0.0      # the arms' path must keep this signed distance
//! collision_step_s = 0.02       # the path is checked at least this often
//! sequence_timeout_ms = 200.0   # the commands of one sequence must follow each other this fast
//! max_waypoints = 20000         # waypoints kept per arm and sequence
//! commander = "planner"         # node whose liveness supervises a running sequence ("" : none)
//! liveness_poll_ms = 5.0        # how often the commander's liveness is checked
//!
//! [process.settings.realtime]
//! enabled = true                # try SCHED_FIFO, mlockall and pinning (logged when refused)
//! priority = 80                 # SCHED_FIFO priority of the control thread
//! cpu = 1                       # core the control thread is pinned to (-1: not pinned)
//!
//! [process.settings.sim]
//! hand_close_time_s = 0.6       # a BarrettHand closes fully in this time
//! hand_aperture_m = 0.13        # finger span of the open hand along its y axis
//! grasp_reach_m = 0.03          # the object must be this close to the grasp centre to be held
//! acceleration_headroom = 1.5   # simulated joints accelerate up to 1.5 x the model's limits
//! # an object on the table (absent: no object): box half extents and centre (m), yaw (rad)
//! object = { half_extents = [0.033, 0.033, 0.06], center = [0.75, -0.25, 0.61], yaw = 0.0 }
//!
//! [process.settings.udp]
//! controller = "127.0.0.1:15000" # the controller's address
//! bind = "0.0.0.0:0"              # local address
//! ```

use serde::Deserialize;
use std::path::{Path, PathBuf};

/// Which backend drives the arms.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum BackendKind {
    /// Simulated WAMs and hands (deterministic).
    #[default]
    Sim,
    /// A controller on the network (UDP set-points and feedback).
    Udp,
}

/// Real-time scheduling of the control thread.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RealtimeSettings {
    /// Try SCHED_FIFO, mlockall and pinning.
    pub enabled: bool,
    /// SCHED_FIFO priority (1..=99).
    pub priority: i32,
    /// Core to pin the control thread to; -1: not pinned.
    pub cpu: i32,
}

impl Default for RealtimeSettings {
    fn default() -> Self {
        RealtimeSettings {
            enabled: true,
            priority: 80,
            cpu: 1,
        }
    }
}

/// An object lying on the table for the simulation.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimObject {
    /// Half extents of its bounding box (m).
    pub half_extents: [f64; 3],
    /// Centre of the box in the torso frame (m).
    pub center: [f64; 3],
    /// Rotation about the torso z axis (rad).
    #[serde(default)]
    pub yaw: f64,
}

/// The simulated arms and hands.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimSettings {
    /// Seconds a hand takes to close fully.
    pub hand_close_time_s: f64,
    /// Finger span of an open hand across its closing axis (m).
    pub hand_aperture_m: f64,
    /// The object is held when the grasp centre is this close to its box (m).
    pub grasp_reach_m: f64,
    /// The simulated joints accelerate up to this multiple of the robot model's limits.
    pub acceleration_headroom: f64,
    /// The object on the table, if any.
    pub object: Option<SimObject>,
}

impl Default for SimSettings {
    fn default() -> Self {
        SimSettings {
            hand_close_time_s: 0.6,
            hand_aperture_m: 0.13,
            grasp_reach_m: 0.03,
            acceleration_headroom: 1.5,
            object: None,
        }
    }
}

/// The networked controller.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct UdpSettings {
    /// The controller's address, `host:port`.
    pub controller: String,
    /// Local address to bind.
    pub bind: String,
}

impl Default for UdpSettings {
    fn default() -> Self {
        UdpSettings {
            controller: "127.0.0.1:15000".into(),
            bind: "0.0.0.0:0".into(),
        }
    }
}

/// `[process.settings]` of the arm process.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ArmSettings {
    /// The robot model file, relative to the pipeline config's folder (default: the built-in
    /// model, equal to `config/robot.toml`).
    pub robot: Option<PathBuf>,
    /// The backend.
    pub backend: BackendKind,
    /// Control rate (Hz).
    pub rate_hz: f64,
    /// JointState is published every `publish_divisor` control periods.
    pub publish_divisor: u32,
    /// Watchdog time (ms): feedback or the commander's stream not fresh this long → hold.
    pub watchdog_ms: f64,
    /// A trajectory must start this close to the measured joints (rad).
    pub start_tolerance_rad: f64,
    /// Successive commands of one arm must join this closely (rad).
    pub join_tolerance_rad: f64,
    /// Fraction by which a velocity may exceed its limit.
    pub velocity_tolerance: f64,
    /// Set-point accelerations are clamped to this multiple of the joint's limit.
    pub acceleration_margin: f64,
    /// Signed distance (m) the arms must keep from each other, the torso, the table and
    /// themselves along a sequence.
    pub collision_margin_m: f64,
    /// The path is checked at the waypoints and at least every this many seconds.
    pub collision_step_s: f64,
    /// Time (ms) the next command of an incomplete sequence may take to arrive.
    pub sequence_timeout_ms: f64,
    /// Largest number of waypoints per arm in one sequence.
    pub max_waypoints: usize,
    /// Name of the node whose liveness supervises a running sequence ("": not supervised).
    pub commander: String,
    /// How often (ms) the commander's liveness is checked while a sequence runs.
    pub liveness_poll_ms: f64,
    /// Real-time scheduling.
    pub realtime: RealtimeSettings,
    /// The simulated arms.
    pub sim: SimSettings,
    /// The networked controller.
    pub udp: UdpSettings,
}

impl Default for ArmSettings {
    fn default() -> Self {
        ArmSettings {
            robot: None,
            backend: BackendKind::Sim,
            rate_hz: 500.0,
            publish_divisor: 5,
            watchdog_ms: 20.0,
            start_tolerance_rad: 0.02,
            join_tolerance_rad: 1e-3,
            velocity_tolerance: 0.05,
            acceleration_margin: 1.25,
            collision_margin_m: 0.0,
            collision_step_s: 0.02,
            sequence_timeout_ms: 200.0,
            max_waypoints: 20_000,
            commander: "planner".into(),
            liveness_poll_ms: 5.0,
            realtime: RealtimeSettings::default(),
            sim: SimSettings::default(),
            udp: UdpSettings::default(),
        }
    }
}

/// A setting out of its range; names the key.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("setting `{key}` = {value} is invalid: expected {expected}")]
pub struct SettingsError {
    /// The key, e.g. `watchdog_ms` or `sim.object.half_extents`.
    pub key: &'static str,
    /// The value found.
    pub value: String,
    /// What it should be.
    pub expected: &'static str,
}

fn positive(key: &'static str, v: f64) -> Result<(), SettingsError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(SettingsError {
            key,
            value: v.to_string(),
            expected: "a finite number > 0",
        })
    }
}

fn non_negative(key: &'static str, v: f64) -> Result<(), SettingsError> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(SettingsError {
            key,
            value: v.to_string(),
            expected: "a finite number >= 0",
        })
    }
}

impl ArmSettings {
    /// Checks every value; the error names the key.
    pub fn validate(&self) -> Result<(), SettingsError> {
        positive("rate_hz", self.rate_hz)?;
        if self.rate_hz > 10_000.0 {
            return Err(SettingsError {
                key: "rate_hz",
                value: self.rate_hz.to_string(),
                expected: "at most 10000 Hz",
            });
        }
        if self.publish_divisor == 0 {
            return Err(SettingsError {
                key: "publish_divisor",
                value: "0".into(),
                expected: "an integer >= 1",
            });
        }
        positive("watchdog_ms", self.watchdog_ms)?;
        non_negative("start_tolerance_rad", self.start_tolerance_rad)?;
        non_negative("join_tolerance_rad", self.join_tolerance_rad)?;
        non_negative("velocity_tolerance", self.velocity_tolerance)?;
        positive("acceleration_margin", self.acceleration_margin)?;
        if !self.collision_margin_m.is_finite() {
            return Err(SettingsError {
                key: "collision_margin_m",
                value: self.collision_margin_m.to_string(),
                expected: "a finite distance (m)",
            });
        }
        positive("collision_step_s", self.collision_step_s)?;
        positive("sequence_timeout_ms", self.sequence_timeout_ms)?;
        if self.max_waypoints < 2 {
            return Err(SettingsError {
                key: "max_waypoints",
                value: self.max_waypoints.to_string(),
                expected: "an integer >= 2",
            });
        }
        positive("liveness_poll_ms", self.liveness_poll_ms)?;
        if self.liveness_poll_ms >= self.watchdog_ms {
            return Err(SettingsError {
                key: "liveness_poll_ms",
                value: self.liveness_poll_ms.to_string(),
                expected: "less than watchdog_ms",
            });
        }
        if !(1..=99).contains(&self.realtime.priority) {
            return Err(SettingsError {
                key: "realtime.priority",
                value: self.realtime.priority.to_string(),
                expected: "a SCHED_FIFO priority 1..=99",
            });
        }
        if self.realtime.cpu < -1 {
            return Err(SettingsError {
                key: "realtime.cpu",
                value: self.realtime.cpu.to_string(),
                expected: "a core index, or -1 for none",
            });
        }
        positive("sim.hand_close_time_s", self.sim.hand_close_time_s)?;
        positive("sim.hand_aperture_m", self.sim.hand_aperture_m)?;
        non_negative("sim.grasp_reach_m", self.sim.grasp_reach_m)?;
        positive("sim.acceleration_headroom", self.sim.acceleration_headroom)?;
        if let Some(o) = &self.sim.object {
            for v in o.half_extents {
                positive("sim.object.half_extents", v)?;
            }
            for v in o.center {
                if !v.is_finite() {
                    return Err(SettingsError {
                        key: "sim.object.center",
                        value: v.to_string(),
                        expected: "finite coordinates (m)",
                    });
                }
            }
            if !o.yaw.is_finite() {
                return Err(SettingsError {
                    key: "sim.object.yaw",
                    value: o.yaw.to_string(),
                    expected: "a finite angle (rad)",
                });
            }
        }
        if self.backend == BackendKind::Udp {
            for (key, v) in [
                ("udp.controller", &self.udp.controller),
                ("udp.bind", &self.udp.bind),
            ] {
                if v.parse::<std::net::SocketAddr>().is_err() {
                    return Err(SettingsError {
                        key,
                        value: v.clone(),
                        expected: "an address host:port, e.g. 127.0.0.1:15000",
                    });
                }
            }
        }
        Ok(())
    }

    /// The control period (ns).
    pub fn period_ns(&self) -> u64 {
        (1e9 / self.rate_hz).round() as u64
    }

    /// The watchdog time (ns).
    pub fn watchdog_ns(&self) -> u64 {
        (self.watchdog_ms * 1e6).round() as u64
    }

    /// The robot file, relative to `pipeline_file`'s folder (None: the built-in model).
    pub fn robot_file(&self, pipeline_file: &Path) -> Option<PathBuf> {
        let base = pipeline_file.parent().unwrap_or(Path::new("."));
        self.robot.as_ref().map(|r| base.join(r))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_defaults_are_valid_and_errors_name_the_key() {
        ArmSettings::default().validate().unwrap();
        let bad = ArmSettings {
            watchdog_ms: 0.0,
            ..Default::default()
        };
        assert_eq!(bad.validate().unwrap_err().key, "watchdog_ms");
        let bad = ArmSettings {
            publish_divisor: 0,
            ..Default::default()
        };
        assert_eq!(bad.validate().unwrap_err().key, "publish_divisor");
        let mut bad = ArmSettings::default();
        bad.sim.object = Some(SimObject {
            half_extents: [0.1, f64::NAN, 0.1],
            center: [0.0; 3],
            yaw: 0.0,
        });
        assert_eq!(bad.validate().unwrap_err().key, "sim.object.half_extents");
        let bad = ArmSettings {
            backend: BackendKind::Udp,
            udp: UdpSettings {
                controller: "nowhere".into(),
                ..Default::default()
            },
            ..Default::default()
        };
        assert_eq!(bad.validate().unwrap_err().key, "udp.controller");
    }

    #[test]
    fn the_shipped_pipeline_config_runs_the_arm_with_valid_settings() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/pipeline.toml");
        let cfg = runtime::PipelineConfig::load(&path).unwrap();
        let p = cfg.process("arm").unwrap();
        assert_eq!(p.command, "regrasp-arm");
        let s = ArmSettings::deserialize(toml::Value::Table(p.settings.clone())).unwrap();
        s.validate().unwrap();
        assert_eq!(s.backend, BackendKind::Sim);
        let robot = s.robot_file(&path).unwrap();
        robot::RobotModel::from_toml_file(&robot).unwrap();
    }

    #[test]
    fn settings_parse_from_toml_and_unknown_keys_are_refused() {
        let s: ArmSettings = toml::from_str(
            "backend = \"sim\"\nwatchdog_ms = 30.0\n[realtime]\nenabled = false\n\
             [sim]\nobject = { half_extents = [0.03, 0.03, 0.06], center = [0.7, -0.2, 0.61] }\n",
        )
        .unwrap();
        assert_eq!(s.watchdog_ms, 30.0);
        assert!(!s.realtime.enabled);
        assert!(s.sim.object.is_some());
        let e = toml::from_str::<ArmSettings>("watchdog = 3").unwrap_err();
        assert!(e.to_string().contains("watchdog"), "{e}");
    }
}
