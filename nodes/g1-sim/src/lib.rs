//! `g1-sim`: Unitree's G1 in MuJoCo speaking Unitree DDS, as Unitree's own simulator
//! (unitree_mujoco) does, so that the actuator's real DDS path runs end to end with no robot.
//!
//! - [`G1Sim`]: the welded-base G1 ([`gaze2act_sim::G1Physics`]) under an
//!   [`OnboardController`] — a model of what the robot's firmware does with `rt/arm_sdk` (blend
//!   into its own posture controller by the weight in motor 29) and `rt/lowcmd` (override while
//!   fresh), dropping commands whose CRC fails — plus two [`Dex3StandIn`] hands (the MJCF has no
//!   hands: first-order servos, not hand physics).
//! - [`run_loop`]: the real-time loop over DDS at `lowstate_hz`, with a callback for the dora
//!   `robot_state` output so it runs in tests without dora. The dora wrapper is `main.rs`.

mod config;
mod dds_loop;
mod hands;
mod robot;
mod sim;

pub use config::{ConfigError, G1SimConfig, OwnGains, PdGains};
pub use dds_loop::{LoopStats, run_loop};
pub use hands::{Dex3StandIn, HandRejection, HandSide, dex3_limits};
pub use robot::{
    ARM_SDK_FIRST_MOTOR, ARM_SDK_WEIGHT_MOTOR, DropCounts, OnboardController, Rejection,
};
pub use sim::{G1Sim, LEFT_ARM_MOTORS, RIGHT_ARM_MOTORS, SimRobotState, keys};
