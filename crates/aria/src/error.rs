use thiserror::Error;

/// What is wrong with a calibration, a gaze sample or a frame; the text says what to fix.
#[derive(Debug, Error)]
pub enum AriaError {
    #[error("calibration: {0}")]
    Calibration(String),
    #[error("calibration file {path}: {reason}")]
    CalibrationFile { path: String, reason: String },
    #[error("gaze: {0}")]
    Gaze(String),
    #[error("frame: {0}")]
    Frame(String),
}
