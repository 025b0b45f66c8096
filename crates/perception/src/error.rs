//! One error type for the perception library; every variant says what was wrong and with what.

/// Why a perception step refused its input or failed.
#[derive(Debug, thiserror::Error)]
pub enum PerceptionError {
    #[error("{what} is {got}, expected {}×{}", expected.0, expected.1)]
    MaskSize {
        what: &'static str,
        expected: (u32, u32),
        got: String,
    },
    #[error("{what} image is empty ({width}×{height})")]
    EmptyImage {
        what: &'static str,
        width: u32,
        height: u32,
    },
    #[error("gaze point ({u}, {v}) is not inside the {width}×{height} ego image")]
    GazeOutside {
        u: f32,
        v: f32,
        width: u32,
        height: u32,
    },
    #[error(
        "slot {slot}: mask is {}×{} but the image is {}×{}; a prompt mask must have the size of \
         the frame it is drawn on (use the mask computed for this frame, or resize it)",
        mask.0, mask.1, image.0, image.1
    )]
    PromptMaskSize {
        slot: u8,
        mask: (u32, u32),
        image: (u32, u32),
    },
    #[error("{what}: {reason}")]
    Invalid { what: &'static str, reason: String },
    #[error("config: {0}")]
    Config(String),
    #[error("backend `{backend}`: {reason}")]
    Backend { backend: String, reason: String },
}

impl PerceptionError {
    /// A learned backend's error (crates/vision-models), named by the backend.
    pub fn backend(backend: &str, e: gaze2act_vision_models::VisionError) -> Self {
        Self::Backend {
            backend: backend.to_owned(),
            reason: e.to_string(),
        }
    }
}
