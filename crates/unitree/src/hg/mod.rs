//! The G1's (`unitree_hg`) low-level messages: the command the arms are driven with
//! (`rt/arm_sdk`, `rt/lowcmd`), the state the robot publishes (`rt/lowstate`), and the Dex3
//! hands' command and state (`rt/dex3/{left,right}/{cmd,state}`).

mod hand_cmd;
mod hand_state;
mod low_cmd;
mod low_state;

pub use hand_cmd::{DEX3_MOTORS, HAND_CMD_TYPE, HandCmd, dex3_mode};
pub use hand_state::{HAND_STATE_TYPE, HandState, PressSensorState};
pub use low_cmd::{LOW_CMD_C_SIZE, LOW_CMD_TYPE, LowCmd, MOTORS, MotorCmd};
pub use low_state::{ImuState, LOW_STATE_C_SIZE, LOW_STATE_TYPE, LowState, MotorState};
