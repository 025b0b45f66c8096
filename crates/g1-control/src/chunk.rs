//! Action chunks: checked whole before anything moves, then followed step by step in time.

use std::time::Duration;

use gaze2act_messages::ActionChunk;

use crate::error::ChunkRejected;
use crate::joints::{GROUP_DIM, Group, GroupJoints};
use crate::limits::Limits;

/// Longest step spacing accepted (s): policies run at 10–50 Hz, a longer `dt` is a unit error.
const MAX_DT_S: f64 = 1.0;

/// A chunk's steps per group (`Group::ALL` order), `None` for groups it does not carry.
pub(crate) type GroupSteps = [Option<Vec<GroupJoints>>; 4];

/// Checks a chunk against the controller's rules and splits it into per-group steps.
///
/// The chunk's own `lower`/`upper` are the ranges the policy normalised in, not the robot's
/// limits, so they are not used here: targets are checked against `limits`. A target up to
/// `reject_beyond_rad` outside a limit is accepted (and clamped when commanded); further out,
/// the whole chunk is rejected, since that is a wrong layout or a broken policy rather than a
/// policy overshooting its range.
pub(crate) fn validate(
    chunk: &ActionChunk,
    limits: &Limits,
    reject_beyond_rad: f32,
) -> Result<GroupSteps, ChunkRejected> {
    let d = chunk.layout.dim();
    if chunk.horizon == 0 || d == 0 {
        return Err(ChunkRejected::Empty {
            horizon: chunk.horizon,
            dim: d,
        });
    }
    if chunk.values.len() != chunk.horizon * d {
        return Err(ChunkRejected::Shape {
            found: chunk.values.len(),
            horizon: chunk.horizon,
            dim: d,
        });
    }
    if !(chunk.dt.is_finite() && chunk.dt > 0.0 && chunk.dt <= MAX_DT_S) {
        return Err(ChunkRejected::BadDt { dt: chunk.dt });
    }
    // Resolve every group before looking at any value.
    let mut placed: Vec<(Group, usize)> = Vec::with_capacity(chunk.layout.groups.len());
    let mut offset = 0;
    for g in &chunk.layout.groups {
        let group = Group::from_name(&g.name).ok_or_else(|| ChunkRejected::UnknownGroup {
            name: g.name.clone(),
        })?;
        if g.dim != GROUP_DIM {
            return Err(ChunkRejected::WrongDim { group, dim: g.dim });
        }
        if placed.iter().any(|&(seen, _)| seen == group) {
            return Err(ChunkRejected::DuplicateGroup { group });
        }
        placed.push((group, offset));
        offset += g.dim;
    }
    let mut steps: GroupSteps = Default::default();
    for (group, offset) in placed {
        let names = group.joint_names();
        let ranges = limits.group(group);
        let mut rows = Vec::with_capacity(chunk.horizon);
        for step in 0..chunk.horizon {
            let row = &chunk.values[step * d + offset..step * d + offset + GROUP_DIM];
            let mut q = [0.0; GROUP_DIM];
            for (j, (&value, slot)) in row.iter().zip(&mut q).enumerate() {
                if !value.is_finite() {
                    return Err(ChunkRejected::NonFinite {
                        group,
                        step,
                        joint: names[j],
                        value,
                    });
                }
                let excess = ranges[j].excess(value);
                if excess > reject_beyond_rad {
                    return Err(ChunkRejected::BeyondLimit {
                        group,
                        step,
                        joint: names[j],
                        value,
                        lower: ranges[j].lower,
                        upper: ranges[j].upper,
                        excess,
                        allowed: reject_beyond_rad,
                    });
                }
                *slot = value;
            }
            rows.push(q);
        }
        steps[group.index()] = Some(rows);
    }
    Ok(steps)
}

/// One group's targets on the controller's clock: step `t` is due at `start + t·dt`; between
/// steps the target moves linearly, before the first and past the last it holds.
#[derive(Debug, Clone, PartialEq)]
pub struct Trajectory {
    start: Duration,
    dt_s: f64,
    steps: Vec<GroupJoints>,
}

impl Trajectory {
    /// `steps` must not be empty (a validated chunk's never are); an empty one holds zeros.
    pub fn new(start: Duration, dt_s: f64, steps: Vec<GroupJoints>) -> Self {
        Self { start, dt_s, steps }
    }

    /// A single pose held for ever.
    pub fn hold(q: GroupJoints) -> Self {
        Self::new(Duration::ZERO, 1.0, vec![q])
    }

    /// The target at `now`.
    pub fn at(&self, now: Duration) -> GroupJoints {
        let (Some(first), Some(last)) = (self.steps.first(), self.steps.last()) else {
            return [0.0; GROUP_DIM];
        };
        let x = now.saturating_sub(self.start).as_secs_f64() / self.dt_s;
        let i = x.floor() as usize;
        if x <= 0.0 {
            return *first;
        }
        match (self.steps.get(i), self.steps.get(i + 1)) {
            (Some(a), Some(b)) => lerp(a, b, (x - i as f64) as f32),
            _ => *last,
        }
    }
}

/// `a + t·(b − a)`, joint by joint.
pub(crate) fn lerp(a: &GroupJoints, b: &GroupJoints, t: f32) -> GroupJoints {
    std::array::from_fn(|j| a[j] + t * (b[j] - a[j]))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ms(v: u64) -> Duration {
        Duration::from_millis(v)
    }

    #[test]
    fn interpolates_between_steps_and_holds_past_the_end() {
        let t = Trajectory::new(ms(1000), 0.1, vec![[0.0; 7], [1.0; 7], [3.0; 7]]);
        assert_eq!(t.at(ms(500))[0], 0.0, "before the start: the first step");
        assert_eq!(t.at(ms(1000))[0], 0.0);
        assert!((t.at(ms(1050))[0] - 0.5).abs() < 1e-5);
        assert!((t.at(ms(1100))[3] - 1.0).abs() < 1e-5);
        assert!((t.at(ms(1175))[6] - 2.5).abs() < 1e-5);
        assert_eq!(t.at(ms(1200))[0], 3.0);
        assert_eq!(t.at(ms(9000))[0], 3.0, "past the end: the last step");
    }
}
