//! The policy node's chunk source: the observation through the local policy.

use anyhow::Context;
use gaze2act_messages::{ActionChunk, JointGroup, JointLayout};
use gaze2act_node_env::policy_loop::{ChunkSource, Observed};
use gaze2act_policy::Policy;
use gaze2act_policy::messages::observation;

use crate::config::NodeConfig;

pub struct PolicySource {
    policy: Policy,
    layout: JointLayout,
    lower: Vec<f32>,
    upper: Vec<f32>,
    dt: f64,
    noise_seed: Option<i64>,
    name: String,
}

impl PolicySource {
    pub fn load(config: &NodeConfig) -> anyhow::Result<Self> {
        let (policy, progress) = Policy::load(&config.checkpoint, config.device)
            .with_context(|| format!("env CHECKPOINT={}", config.checkpoint.display()))?;
        let inputs = &policy.config.inputs;
        let layout = JointLayout {
            groups: inputs
                .joint_groups
                .iter()
                .map(|g| JointGroup {
                    name: g.name.clone(),
                    dim: g.dim,
                })
                .collect(),
        };
        // The ranges the chunk declares: what the demonstrations spanned, when measured.
        let joints = layout.dim();
        let (lower, upper) = match &policy.config.normalization {
            Some(n) => (n.action.min.clone(), n.action.max.clone()),
            None => (
                vec![-config.stage.joint_limit; joints],
                vec![config.stage.joint_limit; joints],
            ),
        };
        tracing::info!(
            checkpoint = %config.checkpoint.display(),
            step = progress.step,
            gaze = policy.config.action_head.gaze.enabled,
            horizon = policy.config.action_head.action_horizon,
            "policy loaded"
        );
        Ok(Self {
            name: format!("policy {}", config.checkpoint.display()),
            policy,
            layout,
            lower,
            upper,
            dt: config.stage.dt,
            noise_seed: config.noise_seed,
        })
    }
}

impl ChunkSource for PolicySource {
    fn name(&self) -> &str {
        &self.name
    }

    fn chunk(&mut self, o: &Observed<'_>) -> anyhow::Result<ActionChunk> {
        let obs = observation(
            o.frame,
            o.state,
            o.targets,
            o.instruction,
            &self.policy.config.inputs,
        )?;
        if let Some(seed) = self.noise_seed {
            tch::manual_seed(seed);
        }
        let values = self.policy.predict(&obs, None)?;
        Ok(ActionChunk {
            layout: self.layout.clone(),
            horizon: self.policy.config.action_head.action_horizon as usize,
            values,
            lower: self.lower.clone(),
            upper: self.upper.clone(),
            dt: self.dt,
            stamp_ns: o.frame.stamp_ns,
        })
    }
}
