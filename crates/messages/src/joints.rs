//! Named joint groups shared by action chunks and robot state.

use crate::DecodeError;
use crate::params::{Fields, ParamsBuilder};

/// A contiguous block of joints, e.g. `left_arm` with 7 joints.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct JointGroup {
    pub name: String,
    pub dim: usize,
}

/// The ordered joint groups of a vector: `joint_groups` names and `group_dims` sizes in metadata.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct JointLayout {
    pub groups: Vec<JointGroup>,
}

/// More joints than any robot here has: a bound against corrupt metadata.
const MAX_GROUP_DIM: i64 = 256;

impl JointLayout {
    pub fn new(groups: impl IntoIterator<Item = (&'static str, usize)>) -> Self {
        Self {
            groups: groups
                .into_iter()
                .map(|(name, dim)| JointGroup {
                    name: name.to_owned(),
                    dim,
                })
                .collect(),
        }
    }

    /// GR00T N1.5's Unitree G1 layout: both 7-DoF arms, then both 7-DoF Dex3 hands.
    pub fn g1_arms_and_hands() -> Self {
        Self::new([
            ("left_arm", 7),
            ("right_arm", 7),
            ("left_hand", 7),
            ("right_hand", 7),
        ])
    }

    /// Total number of joints D.
    pub fn dim(&self) -> usize {
        self.groups.iter().map(|g| g.dim).sum()
    }

    /// The index range of a named group within a D-vector.
    pub fn range_of(&self, name: &str) -> Option<std::ops::Range<usize>> {
        let mut start = 0;
        for g in &self.groups {
            if g.name == name {
                return Some(start..start + g.dim);
            }
            start += g.dim;
        }
        None
    }

    pub(crate) fn write(&self, params: ParamsBuilder) -> ParamsBuilder {
        params
            .list_str(
                "joint_groups",
                self.groups.iter().map(|g| g.name.clone()).collect(),
            )
            .list_int(
                "group_dims",
                self.groups.iter().map(|g| g.dim as i64).collect(),
            )
    }

    pub(crate) fn read(f: &Fields<'_>) -> Result<Self, DecodeError> {
        let names = f.list_str("joint_groups")?;
        let dims = f.list_int("group_dims")?;
        if names.is_empty() {
            return Err(f.invalid("joint_groups", "no joint groups"));
        }
        if dims.len() != names.len() {
            return Err(f.wrong_length("group_dims", names.len(), dims.len()));
        }
        let mut groups = Vec::with_capacity(names.len());
        for (name, &dim) in names.iter().zip(dims) {
            if !(1..=MAX_GROUP_DIM).contains(&dim) {
                return Err(f.invalid("group_dims", format!("group `{name}` has {dim} joints")));
            }
            if groups.iter().any(|g: &JointGroup| &g.name == name) {
                return Err(f.invalid("joint_groups", format!("group `{name}` appears twice")));
            }
            groups.push(JointGroup {
                name: name.clone(),
                dim: dim as usize,
            });
        }
        Ok(Self { groups })
    }
}
