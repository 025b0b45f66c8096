//! The one error type of the sim crate.

use std::path::PathBuf;

/// What went wrong while loading or stepping a simulated scene.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// The scene YAML could not be read.
    #[error("cannot read scene config {path}: {source}")]
    ReadConfig {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },

    /// The scene YAML does not parse into a [`crate::SceneConfig`] (unknown key, wrong type, …).
    #[error("bad scene config{}: {message}", origin.as_ref().map(|p| format!(" {}", p.display())).unwrap_or_default())]
    ParseConfig {
        origin: Option<PathBuf>,
        message: String,
    },

    /// The config parses but a value is out of range or inconsistent.
    #[error("invalid scene config: {field}: {reason}")]
    InvalidConfig { field: String, reason: String },

    /// `g1: required` but the G1 MJCF was not found at any of the tried locations.
    #[error(
        "Unitree G1 model not found: {path} (tried {}); set `g1_model:` in the scene YAML or `g1: auto`/`off`",
        tried.iter().map(|p| p.display().to_string()).collect::<Vec<_>>().join(", ")
    )]
    MissingModel { path: PathBuf, tried: Vec<PathBuf> },

    /// A file of the G1 model could not be read or the combined scene could not be written.
    #[error("{what} {path}: {source}")]
    Io {
        what: &'static str,
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },

    /// MuJoCo rejected the generated scene MJCF.
    #[error("MuJoCo could not compile the {variant} scene: {message}")]
    Compile {
        variant: &'static str,
        message: String,
    },

    /// The scene lacks a body, camera or joint the simulation needs.
    #[error("the compiled scene has no {kind} named `{name}`")]
    MissingElement { kind: &'static str, name: String },

    /// The offscreen renderer could not be created or failed to draw.
    #[error(
        "offscreen rendering failed for the {camera} camera: {message}. MuJoCo renders through EGL: \
         install Mesa EGL (`apt-get install libegl1 libegl-mesa0 libgl1-mesa-dri`) and set MUJOCO_GL=egl"
    )]
    Renderer {
        camera: &'static str,
        message: String,
    },

    /// The scene has more labelled objects and parts than a mono8 label image can hold.
    #[error("too many labels ({count}); at most 255 objects and parts fit a mono8 label image")]
    TooManyLabels { count: usize },
}
