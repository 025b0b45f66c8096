//! Project Aria glasses on the host side (issue 6).
//!
//! The Aria SDKs are Python-only, so `nodes/aria-capture` (Python) reads the device or a VRS file
//! and sends what it measured: RGB frames in the sensor's orientation, raw eye gaze
//! ([`EyeGaze`]: yaw, pitch, depth in the CPF frame) and the RGB camera's calibration
//! ([`AriaCalibration`]). Everything geometric happens here, in Rust:
//!
//! - [`Fisheye624`]: the RGB camera model (radial θ polynomial, tangential, thin prism), as
//!   projectaria_tools defines it;
//! - [`GazeProjector`]: gaze → point at depth in CPF → `T_device_rgb⁻¹ · T_device_cpf` → sensor
//!   pixel, inside the valid image circle or `None`;
//! - [`View`]: the sensor orientation or the upright one (Aria's RGB sensor is mounted rotated
//!   90°), applied to frames and to gaze pixels by the same code, so they cannot disagree;
//! - [`FrameAligner`]: gives each gaze sample the `seq` of the nearest ego frame on the device
//!   clock.

mod align;
mod calibration;
mod error;
mod eye_gaze;
mod fisheye624;
mod projector;
mod view;

pub use align::{Aligned, FrameAligner};
pub use calibration::{AriaCalibration, RgbCamera};
pub use error::AriaError;
pub use eye_gaze::EyeGaze;
pub use fisheye624::{Fisheye624, SensorPixel};
pub use projector::GazeProjector;
pub use view::{Orientation, View};
