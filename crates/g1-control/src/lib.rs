//! The G1 arm + Dex3 hand controller: turns policy action chunks into Unitree command streams
//! (`rt/arm_sdk` `LowCmd_`, `rt/dex3/{left,right}/cmd` `HandCmd_`) with the safety a real robot
//! needs: joint limits, velocity limits, weight ramps in and out, and watchdogs on the policy
//! and on the robot's own state.
//!
//! A pure library: no dora, no DDS, no clock. Every method takes `now`, the time since an
//! arbitrary monotonic epoch, so the state machine is tested deterministically; the actuator
//! node supplies the clock ([`Ticker`]) and the transport.
//!
//! ```
//! use std::time::Duration;
//! use gaze2act_g1_control::{ControlConfig, Controller, Phase};
//! use gaze2act_messages::{ActionChunk, JointLayout};
//! use gaze2act_unitree::hg::LowState;
//!
//! let mut ctl = Controller::new(ControlConfig::default())?;
//! let mut state = LowState::default();
//! state.crc = state.compute_crc();
//! ctl.on_lowstate(&state, Duration::ZERO)?;
//! // Both arms to 0.1 rad on every joint (hands are not commanded: no Dex3 pose arrived).
//! let layout = JointLayout::new([("left_arm", 7), ("right_arm", 7)]);
//! let chunk = ActionChunk {
//!     layout, horizon: 1, values: vec![0.1; 14], lower: vec![-3.0; 14], upper: vec![3.0; 14],
//!     dt: 0.05, stamp_ns: 0,
//! };
//! let accepted = ctl.on_chunk(&chunk, Duration::ZERO)?;
//! assert!(accepted.engaged);
//! let tick = ctl.tick(Duration::ZERO);
//! assert_eq!(tick.phase, Phase::RampIn);
//! let cmd = tick.arm_sdk.ok_or("no arm_sdk command")?;
//! assert_eq!(cmd.motor_cmd[29].q, 0.0); // the weight starts at 0
//! assert_eq!(cmd.crc, cmd.compute_crc());
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

mod chunk;
mod config;
mod controller;
mod error;
mod events;
mod joints;
mod limits;
mod ticker;

pub use chunk::Trajectory;
pub use config::{ControlConfig, Gains, GainsConfig, MaxVelocity};
pub use controller::Controller;
pub use error::{ChunkRejected, ConfigError, HandPoseRejected, LowStateRejected};
pub use events::{Accepted, ControlEvent, Phase, RampOutReason, Tick};
pub use joints::{
    ARM_SDK_WEIGHT_SLOT, ArmJointKind, GROUP_DIM, Group, GroupJoints, Side, WAIST_JOINTS,
    WAIST_MOTORS, all_joint_names, arm_joint_kind,
};
pub use limits::{G1_LIMITS, JointRange, Limits, default_limit_table};
pub use ticker::{PeriodStats, Schedule, Ticker};
