//! Joint position limits: the config's per-joint table, resolved to per-group arrays.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::error::ConfigError;
use crate::joints::{GROUP_DIM, Group, GroupJoints, WAIST_JOINTS, all_joint_names};

/// A joint's position range in radians, written `[lower, upper]` in YAML.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(from = "[f32; 2]", into = "[f32; 2]")]
pub struct JointRange {
    pub lower: f32,
    pub upper: f32,
}

impl From<[f32; 2]> for JointRange {
    fn from([lower, upper]: [f32; 2]) -> Self {
        Self { lower, upper }
    }
}

impl From<JointRange> for [f32; 2] {
    fn from(r: JointRange) -> Self {
        [r.lower, r.upper]
    }
}

impl JointRange {
    /// `q` clamped to the range shrunk by `margin` on both sides (to its middle if the margin
    /// is wider than half the range), so that a command never sits on a hard stop.
    pub fn clamp_inside(self, q: f32, margin: f32) -> f32 {
        let mid = 0.5 * (self.lower + self.upper);
        let lo = (self.lower + margin).min(mid);
        let hi = (self.upper - margin).max(mid);
        q.clamp(lo, hi)
    }

    /// How far `q` lies outside the range (0 inside).
    pub fn excess(self, q: f32) -> f32 {
        (self.lower - q).max(q - self.upper).max(0.0)
    }
}

/// Unitree's limits, the defaults of `ControlConfig::limits` and what `configs/g1-actuator.yml`
/// ships. Waist and arms: the `range` attributes of Unitree's G1 MJCF (`unitree_mujoco`,
/// `unitree_robots/g1/g1_29dof.xml`; `tests/mjcf_limits.rs` checks them against it). Hands:
/// the Dex3-1 joint limits of Unitree's G1 with-hand URDF (`g1_29dof_with_hand`).
#[allow(
    clippy::approx_constant,
    reason = "Unitree's model values digit for digit (2.0944 is not exactly 2π/3)"
)]
pub const G1_LIMITS: [(&str, f32, f32); 3 + 4 * GROUP_DIM] = [
    ("waist_yaw_joint", -2.618, 2.618),
    ("waist_roll_joint", -0.52, 0.52),
    ("waist_pitch_joint", -0.52, 0.52),
    ("left_shoulder_pitch_joint", -3.0892, 2.6704),
    ("left_shoulder_roll_joint", -1.5882, 2.2515),
    ("left_shoulder_yaw_joint", -2.618, 2.618),
    ("left_elbow_joint", -1.0472, 2.0944),
    ("left_wrist_roll_joint", -1.97222, 1.97222),
    ("left_wrist_pitch_joint", -1.61443, 1.61443),
    ("left_wrist_yaw_joint", -1.61443, 1.61443),
    ("right_shoulder_pitch_joint", -3.0892, 2.6704),
    ("right_shoulder_roll_joint", -2.2515, 1.5882),
    ("right_shoulder_yaw_joint", -2.618, 2.618),
    ("right_elbow_joint", -1.0472, 2.0944),
    ("right_wrist_roll_joint", -1.97222, 1.97222),
    ("right_wrist_pitch_joint", -1.61443, 1.61443),
    ("right_wrist_yaw_joint", -1.61443, 1.61443),
    ("left_hand_thumb_0_joint", -1.0472, 1.0472),
    ("left_hand_thumb_1_joint", -0.7243, 1.0472),
    ("left_hand_thumb_2_joint", 0.0, 1.7453),
    ("left_hand_middle_0_joint", -1.5708, 0.0),
    ("left_hand_middle_1_joint", -1.7453, 0.0),
    ("left_hand_index_0_joint", -1.5708, 0.0),
    ("left_hand_index_1_joint", -1.7453, 0.0),
    ("right_hand_thumb_0_joint", -1.0472, 1.0472),
    ("right_hand_thumb_1_joint", -1.0472, 0.7243),
    ("right_hand_thumb_2_joint", -1.7453, 0.0),
    ("right_hand_middle_0_joint", 0.0, 1.5708),
    ("right_hand_middle_1_joint", 0.0, 1.7453),
    ("right_hand_index_0_joint", 0.0, 1.5708),
    ("right_hand_index_1_joint", 0.0, 1.7453),
];

/// `G1_LIMITS` as the config's table.
pub fn default_limit_table() -> BTreeMap<String, JointRange> {
    G1_LIMITS
        .iter()
        .map(|&(name, lower, upper)| (name.to_owned(), JointRange { lower, upper }))
        .collect()
}

/// The limits of every commanded joint, looked up by group and position instead of by name.
#[derive(Debug, Clone, PartialEq)]
pub struct Limits {
    pub waist: [JointRange; 3],
    groups: [[JointRange; GROUP_DIM]; 4],
}

impl Limits {
    /// Resolves the config's table: every known joint must be there, nothing else, each with a
    /// finite `lower < upper`.
    pub fn from_table(table: &BTreeMap<String, JointRange>) -> Result<Self, ConfigError> {
        if let Some(unknown) = table
            .keys()
            .find(|k| !all_joint_names().any(|n| n == k.as_str()))
        {
            return Err(ConfigError::invalid(
                format!("limits.{unknown}"),
                "not a joint of the G1 arms, waist or Dex3 hands",
            ));
        }
        Ok(Self {
            waist: resolve(table, WAIST_JOINTS)?,
            groups: [
                resolve(table, Group::LeftArm.joint_names())?,
                resolve(table, Group::RightArm.joint_names())?,
                resolve(table, Group::LeftHand.joint_names())?,
                resolve(table, Group::RightHand.joint_names())?,
            ],
        })
    }

    pub fn group(&self, g: Group) -> &[JointRange; GROUP_DIM] {
        &self.groups[g.index()]
    }

    /// `q` clamped inside the group's limits by `margin`.
    pub fn clamp_group(&self, g: Group, q: GroupJoints, margin: f32) -> GroupJoints {
        let ranges = self.group(g);
        std::array::from_fn(|j| ranges[j].clamp_inside(q[j], margin))
    }
}

/// The ranges of `names` from the table, each present, finite and with `lower < upper`.
fn resolve<const N: usize>(
    table: &BTreeMap<String, JointRange>,
    names: [&str; N],
) -> Result<[JointRange; N], ConfigError> {
    let mut out = [JointRange {
        lower: 0.0,
        upper: 0.0,
    }; N];
    for (slot, name) in out.iter_mut().zip(names) {
        let field = format!("limits.{name}");
        let r = *table
            .get(name)
            .ok_or_else(|| ConfigError::invalid(field.clone(), "missing"))?;
        if !(r.lower.is_finite() && r.upper.is_finite() && r.lower < r.upper) {
            return Err(ConfigError::invalid(
                field,
                format!(
                    "[{}, {}] is not a finite range with lower < upper",
                    r.lower, r.upper
                ),
            ));
        }
        *slot = r;
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clamp_keeps_the_margin_and_a_narrow_range_clamps_to_its_middle() {
        let r = JointRange {
            lower: -1.0,
            upper: 2.0,
        };
        assert_eq!(r.clamp_inside(5.0, 0.1), 1.9);
        assert_eq!(r.clamp_inside(-5.0, 0.1), -0.9);
        assert_eq!(r.clamp_inside(0.3, 0.1), 0.3);
        assert_eq!(r.clamp_inside(5.0, 10.0), 0.5);
        assert_eq!(r.excess(2.5), 0.5);
        assert_eq!(r.excess(-1.25), 0.25);
        assert_eq!(r.excess(0.0), 0.0);
    }

    #[test]
    fn the_default_table_resolves_in_group_order() -> Result<(), ConfigError> {
        let limits = Limits::from_table(&default_limit_table())?;
        assert_eq!(limits.group(Group::RightArm)[1].lower, -2.2515);
        assert_eq!(limits.group(Group::LeftHand)[2].upper, 1.7453);
        assert_eq!(limits.waist[1].upper, 0.52);
        Ok(())
    }
}
