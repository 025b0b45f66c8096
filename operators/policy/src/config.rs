//! The node's `env:` settings.

use std::path::PathBuf;

use anyhow::Context;
use gaze2act_node_env::policy_loop::StageEnv;
use gaze2act_node_env::{parse, var};

#[derive(Debug, Clone)]
pub struct NodeConfig {
    /// Env `CHECKPOINT` (required): a folder `gaze2act train` wrote (`weights.safetensors`,
    /// `policy.yml`, `progress.json`), e.g. `out/sim-reach/checkpoint`.
    pub checkpoint: PathBuf,
    /// Env `DEVICE`: `cpu` (default), `cuda` or `cuda:N`.
    pub device: tch::Device,
    /// Env `INSTRUCTION`, `DT`, `MAX_SKEW_MS`, and `JOINT_LIMIT` (the ± range a chunk declares
    /// when the checkpoint has no measured action ranges).
    pub stage: StageEnv,
    /// Env `NOISE_SEED`: every chunk starts from the same noise (reproducible runs and
    /// ablations); unset, each chunk draws its own.
    pub noise_seed: Option<i64>,
}

impl NodeConfig {
    pub fn from_env() -> anyhow::Result<Self> {
        Self::from_lookup(var)
    }

    pub fn from_lookup(get: impl Fn(&str) -> Option<String>) -> anyhow::Result<Self> {
        let checkpoint = get("CHECKPOINT").map(PathBuf::from).context(
            "env CHECKPOINT is not set: point it at the checkpoint folder `gaze2act train --out DIR` wrote (DIR/checkpoint)",
        )?;
        let name = get("DEVICE").unwrap_or_else(|| "cpu".into());
        let device =
            gaze2act_policy::parse_device(&name).with_context(|| format!("env DEVICE={name}"))?;
        Ok(Self {
            checkpoint,
            device,
            stage: StageEnv::from_lookup(&get)?,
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
