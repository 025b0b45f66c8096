//! The node's `env:` settings.

use std::time::Duration;

use anyhow::bail;
use gaze2act_groot_client::ClientConfig;
use gaze2act_node_env::{parse, var};

#[derive(Debug, Clone)]
pub struct NodeConfig {
    /// Env `HOST` (default 127.0.0.1), `PORT` (5555), `TIMEOUT_MS` (15000), `RETRIES` (1),
    /// `API_TOKEN` (none).
    pub client: ClientConfig,
    /// Env `INSTRUCTION`: the task description sent until an `instruction` input replaces it.
    pub instruction: String,
    /// Env `DT`: seconds between the chunk's steps (the served policy's control period),
    /// default 1/30.
    pub dt: f64,
    /// Env `JOINT_LIMIT`: the ± range (radians) the chunk declares for every joint, default π;
    /// the actuator clamps to the robot's real limits.
    pub joint_limit: f32,
    /// Env `MAX_SKEW_MS`: frame and state stamps further apart than this are not one
    /// observation (default 200).
    pub max_skew: Duration,
}

impl NodeConfig {
    pub fn policy_loop(&self) -> gaze2act_node_env::policy_loop::LoopConfig {
        gaze2act_node_env::policy_loop::LoopConfig {
            instruction: self.instruction.clone(),
            max_skew: self.max_skew,
        }
    }

    pub fn from_env() -> anyhow::Result<Self> {
        Self::from_lookup(var)
    }

    pub fn from_lookup(get: impl Fn(&str) -> Option<String>) -> anyhow::Result<Self> {
        let num = |name: &str, default: f64| -> anyhow::Result<f64> {
            get(name).map_or(Ok(default), |v| parse(name, &v))
        };
        let defaults = ClientConfig::default();
        let port: u16 = get("PORT").map_or(Ok(defaults.port), |v| parse("PORT", &v))?;
        let timeout_ms = num("TIMEOUT_MS", defaults.timeout.as_millis() as f64)?;
        let retries: u32 = get("RETRIES").map_or(Ok(defaults.retries), |v| parse("RETRIES", &v))?;
        let dt = num("DT", 1.0 / 30.0)?;
        let joint_limit = num("JOINT_LIMIT", std::f64::consts::PI)?;
        let max_skew_ms = num("MAX_SKEW_MS", 200.0)?;
        for (name, v) in [
            ("TIMEOUT_MS", timeout_ms),
            ("DT", dt),
            ("JOINT_LIMIT", joint_limit),
            ("MAX_SKEW_MS", max_skew_ms),
        ] {
            if !(v.is_finite() && v > 0.0) {
                bail!("env {name}={v} must be a positive number");
            }
        }
        Ok(Self {
            client: ClientConfig {
                host: get("HOST").unwrap_or(defaults.host),
                port,
                timeout: Duration::from_secs_f64(timeout_ms / 1e3),
                retries,
                api_token: get("API_TOKEN"),
            },
            instruction: get("INSTRUCTION").unwrap_or_else(|| "pick up the object".into()),
            dt,
            joint_limit: joint_limit as f32,
            max_skew: Duration::from_secs_f64(max_skew_ms / 1e3),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_and_named_errors() -> anyhow::Result<()> {
        let c = NodeConfig::from_lookup(|_| None)?;
        assert_eq!((c.client.port, c.client.retries), (5555, 1));
        assert_eq!(c.client.timeout, Duration::from_secs(15));
        let c = NodeConfig::from_lookup(|n| (n == "PORT").then(|| "6000".into()))?;
        assert_eq!(c.client.port, 6000);
        let err = NodeConfig::from_lookup(|n| (n == "DT").then(|| "-1".into())).unwrap_err();
        assert!(err.to_string().contains("DT"), "{err}");
        let err = NodeConfig::from_lookup(|n| (n == "PORT").then(|| "x".into())).unwrap_err();
        assert!(err.to_string().contains("PORT"), "{err}");
        Ok(())
    }
}
