//! The optional `robot_state` input: a RobotState (G1 arms + hands layout) to the MJCF arm
//! joint angles of the scene's G1. The hand groups have no joints in Unitree's G1 MJCF and are
//! skipped.

use std::collections::BTreeMap;

use anyhow::Context as _;
use gaze2act_messages::{Message as _, MetadataParameters, RobotState};
use gaze2act_sim::G1_JOINT_NAMES;

/// The MJCF joints of each arm group, in the group's order (Unitree motors 15–21 and 22–28).
const ARM_GROUPS: [(&str, std::ops::Range<usize>); 2] =
    [("left_arm", 15..22), ("right_arm", 22..29)];

/// Decodes a RobotState and returns its arm joints by MJCF name (radians).
pub fn arm_joints(
    topic: &str,
    array: &dyn dora_node_api::arrow_v59::array::Array,
    parameters: &MetadataParameters,
) -> anyhow::Result<BTreeMap<String, f64>> {
    let state = RobotState::decode(topic, array, parameters)?;
    arm_joints_of(&state).with_context(|| format!("{topic}: no arm joints to pose"))
}

fn arm_joints_of(state: &RobotState) -> anyhow::Result<BTreeMap<String, f64>> {
    let mut joints = BTreeMap::new();
    for (group, motors) in ARM_GROUPS {
        let Some(range) = state.layout.range_of(group) else {
            continue;
        };
        anyhow::ensure!(
            range.len() == motors.len(),
            "group `{group}` has {} joints, the G1 arm has {}",
            range.len(),
            motors.len()
        );
        for (name, &q) in G1_JOINT_NAMES[motors].iter().zip(&state.positions[range]) {
            joints.insert((*name).to_owned(), f64::from(q));
        }
    }
    anyhow::ensure!(
        !joints.is_empty(),
        "neither `left_arm` nor `right_arm` in the layout"
    );
    Ok(joints)
}

#[cfg(test)]
mod tests {
    use super::*;
    use gaze2act_messages::JointLayout;

    #[test]
    fn arm_groups_map_to_mjcf_joints_and_hands_are_skipped() {
        let positions: Vec<f32> = (0..28).map(|i| i as f32 * 0.01).collect();
        let state = RobotState {
            layout: JointLayout::g1_arms_and_hands(),
            velocities: vec![0.0; 28],
            positions,
            stamp_ns: 0,
        };
        let encoded = state.encode().expect("encodes");
        let joints = arm_joints("robot_state", encoded.array.as_ref(), &encoded.parameters)
            .expect("arm joints");
        assert_eq!(joints.len(), 14);
        assert_eq!(joints["left_shoulder_pitch_joint"], 0.0);
        assert!((joints["left_elbow_joint"] - 0.03).abs() < 1e-6);
        assert!((joints["right_wrist_yaw_joint"] - 0.13).abs() < 1e-6);
        assert!(!joints.keys().any(|k| k.contains("hand")));
    }

    #[test]
    fn a_wrong_layout_is_an_error() {
        let state = RobotState {
            layout: JointLayout::new([("left_arm", 6)]),
            positions: vec![0.0; 6],
            velocities: vec![0.0; 6],
            stamp_ns: 0,
        };
        assert!(arm_joints_of(&state).is_err());
        let hands_only = RobotState {
            layout: JointLayout::new([("left_hand", 7)]),
            positions: vec![0.0; 7],
            velocities: vec![0.0; 7],
            stamp_ns: 0,
        };
        assert!(arm_joints_of(&hands_only).is_err());
    }
}
