//! The message contracts of gaze2act.
//!
//! Every topic that crosses a dora edge has a typed value here with an Arrow + dora-metadata
//! encoding that follows the dora node-hub conventions (so hub viewers can read our images):
//!
//! | type | Arrow payload | metadata parameters |
//! |---|---|---|
//! | [`Image`] | `UInt8` row-major HWC (or JPEG bytes) | `encoding`, `width`, `height`, `frame_id`, `stamp_ns`, `seq`; `camera_focal_px`, `camera_principal_px`, `camera_gravity` (together, or none: [`CameraGeometry`]) |
//! | [`DepthImage`] | `UInt16` row-major H×W sensor units (0 = none) | `encoding` (`mono16`), `width`, `height`, `depth_scale_m`, `frame_id`, `stamp_ns`, `seq` |
//! | [`Gaze`] | `Float32 [u, v]`, ego-image pixels | `stamp_ns`, `confidence`?, `ego_seq`?, `frame_id`? |
//! | [`Trigger`] | `Utf8 [keyword]` | `slot`, `stamp_ns` |
//! | [`Targets`] | `Struct`, one row per slot (RLE masks) | `stamp_ns`, `frame_seq`? |
//! | [`ActionChunk`] | `Float32` H×D row-major | `horizon`, `joint_groups`, `group_dims`, `joint_lower`, `joint_upper`, `dt`, `stamp_ns` |
//! | [`RobotState`] | `Float32` positions then velocities (2×D) | `joint_groups`, `group_dims`, `stamp_ns` |
//!
//! Decoders never panic: each check failure is a [`DecodeError`] naming the topic and the field,
//! so that a node can log it, drop that one message and keep running.
//!
//! ```
//! use gaze2act_messages::{Gaze, Message, PixelPoint};
//!
//! let gaze = Gaze { point: PixelPoint::new(320.5, 240.0), stamp_ns: 7, confidence: Some(0.9), ego_seq: Some(3), frame_id: Some("aria/camera-rgb".into()) };
//! let encoded = gaze.encode()?;
//! let back = Gaze::decode("aria/gaze", encoded.array.as_ref(), &encoded.parameters)?;
//! assert_eq!(back, gaze);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

mod action;
pub mod clock;
mod depth;
mod error;
mod frame;
mod gaze;
mod geometry;
mod joints;
mod params;
mod rle;
mod robot_state;
mod targets;
mod trigger;
pub mod yaml;

pub use action::ActionChunk;
pub use depth::DepthImage;
pub use dora_message::metadata::{MetadataParameters, Parameter};
pub use error::{DecodeError, EncodeError};
pub use frame::{Image, ImageEncoding};
pub use gaze::Gaze;
pub use geometry::{CameraGeometry, PixelBox, PixelPoint};
/// The `image` crate, re-exported so that users of [`Image::to_rgb8`] name the same version.
pub use image as image_crate;
pub use joints::{JointGroup, JointLayout};
pub use params::{Fields, ParamsBuilder};
pub use rle::RleMask;
pub use robot_state::RobotState;
pub use targets::{Target, TargetStatus, Targets};
pub use trigger::Trigger;

use arrow::array::{Array, ArrayRef};

/// A message ready to be sent on a dora output: the Arrow payload and its metadata parameters.
#[derive(Debug, Clone)]
pub struct Encoded {
    pub array: ArrayRef,
    pub parameters: MetadataParameters,
}

/// The text of an `instruction` message: one non-null UTF-8 string (`Utf8 [text]`).
pub fn instruction_text(array: &dyn Array) -> Option<&str> {
    let strings = array.as_any().downcast_ref::<arrow::array::StringArray>()?;
    (strings.len() == 1 && strings.is_valid(0)).then(|| strings.value(0))
}

/// A typed message with its Arrow + dora-metadata wire form.
pub trait Message: Sized {
    /// Encodes the value; fails only for values that break the contract (e.g. NaN coordinates).
    fn encode(&self) -> Result<Encoded, EncodeError>;

    /// Decodes and validates a received payload. `topic` names the input in errors.
    fn decode(
        topic: &str,
        array: &dyn Array,
        parameters: &MetadataParameters,
    ) -> Result<Self, DecodeError>;
}
