//! [`G1SimConfig`]: the `g1-sim` YAML (`configs/g1-sim.yml`). Every key is optional and defaults
//! to the value documented on it; unknown keys are errors.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use gaze2act_sim::{G1_JOINT_NAMES, G1_MOTORS, JointCommand};
use serde::Deserialize;

/// A config that does not parse or whose value is out of range, naming the key.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("cannot read g1-sim config {path}: {source}")]
    Read {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("bad g1-sim config{}: {message}", origin.as_ref().map(|p| format!(" {}", p.display())).unwrap_or_default())]
    Parse {
        origin: Option<PathBuf>,
        message: String,
    },
    #[error("invalid g1-sim config: {field}: {reason}")]
    Invalid { field: String, reason: String },
}

/// PD gains of one motor group: `kp` N·m/rad, `kd` N·m·s/rad.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PdGains {
    pub kp: f64,
    pub kd: f64,
}

/// The gains of the robot's own controller (the stand-in for its balance controller), per group.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OwnGains {
    /// Motors 0–11. Default kp 150, kd 2.
    pub legs: PdGains,
    /// Motors 12–14. Default kp 150, kd 2.
    pub waist: PdGains,
    /// Motors 15–28 (shoulders, elbows, wrists). Default kp 40, kd 1.
    pub arms: PdGains,
}

impl Default for OwnGains {
    fn default() -> Self {
        Self {
            legs: PdGains { kp: 150.0, kd: 2.0 },
            waist: PdGains { kp: 150.0, kd: 2.0 },
            arms: PdGains { kp: 40.0, kd: 1.0 },
        }
    }
}

/// The simulated robot's settings.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct G1SimConfig {
    /// DDS domain. Default 1 (Unitree's simulator; the real robot is on 0).
    pub domain: u16,
    /// Network interface DDS binds to. Default `lo`.
    pub network_interface: String,
    /// `rt/lowstate` rate and physics loop rate, Hz, in (0, 1000]. Default 500 (as the G1).
    pub lowstate_hz: f64,
    /// `rt/dex3/{left,right}/state` rate, Hz, in (0, lowstate_hz]. Default 100.
    pub hand_state_hz: f64,
    /// dora `robot_state` output rate, Hz, in (0, lowstate_hz]. Default 50.
    pub robot_state_hz: f64,
    /// Unitree's G1 MJCF (unitree_mujoco `unitree_robots/g1/g1_29dof.xml`). A relative path is
    /// tried against `GAZE2ACT_ROOT`, this config's folder and its ancestors, the working
    /// directory and its ancestors. Default `../shared/models/unitree_g1/g1_29dof.xml`.
    pub g1_model: PathBuf,
    /// `mode_machine` in every `rt/lowstate` (the G1's hardware type; the actuator copies it into
    /// its commands). Default 5.
    pub mode_machine: u8,
    /// A valid `rt/lowcmd` drives all 29 motors for this long after it arrived, ms. Default 100.
    pub lowcmd_timeout_ms: f64,
    /// Held posture of the robot's own controller, radians, by MJCF joint name (e.g.
    /// `left_elbow_joint`); the joints not listed are held at 0. Default: knees slightly bent,
    /// arms relaxed at the sides with the elbows bent.
    pub default_posture: BTreeMap<String, f64>,
    /// The own controller's gains.
    pub gains: OwnGains,
    /// Time constant of the Dex3 stand-in's first-order position servos, s, > 0. Default 0.05.
    pub hand_time_constant_s: f64,
    /// Folder of the config file, to resolve a relative `g1_model` (not a YAML key).
    #[serde(skip)]
    pub base_dir: Option<PathBuf>,
}

impl Default for G1SimConfig {
    fn default() -> Self {
        let posture = [
            ("left_hip_pitch_joint", -0.1),
            ("left_knee_joint", 0.3),
            ("left_ankle_pitch_joint", -0.2),
            ("right_hip_pitch_joint", -0.1),
            ("right_knee_joint", 0.3),
            ("right_ankle_pitch_joint", -0.2),
            ("left_shoulder_pitch_joint", 0.3),
            ("left_shoulder_roll_joint", 0.25),
            ("left_elbow_joint", 0.9),
            ("right_shoulder_pitch_joint", 0.3),
            ("right_shoulder_roll_joint", -0.25),
            ("right_elbow_joint", 0.9),
        ];
        Self {
            domain: 1,
            network_interface: "lo".into(),
            lowstate_hz: 500.0,
            hand_state_hz: 100.0,
            robot_state_hz: 50.0,
            g1_model: PathBuf::from("../shared/models/unitree_g1/g1_29dof.xml"),
            mode_machine: 5,
            lowcmd_timeout_ms: 100.0,
            default_posture: posture
                .into_iter()
                .map(|(name, q)| (name.to_owned(), q))
                .collect(),
            gains: OwnGains::default(),
            hand_time_constant_s: 0.05,
            base_dir: None,
        }
    }
}

impl G1SimConfig {
    /// Parses and validates YAML text (a relative `g1_model` then resolves without a config
    /// folder).
    pub fn from_yaml_str(text: &str) -> Result<Self, ConfigError> {
        Self::parse(text, None)
    }

    /// Reads, parses and validates a YAML file.
    pub fn from_yaml_file(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
            path: path.to_owned(),
            source,
        })?;
        let mut config = Self::parse(&text, Some(path))?;
        config.base_dir = path.parent().map(Path::to_owned);
        Ok(config)
    }

    fn parse(text: &str, origin: Option<&Path>) -> Result<Self, ConfigError> {
        // An empty file is the defaults.
        let config: Self = if text.trim().is_empty() {
            Self::default()
        } else {
            serde_yaml::from_str(text).map_err(|e| ConfigError::Parse {
                origin: origin.map(Path::to_owned),
                message: e.to_string(),
            })?
        };
        config.validate()?;
        Ok(config)
    }

    /// Checks every range; the error names the key.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let invalid = |field: &str, reason: String| {
            Err(ConfigError::Invalid {
                field: field.to_owned(),
                reason,
            })
        };
        if !(self.lowstate_hz.is_finite() && self.lowstate_hz > 0.0 && self.lowstate_hz <= 1000.0) {
            return invalid(
                "lowstate_hz",
                format!("{} is not in (0, 1000]", self.lowstate_hz),
            );
        }
        for (field, hz) in [
            ("hand_state_hz", self.hand_state_hz),
            ("robot_state_hz", self.robot_state_hz),
        ] {
            if !(hz.is_finite() && hz > 0.0 && hz <= self.lowstate_hz) {
                return invalid(
                    field,
                    format!("{hz} is not in (0, lowstate_hz = {}]", self.lowstate_hz),
                );
            }
        }
        if self.network_interface.trim().is_empty() {
            return invalid(
                "network_interface",
                "empty (e.g. `lo` for the simulator)".into(),
            );
        }
        if !(self.lowcmd_timeout_ms.is_finite() && self.lowcmd_timeout_ms > 0.0) {
            return invalid(
                "lowcmd_timeout_ms",
                format!("{} is not > 0", self.lowcmd_timeout_ms),
            );
        }
        if !(self.hand_time_constant_s.is_finite() && self.hand_time_constant_s > 0.0) {
            return invalid(
                "hand_time_constant_s",
                format!("{} is not > 0", self.hand_time_constant_s),
            );
        }
        for (group, gains) in [
            ("legs", self.gains.legs),
            ("waist", self.gains.waist),
            ("arms", self.gains.arms),
        ] {
            for (name, v) in [("kp", gains.kp), ("kd", gains.kd)] {
                if !(v.is_finite() && v >= 0.0) {
                    return invalid(&format!("gains.{group}.{name}"), format!("{v} is not >= 0"));
                }
            }
        }
        for (joint, &q) in &self.default_posture {
            if !G1_JOINT_NAMES.contains(&joint.as_str()) {
                return invalid(
                    &format!("default_posture.{joint}"),
                    format!(
                        "the 29-DoF G1 has no such joint (have: {})",
                        G1_JOINT_NAMES.join(", ")
                    ),
                );
            }
            if !q.is_finite() {
                return invalid(
                    &format!("default_posture.{joint}"),
                    format!("{q} is not finite"),
                );
            }
        }
        Ok(())
    }

    /// The held posture in Unitree motor order (unlisted joints 0).
    pub fn posture(&self) -> [f64; G1_MOTORS] {
        std::array::from_fn(|i| {
            self.default_posture
                .get(G1_JOINT_NAMES[i])
                .copied()
                .unwrap_or(0.0)
        })
    }

    /// The own controller's command per motor: the posture with its group's gains.
    pub fn own_commands(&self) -> [JointCommand; G1_MOTORS] {
        let posture = self.posture();
        std::array::from_fn(|i| {
            let gains = match i {
                0..=11 => self.gains.legs,
                12..=14 => self.gains.waist,
                _ => self.gains.arms,
            };
            JointCommand {
                q: posture[i],
                kp: gains.kp,
                kd: gains.kd,
                ..JointCommand::default()
            }
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_committed_config_is_the_defaults() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/g1-sim.yml");
        let mut config = G1SimConfig::from_yaml_file(&path).expect("configs/g1-sim.yml");
        config.base_dir = None;
        assert_eq!(config, G1SimConfig::default());
    }

    #[test]
    fn errors_name_the_key() {
        let err = |yaml: &str| {
            G1SimConfig::from_yaml_str(yaml)
                .expect_err("must fail")
                .to_string()
        };
        assert!(err("lowstate_hz: 0").contains("lowstate_hz"));
        assert!(err("hand_state_hz: 600").contains("hand_state_hz"));
        assert!(err("robot_state_hz: -1").contains("robot_state_hz"));
        assert!(err("gains: { arms: { kp: -1, kd: 1 } }").contains("gains.arms.kp"));
        assert!(err("default_posture: { left_elbow: 0.5 }").contains("default_posture.left_elbow"));
        assert!(err("hand_time_constant_s: 0").contains("hand_time_constant_s"));
        assert!(err("lowcmd_timeout_ms: 0").contains("lowcmd_timeout_ms"));
        assert!(err("frobnicate: 1").contains("frobnicate"));
        assert!(err("gains: { arm: { kp: 1, kd: 1 } }").contains("arm"));
    }

    #[test]
    fn posture_and_gains_in_motor_order() {
        let config = G1SimConfig::default();
        let own = config.own_commands();
        assert_eq!(own[18].q, 0.9, "left elbow is motor 18");
        assert_eq!(own[23].q, -0.25, "right shoulder roll is motor 23");
        assert_eq!((own[3].kp, own[13].kp, own[27].kp), (150.0, 150.0, 40.0));
        assert_eq!(own[28].q, 0.0);
    }
}
