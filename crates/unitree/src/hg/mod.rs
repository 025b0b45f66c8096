//! The G1's (`unitree_hg`) low-level messages: the command the arms are driven with
//! (`rt/arm_sdk`, `rt/lowcmd`), the state the robot publishes (`rt/lowstate`), and the Dex3
//! hands' command and state (`rt/dex3/{left,right}/{cmd,state}`).

mod hand_cmd;
mod hand_state;
mod low_cmd;
mod low_state;

/// The G1 29-DoF body's joints in motor order (`motor_cmd[i]` / `motor_state[i]`, as Unitree's
/// `g1_joint_index_dds` lists them), named as in Unitree's MJCF: 0–5 left leg, 6–11 right leg,
/// 12–14 waist, 15–21 left arm, 22–28 right arm.
pub const G1_JOINTS: [&str; 29] = [
    "left_hip_pitch_joint",
    "left_hip_roll_joint",
    "left_hip_yaw_joint",
    "left_knee_joint",
    "left_ankle_pitch_joint",
    "left_ankle_roll_joint",
    "right_hip_pitch_joint",
    "right_hip_roll_joint",
    "right_hip_yaw_joint",
    "right_knee_joint",
    "right_ankle_pitch_joint",
    "right_ankle_roll_joint",
    "waist_yaw_joint",
    "waist_roll_joint",
    "waist_pitch_joint",
    "left_shoulder_pitch_joint",
    "left_shoulder_roll_joint",
    "left_shoulder_yaw_joint",
    "left_elbow_joint",
    "left_wrist_roll_joint",
    "left_wrist_pitch_joint",
    "left_wrist_yaw_joint",
    "right_shoulder_pitch_joint",
    "right_shoulder_roll_joint",
    "right_shoulder_yaw_joint",
    "right_elbow_joint",
    "right_wrist_roll_joint",
    "right_wrist_pitch_joint",
    "right_wrist_yaw_joint",
];

pub use hand_cmd::{DEX3_MOTORS, HAND_CMD_TYPE, HandCmd, dex3_mode};
pub use hand_state::{HAND_STATE_TYPE, HandState, PressSensorState};
pub use low_cmd::{LOW_CMD_C_SIZE, LOW_CMD_TYPE, LowCmd, MOTORS, MotorCmd};
pub use low_state::{ImuState, LOW_STATE_C_SIZE, LOW_STATE_TYPE, LowState, MotorState};
