//! The simulated gaze2act scene on MuJoCo: a table with look-alikes of the paper's
//! objects, a human's head-mounted ego camera that moves and gazes by script, and the Unitree G1's
//! head camera — with exact ground-truth masks per object and part for both views.
//!
//! It knows nothing of dora; the `sim-scene` node wraps it.
//!
//! - The scene is the project's MJCF (`assets/scene.xml` + `assets/objects/<kind>.xml`), filled from
//!   a YAML script ([`SceneConfig`]): which objects stand where in which colours, what the human
//!   looks at when, and when a keyword is heard.
//! - Unitree's G1 MJCF (path from the config, read-only) is attached with its base welded and its
//!   arms held reaching toward the table; without it the robot camera sits on a fixed mount at the
//!   same head pose.
//! - Ground truth comes from a second, flat-coloured render of the same scene decoded into label
//!   ids ([`LabelImage`], [`LabelTable`]: `table`, `<object>`, `<object>/<part>`, `g1/<limb>`).
//! - The gaze ([`GazeSample`]) is the ego projection of the target geom's centre with fixation
//!   jitter, drift and saccades; it is `None` while the target is occluded (ray cast).
//! - [`G1Physics`] is the G1 alone (welded base, no scene), its 29 motors in Unitree's order
//!   under Unitree's PD law: the physics of the simulated robot (`g1-sim`).
//! - Everything random comes from a ChaCha RNG seeded by `seed`: the same script and seed give
//!   identical frames.
//!
//! ```no_run
//! use gaze2act_sim::{SceneConfig, SimScene};
//!
//! let config = SceneConfig::from_yaml_file("configs/sim/scene-default.yml")?;
//! let mut scene = SimScene::load(&config)?;
//! while !scene.is_finished() {
//!     let frame = scene.step()?;
//!     if let Some(gaze) = frame.gaze {
//!         println!("t={} ns gaze=({:.1}, {:.1}) on {:?}", frame.t_ns, gaze.point.u, gaze.point.v, frame.gaze_target);
//!     }
//! }
//! # Ok::<(), gaze2act_sim::SimError>(())
//! ```

mod assemble;
mod camera;
mod config;
mod error;
mod frame;
mod g1_physics;
mod gaze;
mod head;
mod labels;
mod mjcf;
mod objects;
mod render;
mod robot;
mod scene;

pub use camera::{CameraPose, PinholeIntrinsics, PixelPoint};
pub use config::{
    EgoCameraConfig, FrameEncoding, G1Mode, GazeModelConfig, GazeTargetConfig, HeadConfig,
    MAX_EGO_SIDE, ObjectConfig, OutputConfig, Pattern, RenderConfig, RobotCameraConfig,
    RobotConfig, SceneConfig, TABLE_TOP_Z, TriggerConfig,
};
pub use error::SimError;
pub use frame::{GazeSample, RenderTimings, SimFrame, TriggerEvent};
pub use g1_physics::{
    G1_JOINT_NAMES, G1_MOTORS, G1Physics, HAND_POINT_OFFSET_M, JointCommand, JointMeasurement,
};
pub use head::HeadPose;
pub use labels::{BACKGROUND, LabelImage, LabelTable, label_colour};
pub use objects::ObjectKind;
pub use render::RgbImage;
pub use robot::{G1_FILE_PELVIS_Z, G1_PREFIX};
pub use scene::SimScene;
