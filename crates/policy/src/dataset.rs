//! Demonstrations: an observation and the action chunk an expert took from it, batched for the
//! head (state and actions zero-padded, the loss masked to the real joints).

use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use tch::{Kind, Tensor};

use crate::policy::Observation;
use crate::{Conditioning, Policy, PolicyError};

/// One training example.
#[derive(Debug)]
pub struct Demonstration {
    pub observation: Observation,
    /// The expert's next `action_horizon` joint targets, H × joints, row-major (radians).
    pub actions: Vec<f32>,
}

impl Policy {
    /// The conditioning, actions (B × H × action_dim) and loss mask (1 on the real joints) of
    /// a batch of demonstrations.
    pub fn batch(
        &self,
        demos: &[&Demonstration],
    ) -> Result<(Conditioning, Tensor, Tensor), PolicyError> {
        let observations: Vec<&Observation> = demos.iter().map(|d| &d.observation).collect();
        let conditioning = self.conditioning(&observations)?;
        let head = &self.config.action_head;
        let (h, d, joints) = (
            head.action_horizon as usize,
            head.action_dim as usize,
            self.joints(),
        );
        let mut actions = vec![0f32; demos.len() * h * d];
        for (b, demo) in demos.iter().enumerate() {
            if demo.actions.len() != h * joints {
                return Err(PolicyError::Shape(format!(
                    "a demonstration has {} action values, expected {h} steps × {joints} joints (action_horizon × inputs.joint_groups)",
                    demo.actions.len()
                )));
            }
            if demo.actions.iter().any(|v| !v.is_finite()) {
                return Err(PolicyError::Shape(
                    "a demonstration's actions are not finite".into(),
                ));
            }
            for (t, step) in demo.actions.chunks_exact(joints).enumerate() {
                let at = (b * h + t) * d;
                let row = &mut actions[at..at + joints];
                row.copy_from_slice(step);
                if let Some(n) = &self.config.normalization {
                    n.action.normalise(row);
                }
            }
        }
        let shape = [demos.len() as i64, h as i64, d as i64];
        let actions = Tensor::from_slice(&actions).view(shape);
        let mask = Tensor::zeros(shape, (Kind::Float, tch::Device::Cpu));
        let _ = mask.narrow(2, 0, joints as i64).fill_(1.0);
        Ok((conditioning, actions, mask))
    }
}

/// Batches drawn without replacement, reshuffled each pass over the data.
#[derive(Debug)]
pub struct BatchSampler {
    order: Vec<usize>,
    next: usize,
    rng: ChaCha8Rng,
}

impl BatchSampler {
    pub fn new(len: usize, seed: u64) -> Self {
        Self {
            order: (0..len).collect(),
            next: len,
            rng: ChaCha8Rng::seed_from_u64(seed),
        }
    }

    /// The indices of the next batch (`size` of them, or all when there are fewer).
    pub fn next_batch(&mut self, size: usize) -> Vec<usize> {
        let size = size.min(self.order.len());
        let mut batch = Vec::with_capacity(size);
        while batch.len() < size {
            if self.next == self.order.len() {
                self.order.shuffle(&mut self.rng);
                self.next = 0;
            }
            let i = self.order[self.next];
            self.next += 1;
            if !batch.contains(&i) {
                batch.push(i);
            }
        }
        batch
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn batches_cover_the_data_each_pass() {
        let mut s = BatchSampler::new(10, 3);
        let mut seen: Vec<usize> = (0..5).flat_map(|_| s.next_batch(2)).collect();
        seen.sort();
        assert_eq!(seen, (0..10).collect::<Vec<_>>());
        assert_eq!(BatchSampler::new(3, 0).next_batch(8).len(), 3);
    }
}
