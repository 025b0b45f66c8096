//! The node's `env:` settings.

use std::time::Duration;

use gaze2act_groot_client::ClientConfig;
use gaze2act_node_env::policy_loop::StageEnv;
use gaze2act_node_env::{parse, var};

#[derive(Debug, Clone)]
pub struct NodeConfig {
    /// Env `HOST` (default 127.0.0.1), `PORT` (5555), `TIMEOUT_MS` (15000), `RETRIES` (1),
    /// `API_TOKEN` (none).
    pub client: ClientConfig,
    /// Env `INSTRUCTION` (the task description sent until an `instruction` input replaces
    /// it), `DT` (the served policy's control period), `JOINT_LIMIT` (the ± range every joint
    /// of a chunk declares; the actuator clamps to the robot's real limits), `MAX_SKEW_MS`.
    pub stage: StageEnv,
}

impl NodeConfig {
    pub fn from_env() -> anyhow::Result<Self> {
        Self::from_lookup(var)
    }

    pub fn from_lookup(get: impl Fn(&str) -> Option<String>) -> anyhow::Result<Self> {
        let defaults = ClientConfig::default();
        let port: u16 = get("PORT").map_or(Ok(defaults.port), |v| parse("PORT", &v))?;
        let timeout_ms: f64 = get("TIMEOUT_MS")
            .map_or(Ok(defaults.timeout.as_millis() as f64), |v| {
                parse("TIMEOUT_MS", &v)
            })?;
        if !(timeout_ms.is_finite() && timeout_ms > 0.0) {
            anyhow::bail!("env TIMEOUT_MS={timeout_ms} must be a positive number");
        }
        let retries: u32 = get("RETRIES").map_or(Ok(defaults.retries), |v| parse("RETRIES", &v))?;
        Ok(Self {
            client: ClientConfig {
                host: get("HOST").unwrap_or(defaults.host),
                port,
                timeout: Duration::from_secs_f64(timeout_ms / 1e3),
                retries,
                api_token: get("API_TOKEN"),
            },
            stage: StageEnv::from_lookup(&get)?,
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
        assert_eq!(c.stage.policy_loop.max_skew, Duration::from_millis(200));
        let c = NodeConfig::from_lookup(|n| (n == "PORT").then(|| "6000".into()))?;
        assert_eq!(c.client.port, 6000);
        let err = NodeConfig::from_lookup(|n| (n == "DT").then(|| "-1".into())).unwrap_err();
        assert!(err.to_string().contains("DT"), "{err}");
        let err = NodeConfig::from_lookup(|n| (n == "PORT").then(|| "x".into())).unwrap_err();
        assert!(err.to_string().contains("PORT"), "{err}");
        Ok(())
    }
}
