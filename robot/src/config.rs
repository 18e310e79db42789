//! `config/robot.toml`: the description of the robot, with the defaults in code
//! ([`RobotConfig::default_herb`]) equal to the shipped file.
//!
//! Every table is optional; a missing top-level table takes the HERB-like default. Arm tables,
//! when given, must be complete (a partial arm would silently mix two robots).

use std::f64::consts::FRAC_PI_2;
use std::path::Path;

use serde::{Deserialize, Deserializer, Serialize};

use crate::arm::{DOF, JointVector};
use crate::error::{ConfigError, ModelError};

/// A pose as URDF writes it: translation (m) and fixed-axis roll-pitch-yaw (rad),
/// `R = Rz(yaw) Ry(pitch) Rx(roll)`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PoseConfig {
    /// Translation (m).
    pub xyz: [f64; 3],
    /// Roll, pitch, yaw (rad).
    pub rpy: [f64; 3],
}

/// One arm: DH table, limits, mount, tool and home.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ArmConfig {
    /// DH link lengths a (m), joint 1 first.
    #[serde(deserialize_with = "joint_vector")]
    pub dh_a: JointVector,
    /// DH link twists α (rad).
    #[serde(deserialize_with = "joint_vector")]
    pub dh_alpha: JointVector,
    /// DH link offsets d (m).
    #[serde(deserialize_with = "joint_vector")]
    pub dh_d: JointVector,
    /// Constant joint offsets θ (rad), θ_dh = q + θ. Default 0.
    #[serde(default, deserialize_with = "joint_vector")]
    pub dh_theta_offset: JointVector,
    /// Lower joint limits (rad).
    #[serde(deserialize_with = "joint_vector")]
    pub lower: JointVector,
    /// Upper joint limits (rad).
    #[serde(deserialize_with = "joint_vector")]
    pub upper: JointVector,
    /// Joint velocity limits (rad/s).
    #[serde(deserialize_with = "joint_vector")]
    pub max_velocity: JointVector,
    /// Joint acceleration limits (rad/s²).
    #[serde(deserialize_with = "joint_vector")]
    pub max_acceleration: JointVector,
    /// Home configuration (rad).
    #[serde(deserialize_with = "joint_vector")]
    pub home: JointVector,
    /// Pose of the arm base (DH frame 0, at the shoulder) in the torso frame.
    pub mount: PoseConfig,
    /// Pose of the hand frame (grasp centre, palm frame, z = approach) in the flange frame.
    pub tool: PoseConfig,
}

/// A capsule (a sphere when `a == b`) attached to a frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CapsuleConfig {
    /// Name used in collision reports.
    pub name: String,
    /// Frame the points are given in: `link0` … `link7` (DH frames), `hand`; `torso` for torso
    /// shapes.
    pub frame: String,
    /// First end point of the segment (m).
    pub a: [f64; 3],
    /// Second end point of the segment (m).
    pub b: [f64; 3],
    /// Radius (m).
    pub radius: f64,
}

/// The static torso.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TorsoConfig {
    /// Collision envelope, in the torso frame (`frame = "torso"`).
    pub capsules: Vec<CapsuleConfig>,
}

/// The table in front of the robot, an oriented box.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TableConfig {
    /// Whether there is a table at all.
    pub enabled: bool,
    /// Centre of the box in the torso frame (m).
    pub center: [f64; 3],
    /// Half extents along the box axes (m).
    pub half_extents: [f64; 3],
    /// Rotation of the box about the torso z axis (rad).
    pub yaw: f64,
}

/// Collision envelopes of one arm (used for both arms).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ArmCollisionConfig {
    /// Capsules of links and hand, in DH frames (`link0` … `link7`) or `hand`.
    pub capsules: Vec<CapsuleConfig>,
    /// Pairs of capsules of the same arm (by name) that are never checked against each other
    /// (beyond the automatic exclusion of shapes on frames less than 3 apart).
    #[serde(default)]
    pub allowed_self_contacts: Vec<[String; 2]>,
}

/// The whole robot description.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RobotConfig {
    /// Right arm (torso −y side).
    pub right: ArmConfig,
    /// Left arm (torso +y side).
    pub left: ArmConfig,
    /// Arm collision envelopes (both arms).
    pub arm_collision: ArmCollisionConfig,
    /// Torso geometry.
    pub torso: TorsoConfig,
    /// Table geometry.
    pub table: TableConfig,
}

impl Default for RobotConfig {
    fn default() -> Self {
        Self::default_herb()
    }
}

fn capsule(name: &str, frame: &str, a: [f64; 3], b: [f64; 3], radius: f64) -> CapsuleConfig {
    CapsuleConfig {
        name: name.to_string(),
        frame: frame.to_string(),
        a,
        b,
        radius,
    }
}

/// Barrett WAM standard DH table (WAM manual D1001, table 5).
pub const WAM_DH_A: JointVector = [0.0, 0.0, 0.045, -0.045, 0.0, 0.0, 0.0];
/// DH twists α (rad).
pub const WAM_DH_ALPHA: JointVector = [
    -FRAC_PI_2, FRAC_PI_2, -FRAC_PI_2, FRAC_PI_2, -FRAC_PI_2, FRAC_PI_2, 0.0,
];
/// DH offsets d (m).
pub const WAM_DH_D: JointVector = [0.0, 0.0, 0.55, 0.0, 0.3, 0.0, 0.06];
/// WAM joint limits, lower (manual table 6).
pub const WAM_LOWER: JointVector = [-2.6, -2.0, -2.8, -0.9, -4.76, -1.6, -3.0];
/// WAM joint limits, upper (manual table 6).
pub const WAM_UPPER: JointVector = [2.6, 2.0, 2.8, 3.1, 1.24, 1.6, 3.0];
/// HERB's joint velocity limits (herb_description wam.urdf.xacro).
pub const HERB_MAX_VELOCITY: JointVector = [0.75, 0.75, 2.0, 2.0, 2.5, 2.5, 2.5];
/// libbarrett `systems::Wam::moveTo` default acceleration (rad/s²), on every joint.
pub const LIBBARRETT_MAX_ACCELERATION: JointVector = [0.5; DOF];
/// Default home of the right arm: elbow bent, hand 0.45 m in front of the shoulder at about
/// shoulder height, palm facing forward-inward; collision-free with ≥ 5 cm clearance
/// (chosen by a grid search over the envelopes of this file, not taken from HERB).
pub const DEFAULT_HOME_RIGHT: JointVector = [0.4, -1.2, -0.2, 2.4, 0.0, 0.0, 0.0];
/// Default home of the left arm: the mirror image of the right arm's
/// (`q → (−q1, q2, −q3, q4, −q5, q6, −q7)`, see `RobotModel::mirror_configuration`).
pub const DEFAULT_HOME_LEFT: JointVector = [-0.4, -1.2, 0.2, 2.4, 0.0, 0.0, 0.0];

/// HERB's shoulders (DH frame 0 of each arm, j1's origin) in its URDF root `base_footprint`,
/// our torso frame (m): x and z, shared by both arms (herb_description `root_to_frame` and
/// `/<side>/wam_mount` with the xacro's 1.57075 read as π/2, and the wam_base → j1 offset
/// 0.22 0.14 0.346; checked against the URDF's full chain in `robot/tests/urdf_fk.rs`).
pub const HERB_SHOULDER_X: f64 = 0.351376;
/// See [`HERB_SHOULDER_X`].
pub const HERB_SHOULDER_Z: f64 = 0.912579;
/// y of the right shoulder (m).
pub const HERB_SHOULDER_Y_RIGHT: f64 = -0.190805;
/// y of the left shoulder (m).
pub const HERB_SHOULDER_Y_LEFT: f64 = 0.215924;

impl RobotConfig {
    /// The HERB-like robot of the paper: two WAMs with BH8-282 hands on a static torso.
    /// Equal to the shipped `config/robot.toml` (a test checks it).
    pub fn default_herb() -> Self {
        let arm = |y: f64, home: JointVector| ArmConfig {
            dh_a: WAM_DH_A,
            dh_alpha: WAM_DH_ALPHA,
            dh_d: WAM_DH_D,
            dh_theta_offset: [0.0; DOF],
            lower: WAM_LOWER,
            upper: WAM_UPPER,
            max_velocity: HERB_MAX_VELOCITY,
            max_acceleration: LIBBARRETT_MAX_ACCELERATION,
            home,
            mount: PoseConfig {
                xyz: [HERB_SHOULDER_X, y, HERB_SHOULDER_Z],
                rpy: [0.0, FRAC_PI_2, 0.0],
            },
            tool: PoseConfig {
                xyz: [0.0, 0.0, 0.132],
                rpy: [0.0, 0.0, FRAC_PI_2],
            },
        };
        RobotConfig {
            right: arm(HERB_SHOULDER_Y_RIGHT, DEFAULT_HOME_RIGHT),
            left: arm(HERB_SHOULDER_Y_LEFT, DEFAULT_HOME_LEFT),
            arm_collision: ArmCollisionConfig {
                capsules: vec![
                    capsule("base", "link0", [0.0, 0.0, -0.30], [0.0, 0.0, -0.14], 0.10),
                    capsule(
                        "shoulder",
                        "link1",
                        [0.0, 0.0, -0.12],
                        [0.0, 0.0, 0.0],
                        0.10,
                    ),
                    capsule(
                        "upper_arm",
                        "link2",
                        [0.0, 0.0, 0.10],
                        [0.0, 0.0, 0.50],
                        0.06,
                    ),
                    capsule("elbow", "link3", [-0.045, 0.0, 0.0], [0.0, 0.0, 0.0], 0.065),
                    capsule("forearm", "link4", [0.0, 0.0, 0.0], [0.0, 0.0, 0.22], 0.05),
                    capsule("wrist", "link5", [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], 0.06),
                    capsule("flange", "link6", [0.0, 0.0, 0.0], [0.0, 0.0, 0.06], 0.045),
                    capsule("palm", "hand", [0.0, 0.0, -0.115], [0.0, 0.0, -0.075], 0.05),
                    capsule(
                        "fingers",
                        "hand",
                        [0.0, -0.025, 0.01],
                        [0.0, 0.025, 0.01],
                        0.04,
                    ),
                ],
                allowed_self_contacts: Vec::new(),
            },
            torso: TorsoConfig {
                capsules: vec![
                    capsule(
                        "column",
                        "torso",
                        [-0.10, 0.0, 0.30],
                        [-0.10, 0.0, 1.15],
                        0.17,
                    ),
                    capsule(
                        "base",
                        "torso",
                        [-0.10, 0.0, 0.25],
                        [-0.10, 0.0, 0.25],
                        0.35,
                    ),
                ],
            },
            table: TableConfig {
                enabled: true,
                center: [1.0, 0.0, 0.275],
                half_extents: [0.40, 0.75, 0.275],
                yaw: 0.0,
            },
        }
    }

    /// Parse TOML text; `origin` names the source in errors.
    pub fn from_toml_str(text: &str, origin: &Path) -> Result<Self, ConfigError> {
        let cfg: RobotConfig = toml::from_str(text).map_err(|e| ConfigError::Parse {
            path: origin.to_path_buf(),
            message: e.to_string(),
        })?;
        cfg.validate().map_err(|source| ConfigError::Invalid {
            path: origin.to_path_buf(),
            source,
        })?;
        Ok(cfg)
    }

    /// Read and validate a file.
    pub fn from_toml_file(path: impl AsRef<Path>) -> Result<Self, ConfigError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_toml_str(&text, path)
    }

    /// Check every value; the error names the key.
    pub fn validate(&self) -> Result<(), ModelError> {
        validate_arm("right", &self.right)?;
        validate_arm("left", &self.left)?;
        const FRAMES: [&str; 9] = [
            "link0", "link1", "link2", "link3", "link4", "link5", "link6", "link7", "hand",
        ];
        let names: Vec<&str> = self
            .arm_collision
            .capsules
            .iter()
            .map(|c| c.name.as_str())
            .collect();
        for (i, c) in self.arm_collision.capsules.iter().enumerate() {
            let key = format!("arm_collision.capsules[{i}]");
            validate_capsule(&key, c)?;
            if !FRAMES.contains(&c.frame.as_str()) {
                return Err(ModelError::new(
                    format!("{key}.frame"),
                    format!("expected one of {}, got `{}`", FRAMES.join(", "), c.frame),
                ));
            }
            if names.iter().filter(|n| **n == c.name).count() > 1 {
                return Err(ModelError::new(
                    format!("{key}.name"),
                    format!("duplicate capsule name `{}`", c.name),
                ));
            }
        }
        for (i, pair) in self.arm_collision.allowed_self_contacts.iter().enumerate() {
            for (j, n) in pair.iter().enumerate() {
                if !names.contains(&n.as_str()) {
                    return Err(ModelError::new(
                        format!("arm_collision.allowed_self_contacts[{i}][{j}]"),
                        format!("expected the name of an arm capsule, got `{n}`"),
                    ));
                }
            }
        }
        for (i, c) in self.torso.capsules.iter().enumerate() {
            let key = format!("torso.capsules[{i}]");
            validate_capsule(&key, c)?;
            if c.frame != "torso" {
                return Err(ModelError::new(
                    format!("{key}.frame"),
                    format!("expected `torso`, got `{}`", c.frame),
                ));
            }
        }
        finite3("table.center", &self.table.center)?;
        for (i, h) in self.table.half_extents.iter().enumerate() {
            if !(h.is_finite() && *h > 0.0) {
                return Err(ModelError::new(
                    format!("table.half_extents[{i}]"),
                    format!("expected a positive finite half extent (m), got {h}"),
                ));
            }
        }
        if !self.table.yaw.is_finite() {
            return Err(ModelError::new(
                "table.yaw",
                "expected a finite angle (rad)",
            ));
        }
        Ok(())
    }
}

/// Exactly 7 numbers (a fixed-size array would silently accept longer arrays).
fn joint_vector<'de, D: Deserializer<'de>>(d: D) -> Result<JointVector, D::Error> {
    let v: Vec<f64> = Vec::deserialize(d)?;
    let n = v.len();
    v.try_into()
        .map_err(|_| serde::de::Error::invalid_length(n, &"7 joint values (J1 … J7)"))
}

fn finite3(key: &str, v: &[f64; 3]) -> Result<(), ModelError> {
    for (i, x) in v.iter().enumerate() {
        if !x.is_finite() {
            return Err(ModelError::new(
                format!("{key}[{i}]"),
                format!("expected a finite number, got {x}"),
            ));
        }
    }
    Ok(())
}

fn validate_capsule(key: &str, c: &CapsuleConfig) -> Result<(), ModelError> {
    finite3(&format!("{key}.a"), &c.a)?;
    finite3(&format!("{key}.b"), &c.b)?;
    if !(c.radius.is_finite() && c.radius > 0.0) {
        return Err(ModelError::new(
            format!("{key}.radius"),
            format!("expected a positive finite radius (m), got {}", c.radius),
        ));
    }
    if c.name.is_empty() {
        return Err(ModelError::new(
            format!("{key}.name"),
            "expected a non-empty name",
        ));
    }
    Ok(())
}

fn validate_arm(side: &str, a: &ArmConfig) -> Result<(), ModelError> {
    let vectors: [(&str, &JointVector); 9] = [
        ("dh_a", &a.dh_a),
        ("dh_alpha", &a.dh_alpha),
        ("dh_d", &a.dh_d),
        ("dh_theta_offset", &a.dh_theta_offset),
        ("lower", &a.lower),
        ("upper", &a.upper),
        ("max_velocity", &a.max_velocity),
        ("max_acceleration", &a.max_acceleration),
        ("home", &a.home),
    ];
    for (name, v) in vectors {
        for (i, x) in v.iter().enumerate() {
            if !x.is_finite() {
                return Err(ModelError::new(
                    format!("{side}.{name}[{i}]"),
                    format!("joint {}: expected a finite number, got {x}", i + 1),
                ));
            }
        }
    }
    for i in 0..DOF {
        if a.lower[i] >= a.upper[i] {
            return Err(ModelError::new(
                format!("{side}.lower[{i}]"),
                format!(
                    "joint {}: limits inverted or empty: lower {} >= upper {} (rad)",
                    i + 1,
                    a.lower[i],
                    a.upper[i]
                ),
            ));
        }
        for (name, v) in [
            ("max_velocity", &a.max_velocity),
            ("max_acceleration", &a.max_acceleration),
        ] {
            if v[i] <= 0.0 {
                return Err(ModelError::new(
                    format!("{side}.{name}[{i}]"),
                    format!("joint {}: expected a positive limit, got {}", i + 1, v[i]),
                ));
            }
        }
        if a.home[i] < a.lower[i] || a.home[i] > a.upper[i] {
            return Err(ModelError::new(
                format!("{side}.home[{i}]"),
                format!(
                    "joint {}: home {} rad is outside the limits [{}, {}]",
                    i + 1,
                    a.home[i],
                    a.lower[i],
                    a.upper[i]
                ),
            ));
        }
    }
    for (name, p) in [("mount", &a.mount), ("tool", &a.tool)] {
        finite3(&format!("{side}.{name}.xyz"), &p.xyz)?;
        finite3(&format!("{side}.{name}.rpy"), &p.rpy)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::PathBuf;

    fn shipped_path() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../config/robot.toml")
    }

    #[test]
    fn shipped_config_equals_defaults_in_code() {
        let cfg = RobotConfig::from_toml_file(shipped_path()).expect("config/robot.toml loads");
        assert_eq!(cfg, RobotConfig::default_herb());
    }

    #[test]
    fn defaults_validate() {
        RobotConfig::default_herb().validate().unwrap();
    }

    #[test]
    fn empty_file_gives_defaults() {
        let cfg = RobotConfig::from_toml_str("", Path::new("<empty>")).unwrap();
        assert_eq!(cfg, RobotConfig::default_herb());
    }

    #[test]
    fn inverted_limits_name_file_key_and_joint() {
        let mut cfg = RobotConfig::default_herb();
        cfg.left.lower[3] = 3.5;
        let text = toml::to_string(&cfg).unwrap();
        let err = RobotConfig::from_toml_str(&text, Path::new("my/robot.toml")).unwrap_err();
        let msg = err.to_string();
        assert!(msg.contains("my/robot.toml"), "{msg}");
        assert!(msg.contains("left.lower[3]"), "{msg}");
        assert!(msg.contains("joint 4") && msg.contains("inverted"), "{msg}");
    }

    #[test]
    fn unknown_key_is_rejected_with_toml_message() {
        let text = "[table]\nenabled = true\ncenter = [1.0, 0.0, 0.3]\nhalf_extents = [0.4, 0.7, 0.3]\nyaw = 0.0\ncolour = \"red\"\n";
        let err = RobotConfig::from_toml_str(text, Path::new("t.toml")).unwrap_err();
        let msg = err.to_string();
        assert!(msg.contains("t.toml") && msg.contains("colour"), "{msg}");
        assert!(msg.contains("line 6") || msg.contains("6 |"), "{msg}");
    }

    #[test]
    fn wrong_length_array_is_rejected() {
        let mut text = toml::to_string(&RobotConfig::default_herb()).unwrap();
        text = text.replacen("home = [", "home = [0.0, ", 1);
        let err = RobotConfig::from_toml_str(&text, Path::new("x.toml")).unwrap_err();
        assert!(matches!(err, ConfigError::Parse { .. }), "{err}");
        assert!(err.to_string().contains("home"), "{err}");
    }

    #[test]
    fn home_outside_limits_and_bad_radius_are_rejected() {
        let mut cfg = RobotConfig::default_herb();
        cfg.right.home[5] = 1.7;
        let e = cfg.validate().unwrap_err();
        assert_eq!(e.key, "right.home[5]");
        let mut cfg = RobotConfig::default_herb();
        cfg.arm_collision.capsules[2].radius = -0.1;
        assert_eq!(
            cfg.validate().unwrap_err().key,
            "arm_collision.capsules[2].radius"
        );
        let mut cfg = RobotConfig::default_herb();
        cfg.arm_collision.capsules[2].frame = "link9".into();
        assert_eq!(
            cfg.validate().unwrap_err().key,
            "arm_collision.capsules[2].frame"
        );
        let mut cfg = RobotConfig::default_herb();
        cfg.right.mount.xyz[1] = f64::NAN;
        assert_eq!(cfg.validate().unwrap_err().key, "right.mount.xyz[1]");
    }

    #[test]
    fn missing_file_is_a_read_error() {
        let err = RobotConfig::from_toml_file("/nonexistent/robot.toml").unwrap_err();
        assert!(matches!(err, ConfigError::Read { .. }));
        assert!(err.to_string().contains("/nonexistent/robot.toml"));
    }
}
