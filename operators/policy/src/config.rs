//! The node's `env:` settings.

use std::path::PathBuf;
use std::time::Duration;

use anyhow::{Context, bail};
use gaze2act_node_env::policy_loop::LoopConfig;
use gaze2act_node_env::{parse, var};

#[derive(Debug, Clone)]
pub struct NodeConfig {
    /// Env `CHECKPOINT` (required): a folder `gaze2act train` wrote (`weights.safetensors`,
    /// `policy.yml`, `progress.json`), e.g. `out/sim-reach/checkpoint`.
    pub checkpoint: PathBuf,
    /// Env `DEVICE`: `cpu` (default), `cuda` or `cuda:N`.
    pub device: tch::Device,
    /// Env `INSTRUCTION` (default "pick up the object") and `MAX_SKEW_MS` (200).
    pub policy_loop: LoopConfig,
    /// Env `DT`: seconds between the chunk's steps, default 1/30.
    pub dt: f64,
    /// Env `JOINT_LIMIT`: the ± range (radians) a chunk declares when the checkpoint has no
    /// measured action ranges, default π.
    pub joint_limit: f32,
    /// Env `NOISE_SEED`: every chunk starts from the same noise (reproducible runs and
    /// ablations); unset, each chunk draws its own.
    pub noise_seed: Option<i64>,
}

impl NodeConfig {
    pub fn from_env() -> anyhow::Result<Self> {
        Self::from_lookup(var)
    }

    pub fn from_lookup(get: impl Fn(&str) -> Option<String>) -> anyhow::Result<Self> {
        let num = |name: &str, default: f64| -> anyhow::Result<f64> {
            get(name).map_or(Ok(default), |v| parse(name, &v))
        };
        let checkpoint = get("CHECKPOINT").map(PathBuf::from).context(
            "env CHECKPOINT is not set: point it at the checkpoint folder `gaze2act train --out DIR` wrote (DIR/checkpoint)",
        )?;
        let device = match get("DEVICE").as_deref().unwrap_or("cpu") {
            "cpu" => tch::Device::Cpu,
            "cuda" => tch::Device::Cuda(0),
            other => match other.strip_prefix("cuda:").and_then(|n| n.parse().ok()) {
                Some(n) => tch::Device::Cuda(n),
                None => bail!("env DEVICE={other:?}: use cpu, cuda or cuda:N"),
            },
        };
        let dt = num("DT", 1.0 / 30.0)?;
        let joint_limit = num("JOINT_LIMIT", std::f64::consts::PI)?;
        let max_skew_ms = num("MAX_SKEW_MS", 200.0)?;
        for (name, v) in [
            ("DT", dt),
            ("JOINT_LIMIT", joint_limit),
            ("MAX_SKEW_MS", max_skew_ms),
        ] {
            if !(v.is_finite() && v > 0.0) {
                bail!("env {name}={v} must be a positive number");
            }
        }
        Ok(Self {
            checkpoint,
            device,
            policy_loop: LoopConfig {
                instruction: get("INSTRUCTION").unwrap_or_else(|| "pick up the object".into()),
                max_skew: Duration::from_secs_f64(max_skew_ms / 1e3),
            },
            dt,
            joint_limit: joint_limit as f32,
            noise_seed: get("NOISE_SEED")
                .map(|v| parse("NOISE_SEED", &v))
                .transpose()?,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn checkpoint_is_required_and_errors_name_the_variable() -> anyhow::Result<()> {
        let err = NodeConfig::from_lookup(|_| None).unwrap_err();
        assert!(err.to_string().contains("CHECKPOINT"), "{err}");
        let with = |pairs: &'static [(&'static str, &'static str)]| {
            move |n: &str| {
                pairs
                    .iter()
                    .find(|(k, _)| *k == n)
                    .map(|(_, v)| v.to_string())
            }
        };
        let c = NodeConfig::from_lookup(with(&[("CHECKPOINT", "out/x"), ("NOISE_SEED", "4")]))?;
        assert_eq!((c.device, c.noise_seed), (tch::Device::Cpu, Some(4)));
        let err =
            NodeConfig::from_lookup(with(&[("CHECKPOINT", "x"), ("DEVICE", "tpu")])).unwrap_err();
        assert!(err.to_string().contains("DEVICE"), "{err}");
        let err = NodeConfig::from_lookup(with(&[("CHECKPOINT", "x"), ("DT", "0")])).unwrap_err();
        assert!(err.to_string().contains("DT"), "{err}");
        Ok(())
    }
}
