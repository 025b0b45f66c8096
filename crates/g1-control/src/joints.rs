//! Which joint is which: the policy's joint groups, their G1 motor slots and their model names.
//!
//! The names are the MJCF / URDF joint names (`left_elbow_joint`, `left_hand_thumb_0_joint`), so
//! the limits in `configs/g1-actuator.yml` can be checked against Unitree's model files by name.

use std::fmt;

use gaze2act_unitree::hg::G1_JOINTS;

/// Joints per group: a G1 arm has 7, a Dex3-1 hand has 7 motors.
pub const GROUP_DIM: usize = 7;

/// Seven joint positions (radians) or velocities (radians/s) of one group, in group order.
pub type GroupJoints = [f32; GROUP_DIM];

/// `LowCmd_.motor_cmd` slots of the waist (yaw, roll, pitch) in the G1 29-DoF order.
pub const WAIST_MOTORS: [usize; 3] = [12, 13, 14];
/// The `LowCmd_.motor_cmd` slot whose `q` is the arm_sdk blend weight (0: the robot's own
/// controller, 1: our upper-body targets).
pub const ARM_SDK_WEIGHT_SLOT: usize = 29;
/// The body motors (legs, waist, arms) of a 29-DoF G1: slots 0..29 of `motor_state`.
pub const BODY_MOTORS: usize = 29;

/// MJCF names of the waist joints, in motor order.
pub const WAIST_JOINTS: [&str; 3] = [G1_JOINTS[12], G1_JOINTS[13], G1_JOINTS[14]];

/// A hand or arm side.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Side {
    Left,
    Right,
}

impl Side {
    pub const BOTH: [Side; 2] = [Side::Left, Side::Right];

    /// 0 for left, 1 for right: the index into per-side arrays such as `Tick::hands`.
    pub fn index(self) -> usize {
        match self {
            Side::Left => 0,
            Side::Right => 1,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Side::Left => "left",
            Side::Right => "right",
        }
    }
}

impl fmt::Display for Side {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// One of the four 7-joint groups of GR00T's G1 layout (`JointLayout::g1_arms_and_hands`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Group {
    LeftArm,
    RightArm,
    LeftHand,
    RightHand,
}

/// Which gains an arm joint gets: the big shoulder/elbow motors or the small wrist motors.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ArmJointKind {
    ShoulderElbow,
    Wrist,
}

const LEFT_ARM_JOINTS: [&str; GROUP_DIM] = body_joints(15);
const RIGHT_ARM_JOINTS: [&str; GROUP_DIM] = body_joints(22);

/// Seven consecutive body joints' names from `first` (the motor index).
const fn body_joints(first: usize) -> [&'static str; GROUP_DIM] {
    let mut names = [""; GROUP_DIM];
    let mut i = 0;
    while i < GROUP_DIM {
        names[i] = G1_JOINTS[first + i];
        i += 1;
    }
    names
}
/// Dex3-1 motor order (`HandCmd_.motor_cmd[i]`, `dex3_mode` id i).
const LEFT_HAND_JOINTS: [&str; GROUP_DIM] = [
    "left_hand_thumb_0_joint",
    "left_hand_thumb_1_joint",
    "left_hand_thumb_2_joint",
    "left_hand_middle_0_joint",
    "left_hand_middle_1_joint",
    "left_hand_index_0_joint",
    "left_hand_index_1_joint",
];
const RIGHT_HAND_JOINTS: [&str; GROUP_DIM] = [
    "right_hand_thumb_0_joint",
    "right_hand_thumb_1_joint",
    "right_hand_thumb_2_joint",
    "right_hand_middle_0_joint",
    "right_hand_middle_1_joint",
    "right_hand_index_0_joint",
    "right_hand_index_1_joint",
];

impl Group {
    /// In the order of `JointLayout::g1_arms_and_hands`.
    pub const ALL: [Group; 4] = [
        Group::LeftArm,
        Group::RightArm,
        Group::LeftHand,
        Group::RightHand,
    ];

    /// The name in a chunk's `joint_groups`.
    pub fn name(self) -> &'static str {
        match self {
            Group::LeftArm => "left_arm",
            Group::RightArm => "right_arm",
            Group::LeftHand => "left_hand",
            Group::RightHand => "right_hand",
        }
    }

    pub fn from_name(name: &str) -> Option<Group> {
        Group::ALL.into_iter().find(|g| g.name() == name)
    }

    /// Index into per-group arrays (`Group::ALL` order).
    pub fn index(self) -> usize {
        match self {
            Group::LeftArm => 0,
            Group::RightArm => 1,
            Group::LeftHand => 2,
            Group::RightHand => 3,
        }
    }

    pub fn side(self) -> Side {
        match self {
            Group::LeftArm | Group::LeftHand => Side::Left,
            Group::RightArm | Group::RightHand => Side::Right,
        }
    }

    pub fn is_hand(self) -> bool {
        matches!(self, Group::LeftHand | Group::RightHand)
    }

    pub fn arm(side: Side) -> Group {
        match side {
            Side::Left => Group::LeftArm,
            Side::Right => Group::RightArm,
        }
    }

    pub fn hand(side: Side) -> Group {
        match side {
            Side::Left => Group::LeftHand,
            Side::Right => Group::RightHand,
        }
    }

    /// The model's joint names, in group order.
    pub fn joint_names(self) -> [&'static str; GROUP_DIM] {
        match self {
            Group::LeftArm => LEFT_ARM_JOINTS,
            Group::RightArm => RIGHT_ARM_JOINTS,
            Group::LeftHand => LEFT_HAND_JOINTS,
            Group::RightHand => RIGHT_HAND_JOINTS,
        }
    }

    /// The `LowCmd_` slots of an arm group (15–21 left, 22–28 right); `None` for a hand, which
    /// has its own `HandCmd_`.
    pub fn arm_motors(self) -> Option<[usize; GROUP_DIM]> {
        let first = match self {
            Group::LeftArm => 15,
            Group::RightArm => 22,
            Group::LeftHand | Group::RightHand => return None,
        };
        Some(std::array::from_fn(|j| first + j))
    }
}

impl fmt::Display for Group {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// Arm joint `j` (group order): shoulder pitch/roll/yaw and elbow are 0–3, the wrist 4–6.
pub fn arm_joint_kind(j: usize) -> ArmJointKind {
    if j < 4 {
        ArmJointKind::ShoulderElbow
    } else {
        ArmJointKind::Wrist
    }
}

/// Every joint the controller knows a limit for: waist, arms, hands.
pub fn all_joint_names() -> impl Iterator<Item = &'static str> {
    WAIST_JOINTS
        .into_iter()
        .chain(Group::ALL.into_iter().flat_map(Group::joint_names))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn arm_motor_slots_follow_the_29_dof_order() {
        assert_eq!(
            Group::LeftArm.arm_motors(),
            Some([15, 16, 17, 18, 19, 20, 21])
        );
        assert_eq!(
            Group::RightArm.arm_motors(),
            Some([22, 23, 24, 25, 26, 27, 28])
        );
        assert_eq!(Group::LeftHand.arm_motors(), None);
    }

    #[test]
    fn names_round_trip() {
        for g in Group::ALL {
            assert_eq!(Group::from_name(g.name()), Some(g));
            assert_eq!(Group::ALL[g.index()], g);
        }
        assert_eq!(all_joint_names().count(), 3 + 4 * GROUP_DIM);
    }
}
