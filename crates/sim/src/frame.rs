//! What one simulation step produces.

use std::time::Duration;

use crate::camera::{CameraPose, PixelPoint};
use crate::head::HeadPose;
use crate::labels::LabelImage;
use crate::render::RgbImage;

/// One gaze sample in the ego image.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GazeSample {
    /// The gaze point in ego-image pixels.
    pub point: PixelPoint,
    /// Tracker confidence in [0, 1] (lower during saccades).
    pub confidence: f32,
    /// Whether the sample was taken during a saccade.
    pub in_saccade: bool,
}

/// A keyword heard during the step.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TriggerEvent {
    /// The keyword, e.g. `handover`.
    pub keyword: String,
    /// The target slot it addresses (0 = object to manipulate, 1 = placement target, …).
    pub slot: u8,
    /// When it was heard, ns on the episode clock of [`SimFrame::t_ns`].
    pub t_ns: u64,
    /// Ground truth: the scripted gaze target (`object` or `object/part`) at that time.
    pub target: Option<String>,
}

/// Wall-clock time spent rendering each image of one step.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct RenderTimings {
    pub ego_rgb: Duration,
    pub ego_labels: Duration,
    pub robot_rgb: Duration,
    pub robot_labels: Duration,
}

/// Everything one step produces.
#[derive(Debug, Clone, PartialEq)]
pub struct SimFrame {
    /// Step counter since load (keeps counting across restarts).
    pub seq: u64,
    /// Capture time in ns (monotonic across restarts; 0 at the first step).
    pub t_ns: u64,
    /// Episode index (0, then +1 per [`SimScene::restart`]).
    pub episode: u64,
    /// The ego (human head) camera image.
    pub ego_rgb: RgbImage,
    /// The robot head camera image.
    pub robot_rgb: RgbImage,
    /// Ground-truth labels of the ego image (when `render.ego_labels`).
    pub ego_labels: Option<LabelImage>,
    /// Ground-truth labels of the robot image (when `render.robot_labels`).
    pub robot_labels: Option<LabelImage>,
    /// The gaze point, or `None` when the fixated target is occluded or outside the ego image.
    pub gaze: Option<GazeSample>,
    /// Ground truth: the scripted target being looked at (`None` between targets).
    pub gaze_target: Option<String>,
    /// Keywords heard since the previous step.
    pub triggers: Vec<TriggerEvent>,
    /// The head (ego camera body) pose.
    pub head: HeadPose,
    /// Ego camera pose in the world.
    pub ego_camera: CameraPose,
    /// Robot camera pose in the world.
    pub robot_camera: CameraPose,
    /// The ego camera's pinhole model and gravity in its frame (what grounding may know).
    pub ego_geometry: gaze2act_messages::CameraGeometry,
    /// The robot camera's.
    pub robot_geometry: gaze2act_messages::CameraGeometry,
    /// Render times of this step.
    pub timings: RenderTimings,
}
