//! Perception for gaze2act (paper §3.2–3.3): ground a first-person gaze point in the robot's camera
//! view, follow the chosen mask through robot frames, and draw the visual prompt onto the frame.
//!
//! No dora here: the `grounding`, `mask-tracker` and `prompt-renderer` nodes and the `gaze2act`
//! CLI share these functions.

mod error;
mod mask;
mod prompt;

pub use error::PerceptionError;
pub use mask::Mask;
pub use prompt::{
    ColourMap, ContourPlacement, HeatmapStatus, PromptConfig, PromptMode, RenderStats, SlotOutcome,
    SlotPrompt, render_prompts,
};
