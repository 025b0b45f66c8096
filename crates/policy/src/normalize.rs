//! Min–max normalisation of joint values to [-1, 1] (GR00T's `min_max` mode): the head sees
//! every joint on the same scale, whatever its range in radians. The ranges are measured on the
//! training demonstrations and stored in the policy's config, so inference maps back exactly.

use serde::{Deserialize, Serialize};

use crate::{Demonstration, PolicyError};

/// Per-joint ranges of the state and the actions.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Normalization {
    pub state: JointRange,
    pub action: JointRange,
}

/// Per-joint `[min, max]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointRange {
    pub min: Vec<f32>,
    pub max: Vec<f32>,
}

/// Below this a joint is treated as constant (it maps to 0 and back to its value).
const MIN_SPAN: f32 = 1e-6;

impl JointRange {
    fn empty(joints: usize) -> Self {
        Self {
            min: vec![f32::INFINITY; joints],
            max: vec![f32::NEG_INFINITY; joints],
        }
    }

    fn include(&mut self, values: &[f32]) {
        for (j, v) in values.iter().enumerate() {
            let j = j % self.min.len();
            self.min[j] = self.min[j].min(*v);
            self.max[j] = self.max[j].max(*v);
        }
    }

    pub fn joints(&self) -> usize {
        self.min.len()
    }

    /// `values` (one or more rows of `joints`) to [-1, 1], in place.
    pub fn normalise(&self, values: &mut [f32]) {
        for (i, v) in values.iter_mut().enumerate() {
            let j = i % self.min.len();
            let span = self.max[j] - self.min[j];
            *v = if span > MIN_SPAN {
                2.0 * (*v - self.min[j]) / span - 1.0
            } else {
                0.0
            };
        }
    }

    /// The inverse of [`JointRange::normalise`], in place, bounded to the range: a sampled
    /// chunk that overshoots [-1, 1] (flow-matching samples can) is held to what the
    /// demonstrations did, rather than driven past it (a Dex3 joint at rest sits on its limit).
    pub fn denormalise(&self, values: &mut [f32]) {
        for (i, v) in values.iter_mut().enumerate() {
            let j = i % self.min.len();
            let span = self.max[j] - self.min[j];
            *v = if span > MIN_SPAN {
                (v.clamp(-1.0, 1.0) + 1.0) / 2.0 * span + self.min[j]
            } else {
                self.min[j]
            };
        }
    }

    fn check(&self, what: &str, joints: usize) -> Result<(), PolicyError> {
        if self.min.len() != joints || self.max.len() != joints {
            return Err(PolicyError::Config(format!(
                "normalization.{what} has {} / {} values for {joints} joints",
                self.min.len(),
                self.max.len()
            )));
        }
        if let Some(j) =
            (0..joints).find(|&j| !(self.min[j].is_finite() && self.max[j] >= self.min[j]))
        {
            return Err(PolicyError::Config(format!(
                "normalization.{what} joint {j}: [{}, {}] is not a range",
                self.min[j], self.max[j]
            )));
        }
        Ok(())
    }
}

impl Normalization {
    /// The ranges of the states and actions of `demos` (`joints` per step).
    pub fn fit(demos: &[Demonstration], joints: usize) -> Result<Self, PolicyError> {
        let (mut state, mut action) = (JointRange::empty(joints), JointRange::empty(joints));
        for d in demos {
            state.include(&d.observation.state);
            action.include(&d.actions);
        }
        let fitted = Self { state, action };
        fitted.check(joints)?;
        Ok(fitted)
    }

    pub fn check(&self, joints: usize) -> Result<(), PolicyError> {
        self.state.check("state", joints)?;
        self.action.check("action", joints)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trips_and_keeps_constant_joints() {
        let r = JointRange {
            min: vec![-1.0, 0.5],
            max: vec![3.0, 0.5],
        };
        let mut v = vec![1.0, 0.5, 3.0, 0.5];
        r.normalise(&mut v);
        assert_eq!(v, vec![0.0, 0.0, 1.0, 0.0]);
        r.denormalise(&mut v);
        assert_eq!(v, vec![1.0, 0.5, 3.0, 0.5]);
        assert!(r.check("state", 3).is_err());
    }

    #[test]
    fn overshooting_actions_are_held_to_the_demonstrated_range() {
        let r = JointRange {
            min: vec![0.0],
            max: vec![0.9],
        };
        let mut v = vec![-1.6, 1.4, 0.0];
        r.denormalise(&mut v);
        assert_eq!(v, vec![0.0, 0.9, 0.45]);
    }
}
