//! Perception for gaze2act (paper §3.2–3.3): ground a first-person gaze point in the robot's camera
//! view, follow the chosen mask through robot frames, and draw the visual prompt onto the frame.
//!
//! No dora here: the `grounding`, `mask-tracker` and `prompt-renderer` nodes and the `gaze2act`
//! CLI share these functions.
//!
//! - [`features`]: dense patch features φ behind the [`features::FeatureExtractor`] trait.
//! - [`segment`]: point-prompt and automatic segmentation behind [`segment::Segmenter`].
//! - [`grounding`]: coarse (mask) and fine (point) matching, look-alike tie-break → [`Grounding`].
//! - [`MaskTracker`]: follows each slot's mask and `p_t` through robot frames, holding it
//!   through brief occlusion.
//! - [`fixation`]: the fixation held at a trigger, from recent gaze samples.

mod config;
mod error;
pub mod features;
pub mod fixation;
pub mod grounding;
mod mask;
pub mod matching;
mod prompt;
mod resample;
pub mod segment;
mod tracker;

pub use config::PerceptionConfig;
pub use error::PerceptionError;
pub use grounding::{Cameras, Grounder, Grounding, GroundingConfig, PreparedMatches};
pub use mask::Mask;
pub use prompt::{
    ColourMap, ContourPlacement, HeatmapStatus, PromptConfig, PromptMode, RenderStats, SlotOutcome,
    SlotPrompt, render_prompts,
};
pub use tracker::{MaskTracker, TrackedTarget, TrackerConfig, bilinear, clean_plate};
