//! Training the policy: AdamW (β 0.95, 0.999; weight decay 1e-5), learning rate 1e-4 with a
//! 5% linear warm-up then cosine decay, frozen parts by name, mixed precision on CUDA, and
//! checkpoints (`weights.safetensors` + `policy.yml` + `progress.json`) that a run resumes from.

use std::path::Path;

use serde::{Deserialize, Serialize};
use tch::Tensor;
use tch::nn::OptimizerConfig;

use crate::dataset::Demonstration;
use crate::layers::with_compute_kind;
use crate::policy::{WEIGHTS_FILE, read_checkpoint_files, write_checkpoint};
use crate::{ActionHead, Conditioning, Policy, PolicyConfig, PolicyError, checkpoint};

/// `train:` settings; every key optional.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrainConfig {
    /// Optimiser steps in all.
    pub steps: u64,
    /// Peak learning rate. 1e-4.
    pub lr: f64,
    /// Fraction of `steps` spent warming the learning rate up from 0. 0.05.
    pub warmup_frac: f64,
    pub beta1: f64,
    pub beta2: f64,
    pub weight_decay: f64,
    /// Gradient norm clip (0: none). 1.0.
    pub clip_grad_norm: f64,
    /// Parameters whose name (under `action_head.`) starts with one of these are not trained,
    /// e.g. `[vl_self_attention, model.transformer_blocks]`.
    pub freeze: Vec<String>,
    /// Write a checkpoint every this many steps (0: only at the end).
    pub checkpoint_every: u64,
    /// Demonstrations per optimiser step. 32.
    pub batch_size: usize,
    /// Seed of the batch order and of libtorch's noise draws.
    pub seed: u64,
    /// What the matrix products compute in: `f32`, or `bf16` (GR00T trains in bfloat16 on
    /// CUDA; on a CPU it is slower, not faster). The parameters, the optimiser, the norms and
    /// the loss stay float32 either way ([`crate::with_compute_kind`]).
    pub precision: Precision,
}

impl Default for TrainConfig {
    fn default() -> Self {
        Self {
            steps: 10_000,
            lr: 1e-4,
            warmup_frac: 0.05,
            beta1: 0.95,
            beta2: 0.999,
            weight_decay: 1e-5,
            clip_grad_norm: 1.0,
            freeze: Vec::new(),
            checkpoint_every: 1_000,
            batch_size: 32,
            seed: 0,
            precision: Precision::F32,
        }
    }
}

impl TrainConfig {
    /// The learning rate at `step` (0-based): linear warm-up, then cosine to 0 at `steps`.
    pub fn lr_at(&self, step: u64) -> f64 {
        let total = self.steps.max(1) as f64;
        let warmup = (self.warmup_frac.clamp(0.0, 1.0) * total).round();
        let s = step as f64;
        if s < warmup {
            return self.lr * (s + 1.0) / warmup;
        }
        let progress = ((s - warmup) / (total - warmup).max(1.0)).min(1.0);
        self.lr * 0.5 * (1.0 + (std::f64::consts::PI * progress).cos())
    }
}

/// The element type of the matrix products in training.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Precision {
    F32,
    Bf16,
}

impl Precision {
    fn compute_kind(self) -> Option<tch::Kind> {
        match self {
            Self::F32 => None,
            Self::Bf16 => Some(tch::Kind::BFloat16),
        }
    }
}

/// Where a run stands, saved beside each checkpoint.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Progress {
    /// Optimiser steps done.
    pub step: u64,
    /// Loss of the last step (`None` before the first).
    pub loss: Option<f64>,
}

/// An optimiser over a head's trainable parameters, on the schedule.
pub struct Trainer {
    pub config: TrainConfig,
    optimizer: tch::nn::Optimizer,
    pub progress: Progress,
}

impl Trainer {
    /// Freezes `config.freeze` in `head`, then builds AdamW over the rest.
    pub fn new(head: &ActionHead, config: TrainConfig) -> Result<Self, PolicyError> {
        let prefix = format!("{}.", crate::PREFIX);
        let mut frozen = 0;
        for (name, var) in head.var_store().variables() {
            let local = name.strip_prefix(&prefix).unwrap_or(&name);
            if config.freeze.iter().any(|f| local.starts_with(f.as_str())) {
                let _ = var.set_requires_grad(false);
                frozen += 1;
            }
        }
        if let Some(f) = config.freeze.iter().find(|f| {
            !head
                .var_store()
                .variables()
                .keys()
                .any(|n| n.strip_prefix(&prefix).unwrap_or(n).starts_with(f.as_str()))
        }) {
            return Err(PolicyError::Config(format!(
                "train.freeze: no parameter starts with `{f}` (see `gaze2act policy info` for module names)"
            )));
        }
        tracing::info!(frozen, "trainer: parameters frozen");
        let optimizer = tch::nn::AdamW {
            beta1: config.beta1,
            beta2: config.beta2,
            wd: config.weight_decay,
            eps: 1e-8,
            amsgrad: false,
        }
        .build(head.var_store(), config.lr_at(0))?;
        Ok(Self {
            config,
            optimizer,
            progress: Progress {
                step: 0,
                loss: None,
            },
        })
    }

    /// One optimiser step on a batch; returns its loss.
    pub fn step(
        &mut self,
        head: &ActionHead,
        batch: &Conditioning,
        actions: &Tensor,
        mask: &Tensor,
    ) -> Result<f64, PolicyError> {
        self.optimizer.set_lr(self.config.lr_at(self.progress.step));
        self.optimizer.zero_grad();
        let loss = with_compute_kind(self.config.precision.compute_kind(), || {
            head.loss(batch, actions, mask, true)
        })?;
        let value = f64::try_from(&loss)?;
        if !value.is_finite() {
            return Err(PolicyError::Shape(format!(
                "loss is {value} at step {}: lower train.lr or check the data",
                self.progress.step
            )));
        }
        loss.backward();
        if self.config.clip_grad_norm > 0.0 {
            self.optimizer.clip_grad_norm(self.config.clip_grad_norm);
        }
        self.optimizer.step();
        self.progress = Progress {
            step: self.progress.step + 1,
            loss: Some(value),
        };
        Ok(value)
    }

    /// One optimiser step of a whole policy (backbone and object encoder included) on a batch
    /// of demonstrations; returns its loss.
    pub fn step_demonstrations(
        &mut self,
        policy: &Policy,
        batch: &[&Demonstration],
    ) -> Result<f64, PolicyError> {
        let (conditioning, actions, mask) =
            with_compute_kind(self.config.precision.compute_kind(), || policy.batch(batch))?;
        self.step(&policy.head, &conditioning, &actions, &mask)
    }

    /// Writes `dir/weights.safetensors`, `dir/policy.yml` and `dir/progress.json`.
    pub fn save(
        &self,
        head: &ActionHead,
        policy: &PolicyConfig,
        dir: &Path,
    ) -> Result<(), PolicyError> {
        write_checkpoint(head, policy, &self.progress, dir)
    }

    /// Continues from a checkpoint's progress (the step sets the learning rate; the
    /// optimiser's moments start afresh).
    pub fn resume_from(&mut self, progress: Progress) {
        self.progress = progress;
    }
}

/// Loads the head of a checkpoint directory written by [`Trainer::save`]: the config, a head
/// with its weights, and where training stood ([`Policy::load`] loads a whole policy). A run resumes from `progress.step` (the optimiser's
/// moments start afresh).
pub fn load_checkpoint(
    dir: &Path,
    device: tch::Device,
) -> Result<(PolicyConfig, ActionHead, Progress), PolicyError> {
    let (policy, progress) = read_checkpoint_files(dir)?;
    let mut head = ActionHead::new(policy.action_head.clone(), device)?;
    checkpoint::load(&mut head, &dir.join(WEIGHTS_FILE))?;
    Ok((policy, head, progress))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn schedule_warms_up_then_decays_to_zero() {
        let c = TrainConfig {
            steps: 100,
            lr: 1e-3,
            ..TrainConfig::default()
        };
        assert!((c.lr_at(0) - 2e-4).abs() < 1e-12, "{}", c.lr_at(0));
        assert!((c.lr_at(4) - 1e-3).abs() < 1e-12);
        assert!(c.lr_at(50) < 1e-3 && c.lr_at(50) > 4e-4);
        assert!(c.lr_at(99) < 1e-5);
        assert_eq!(c.lr_at(500), 0.0);
    }
}
