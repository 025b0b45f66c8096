//! The G1 actuator: action chunks in, Unitree DDS commands out, robot state back.
//!
//! - [`ActuatorConfig`]: `configs/g1-actuator.yml`: the DDS link (domain, network interface,
//!   dry run) and the controller's settings.
//! - [`Link`]: the robot side: Unitree's topics over DDS, or a dry run that logs what it would
//!   send and never writes.
//! - [`control_loop`]: the loop on its own thread at the command rate: it drains the robot's
//!   state into the controller, takes chunks and stop requests from a channel, ticks the
//!   controller and sends its commands. The dora node, `gaze2act g1 play` and
//!   `gaze2act bench g1-stream` all run this one loop.
//! - [`chunks_file`]: the operator's trajectory files for `gaze2act g1 play`.
//! - [`loopback`]: a minimal robot on DDS (lowstate out, arm_sdk recorded) for tests and the
//!   timing bench.

pub mod chunks_file;
mod config;
mod control_loop;
mod link;
pub mod loopback;

pub use config::{ActuatorConfig, ConfigError, DdsConfig};
pub use control_loop::{Command, LoopReport, Update, run as control_loop};
pub use link::{Link, LinkError};
