//! The grounding node's settings: the perception YAML (env `CONFIG`) plus node-level env keys.

use std::path::PathBuf;
use std::time::Duration;

use anyhow::Context;
use gaze2act_node_env::{parse, var};
use gaze2act_perception::PerceptionConfig;

use crate::session::SessionConfig;

#[derive(Debug, Clone)]
pub struct NodeConfig {
    /// Where the perception settings came from (`None`: built-in defaults).
    pub config_path: Option<PathBuf>,
    /// `grounding:` and `fixation:` are used here.
    pub perception: PerceptionConfig,
    pub session: SessionConfig,
    /// A trigger grounds in the robot frame whose matcher features are ready when it is at
    /// most this much older than the latest frame (env `MAX_PREPARED_LAG_S`, default 0.2 s).
    pub max_prepared_lag: Duration,
}

impl NodeConfig {
    /// Env `CONFIG` (perception YAML; defaults when unset), `EGO_BUFFER`, `MAX_EGO_AGE_S`,
    /// `MAX_ROBOT_AGE_S`, `MAX_PREPARED_LAG_S`.
    pub fn from_env() -> anyhow::Result<Self> {
        let mut config = Self::from_sources(
            var("CONFIG").map(PathBuf::from),
            var("EGO_BUFFER"),
            var("MAX_EGO_AGE_S"),
            var("MAX_ROBOT_AGE_S"),
        )?;
        if let Some(s) = var("MAX_PREPARED_LAG_S") {
            config.max_prepared_lag = seconds("MAX_PREPARED_LAG_S", &s)?;
        }
        Ok(config)
    }

    fn from_sources(
        config_path: Option<PathBuf>,
        ego_buffer: Option<String>,
        max_ego_age: Option<String>,
        max_robot_age: Option<String>,
    ) -> anyhow::Result<Self> {
        let perception = match &config_path {
            Some(path) => PerceptionConfig::from_yaml_file(path)
                .with_context(|| format!("perception config (env CONFIG={})", path.display()))?,
            None => PerceptionConfig::default(),
        };
        perception.validate()?;
        let mut session = SessionConfig::default();
        if let Some(s) = ego_buffer {
            session.ego_buffer = parse("EGO_BUFFER", &s)?;
            anyhow::ensure!(session.ego_buffer >= 1, "env EGO_BUFFER must be ≥ 1");
        }
        if let Some(s) = max_ego_age {
            session.max_ego_age = seconds("MAX_EGO_AGE_S", &s)?;
        }
        if let Some(s) = max_robot_age {
            session.max_robot_age = seconds("MAX_ROBOT_AGE_S", &s)?;
        }
        Ok(Self {
            config_path,
            perception,
            session,
            max_prepared_lag: Duration::from_millis(200),
        })
    }
}

fn seconds(name: &str, value: &str) -> anyhow::Result<Duration> {
    let s: f64 = parse(name, value)?;
    Duration::try_from_secs_f64(s)
        .map_err(|_| anyhow::anyhow!("env {name}={value:?} must be a number of seconds ≥ 0"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn env_keys_override_defaults_and_bad_values_are_named() {
        let c = NodeConfig::from_sources(None, Some("5".into()), None, Some("0.25".into()))
            .expect("config");
        assert_eq!(c.session.ego_buffer, 5);
        assert_eq!(c.session.max_robot_age, Duration::from_millis(250));
        let err = NodeConfig::from_sources(None, Some("0".into()), None, None).expect_err("0");
        assert!(err.to_string().contains("EGO_BUFFER"), "{err}");
        let err = NodeConfig::from_sources(None, None, Some("-1".into()), None).expect_err("-1");
        assert!(err.to_string().contains("MAX_EGO_AGE_S"), "{err}");
        let err = NodeConfig::from_sources(Some("/nonexistent.yml".into()), None, None, None)
            .expect_err("missing file");
        assert!(format!("{err:#}").contains("CONFIG"), "{err:#}");
    }
}
