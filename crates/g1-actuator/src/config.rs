//! `configs/g1-actuator.yml`: a `dds` section for the link, `dry_run`, `robot_state_hz`, and
//! every other key is the controller's ([`ControlConfig`]).

use std::path::Path;

use gaze2act_g1_control::ControlConfig;
use serde::Deserialize;

/// Where the robot is on DDS.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DdsConfig {
    /// 0 on the robot (Unitree's default), 1 for Unitree's simulator and `g1-sim`.
    pub domain: u16,
    /// The interface on the robot's network (`eth0`, `enp3s0`, …; `lo` for a simulator on this
    /// machine). Unset: every interface, which on a multi-homed machine may pick the wrong one.
    pub network_interface: Option<String>,
}

impl Default for DdsConfig {
    fn default() -> Self {
        Self {
            domain: gaze2act_unitree::dds::ROBOT_DOMAIN,
            network_interface: None,
        }
    }
}

/// The actuator's settings.
#[derive(Debug, Clone, PartialEq)]
pub struct ActuatorConfig {
    pub dds: DdsConfig,
    /// Log the commands instead of writing them (the robot's state is still read).
    pub dry_run: bool,
    /// How often the measured joints go out as RobotState (Hz).
    pub robot_state_hz: f64,
    pub control: ControlConfig,
}

impl Default for ActuatorConfig {
    fn default() -> Self {
        Self {
            dds: DdsConfig::default(),
            dry_run: false,
            robot_state_hz: 50.0,
            control: ControlConfig::default(),
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("cannot read {path}: {source}")]
    Read {
        path: String,
        source: std::io::Error,
    },
    #[error("{origin}: {reason}")]
    Invalid { origin: String, reason: String },
    #[error(transparent)]
    Control(#[from] gaze2act_g1_control::ConfigError),
}

/// The keys this file adds around the controller's.
#[derive(Deserialize)]
struct Own {
    dds: Option<DdsConfig>,
    dry_run: Option<bool>,
    robot_state_hz: Option<f64>,
}

impl ActuatorConfig {
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
            path: path.display().to_string(),
            source,
        })?;
        Self::from_yaml(&text, &path.display().to_string())
    }

    pub fn from_yaml(text: &str, origin: &str) -> Result<Self, ConfigError> {
        let invalid = |reason: String| ConfigError::Invalid {
            origin: origin.to_owned(),
            reason,
        };
        let mut map: serde_yaml::Mapping = match serde_yaml::from_str(text) {
            Ok(serde_yaml::Value::Null) => serde_yaml::Mapping::new(),
            Ok(serde_yaml::Value::Mapping(m)) => m,
            Ok(_) => return Err(invalid("expected a mapping of settings".into())),
            Err(e) => return Err(invalid(e.to_string())),
        };
        let mut own = serde_yaml::Mapping::new();
        for key in ["dds", "dry_run", "robot_state_hz"] {
            if let Some(v) = map.remove(key) {
                own.insert(key.into(), v);
            }
        }
        let own: Own = serde_yaml::from_value(serde_yaml::Value::Mapping(own))
            .map_err(|e| invalid(e.to_string()))?;
        let control_yaml = serde_yaml::to_string(&serde_yaml::Value::Mapping(map))
            .map_err(|e| invalid(e.to_string()))?;
        let control = ControlConfig::from_yaml(&control_yaml, origin)?;
        let config = Self {
            dds: own.dds.unwrap_or_default(),
            dry_run: own.dry_run.unwrap_or(false),
            robot_state_hz: own.robot_state_hz.unwrap_or(50.0),
            control,
        };
        if !(config.robot_state_hz > 0.0 && config.robot_state_hz <= config.control.rate_hz) {
            return Err(invalid(format!(
                "robot_state_hz {} must be in (0, rate_hz = {}]",
                config.robot_state_hz, config.control.rate_hz
            )));
        }
        Ok(config)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn splits_the_link_from_the_controller() {
        let c = ActuatorConfig::from_yaml(
            "dds: { domain: 1, network_interface: lo }\ndry_run: true\nrate_hz: 500\n",
            "test",
        )
        .expect("valid");
        assert_eq!(c.dds.domain, 1);
        assert_eq!(c.dds.network_interface.as_deref(), Some("lo"));
        assert!(c.dry_run);
        assert_eq!(c.control.rate_hz, 500.0);
        assert_eq!(
            ActuatorConfig::from_yaml("", "empty").expect("defaults"),
            ActuatorConfig::default()
        );
    }

    #[test]
    fn unknown_or_bad_keys_are_named() {
        let e = ActuatorConfig::from_yaml("dds: { domian: 1 }\n", "t").expect_err("typo");
        assert!(e.to_string().contains("domian"), "{e}");
        let e = ActuatorConfig::from_yaml("rate_hzz: 1\n", "t").expect_err("typo");
        assert!(e.to_string().contains("rate_hzz"), "{e}");
        let e = ActuatorConfig::from_yaml("robot_state_hz: 0\n", "t").expect_err("zero");
        assert!(e.to_string().contains("robot_state_hz"), "{e}");
    }

    #[test]
    fn the_shipped_config_loads() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/g1-actuator.yml");
        ActuatorConfig::load(&path).expect("configs/g1-actuator.yml is valid");
    }
}
