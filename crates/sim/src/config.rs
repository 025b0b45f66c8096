//! The scene script: a YAML file deserialised into [`SceneConfig`].
//!
//! Every key is documented on its field; unknown keys are rejected (`deny_unknown_fields`) so a
//! typo fails loudly instead of being ignored. Times are seconds from the episode start, positions
//! metres in the world frame (x from the robot toward the human, z up, table top at z = 0.74).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::error::SimError;
use crate::objects::ObjectKind;

/// Height of the table top in the world frame, metres. Objects stand on it unless `z` is given.
pub const TABLE_TOP_Z: f64 = 0.74;

/// Highest trigger slot (the message contract's limit).
pub const MAX_SLOT: u8 = 15;

/// Largest ego image side (Project Aria's full-resolution RGB is 1408×1408).
pub const MAX_EGO_SIDE: u32 = 1408;

/// A complete simulated episode: scene content, cameras, scripted gaze and triggers.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneConfig {
    /// Seed of the ChaCha RNG behind the gaze noise and the head sway; the same seed and script
    /// give identical frames and gaze.
    #[serde(default = "default_seed")]
    pub seed: u64,
    /// Step rate: every [`crate::SimScene::step`] advances `1 / frame_rate_hz` seconds and renders
    /// one frame per camera.
    #[serde(default = "default_frame_rate_hz")]
    pub frame_rate_hz: f64,
    /// Episode length in seconds. Default: the end of the last gaze target or trigger + 0.5 s.
    #[serde(default)]
    pub duration_s: Option<f64>,
    /// Path of Unitree's `g1_29dof.xml`. Relative paths are looked up against the repository root
    /// (`GAZE2ACT_ROOT`, the ancestors of the config file and of the working directory, and the
    /// root this crate was built in). Unitree's file is read, never copied into the repository.
    #[serde(default = "default_g1_model")]
    pub g1_model: PathBuf,
    /// Whether the G1 stands at the table: `auto` (when `g1_model` exists, else a fixed camera
    /// mount at the same head pose), `required` (missing model is an error) or `off`.
    #[serde(default)]
    pub g1: G1Mode,
    /// Where the robot stands and how it holds its arms.
    #[serde(default)]
    pub robot: RobotConfig,
    /// The human's head-mounted (Aria-like) camera.
    #[serde(default)]
    pub ego_camera: EgoCameraConfig,
    /// The robot's head camera (RealSense-like).
    #[serde(default)]
    pub robot_camera: RobotCameraConfig,
    /// Rendering quality and ground-truth masks.
    #[serde(default)]
    pub render: RenderConfig,
    /// The human's head: rest pose, sway and how it turns toward gaze targets.
    #[serde(default)]
    pub head: HeadConfig,
    /// Eye-movement model: fixation noise, drift and saccades.
    #[serde(default)]
    pub gaze: GazeModelConfig,
    /// The objects on the table (names must be unique).
    pub objects: Vec<ObjectConfig>,
    /// What the human looks at, in time order and without overlap. Outside these intervals the
    /// gaze rests on `head.look_at`. A target switch for dynamic intent steering is a later entry
    /// on another object, followed by a re-trigger of the same slot.
    #[serde(default)]
    pub gaze_targets: Vec<GazeTargetConfig>,
    /// Spoken keyword events (select the currently fixated object for a target slot).
    #[serde(default)]
    pub triggers: Vec<TriggerConfig>,
    /// How the `sim-scene` node encodes and paces its outputs (the library ignores it).
    #[serde(default)]
    pub output: OutputConfig,
    /// Directory of the YAML file this config came from (set by [`SceneConfig::from_yaml_file`]);
    /// used to resolve a relative `g1_model`.
    #[serde(skip)]
    pub base_dir: Option<PathBuf>,
}

/// Whether the Unitree G1 is part of the scene.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum G1Mode {
    /// Use the G1 when `g1_model` exists; otherwise warn and use a fixed camera mount.
    #[default]
    Auto,
    /// Fail to load when `g1_model` does not exist.
    Required,
    /// Never load the G1 (fixed camera mount only).
    Off,
}

/// Pose of the robot base and its held arm posture.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RobotConfig {
    /// Pelvis position in the world, metres (the G1 stands on the floor with its pelvis at
    /// z ≈ 0.793, facing +x toward the table).
    pub pelvis_pos: [f64; 3],
    /// Rotation of the robot about the world z axis, degrees (0 = facing +x).
    pub yaw_deg: f64,
    /// Held joint angles, radians, by G1 joint name without the `g1/` prefix
    /// (e.g. `left_elbow_joint`). Joints not listed stay at 0.
    pub joints: BTreeMap<String, f64>,
}

impl Default for RobotConfig {
    fn default() -> Self {
        let mut joints = BTreeMap::new();
        for (side, sign) in [("left", 1.0), ("right", -1.0)] {
            joints.insert(format!("{side}_shoulder_pitch_joint"), -0.45);
            joints.insert(format!("{side}_shoulder_roll_joint"), 0.22 * sign);
            joints.insert(format!("{side}_shoulder_yaw_joint"), -0.1 * sign);
            joints.insert(format!("{side}_elbow_joint"), 0.55);
            joints.insert(format!("{side}_wrist_pitch_joint"), 0.2);
        }
        Self {
            pelvis_pos: [0.0, 0.0, 0.793],
            yaw_deg: 0.0,
            joints,
        }
    }
}

/// The ego (human, Aria-like) camera: a pinhole on the moving head.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EgoCameraConfig {
    /// Image width, pixels (at most 1408).
    pub width: u32,
    /// Image height, pixels (at most 1408).
    pub height: u32,
    /// Vertical field of view, degrees (Aria's RGB camera is ~110° wide).
    pub fovy_deg: f64,
}

impl Default for EgoCameraConfig {
    fn default() -> Self {
        Self {
            width: 512,
            height: 512,
            fovy_deg: 110.0,
        }
    }
}

/// The robot head camera, fixed at the G1's head (D435-like mount on the torso link).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RobotCameraConfig {
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// Vertical field of view, degrees.
    pub fovy_deg: f64,
    /// Camera position relative to the pelvis in the robot frame (x forward, z up), metres.
    /// Default: the G1's D435 mount on its torso link.
    pub offset: [f64; 3],
    /// Downward pitch of the optical axis from horizontal, degrees.
    pub pitch_deg: f64,
}

impl Default for RobotCameraConfig {
    fn default() -> Self {
        Self {
            width: 640,
            height: 480,
            fovy_deg: 58.0,
            offset: [0.0537, 0.0175, 0.4839],
            pitch_deg: 47.6,
        }
    }
}

/// Offscreen rendering options.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RenderConfig {
    /// Shadows from the key light (costly on CPU rendering).
    pub shadows: bool,
    /// 4× multisampling of the RGB frames (costly on CPU rendering).
    pub multisample: bool,
    /// Render the per-pixel ground-truth label images of the ego view.
    pub ego_labels: bool,
    /// Render the per-pixel ground-truth label images of the robot view.
    pub robot_labels: bool,
}

impl Default for RenderConfig {
    fn default() -> Self {
        Self {
            shadows: false,
            multisample: false,
            ego_labels: true,
            robot_labels: true,
        }
    }
}

/// The human's head (the ego camera's body).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HeadConfig {
    /// Rest position of the ego camera, world metres.
    pub position: [f64; 3],
    /// Point the head faces at rest, world metres; also where the gaze rests between targets.
    pub look_at: [f64; 3],
    /// Amplitude of the slow positional sway, metres.
    pub sway_m: f64,
    /// Amplitude of the slow rotational sway, degrees.
    pub sway_deg: f64,
    /// Fraction of a gaze shift the head follows (0 = eyes only, 1 = head points at the target).
    pub follow_gain: f64,
    /// Time constant of the head turning toward the target, seconds.
    pub follow_tau_s: f64,
}

impl Default for HeadConfig {
    fn default() -> Self {
        Self {
            position: [1.07, 0.05, 1.52],
            look_at: [0.62, 0.0, 0.74],
            sway_m: 0.008,
            sway_deg: 0.8,
            follow_gain: 0.5,
            follow_tau_s: 0.35,
        }
    }
}

/// Eye-movement model. Angles are degrees of visual angle.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GazeModelConfig {
    /// Standard deviation of the per-sample fixation jitter (tracker noise + tremor), degrees.
    pub jitter_deg: f64,
    /// Stationary standard deviation of the slow fixational drift, degrees.
    pub drift_deg: f64,
    /// Correlation time of the drift (Ornstein–Uhlenbeck), seconds.
    pub drift_tau_s: f64,
    /// Shortest saccade, milliseconds.
    pub saccade_min_ms: f64,
    /// Longest saccade, milliseconds.
    pub saccade_max_ms: f64,
    /// Confidence reported during fixations.
    pub fixation_confidence: f32,
    /// Confidence reported while a saccade is in flight.
    pub saccade_confidence: f32,
}

impl Default for GazeModelConfig {
    fn default() -> Self {
        Self {
            jitter_deg: 0.5,
            drift_deg: 0.3,
            drift_tau_s: 1.5,
            saccade_min_ms: 30.0,
            saccade_max_ms: 80.0,
            fixation_confidence: 0.95,
            saccade_confidence: 0.5,
        }
    }
}

/// Surface pattern of an object's main geoms.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Pattern {
    /// Flat `rgba`.
    #[default]
    Plain,
    /// Checkerboard of `rgba` and `rgba2`.
    Checker,
    /// `rgba` speckled with `rgba2` dots.
    Dots,
}

/// One object on the table.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObjectConfig {
    /// Unique name (letters, digits, `_`, `-`); the object's label in the ground truth and the
    /// name gaze targets refer to.
    pub name: String,
    /// Which look-alike model: cup, glass, bottle, bun, croissant, fruit, paper_ball, hammer,
    /// bowl, bin.
    pub kind: ObjectKind,
    /// Position on the table, world x and y metres.
    pub pos: [f64; 2],
    /// Height of the object's base, world metres. Default: the table top.
    #[serde(default)]
    pub z: Option<f64>,
    /// Rotation about the vertical axis, degrees.
    #[serde(default)]
    pub yaw_deg: f64,
    /// Main colour, RGBA in 0..1 (alpha < 1 renders translucent). Default: per kind.
    #[serde(default)]
    pub rgba: Option<[f32; 4]>,
    /// Secondary colour (rim, cap, hammer head, pattern, …). Default: per kind.
    #[serde(default)]
    pub rgba2: Option<[f32; 4]>,
    /// Surface pattern of the main geoms.
    #[serde(default)]
    pub pattern: Pattern,
}

/// One scripted fixation interval.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GazeTargetConfig {
    /// `object` or `object/part` (e.g. `hammer/handle`); the gaze goes to that geom's centre.
    pub target: String,
    /// When the saccade toward the target starts, seconds.
    pub start_s: f64,
    /// How long the target is looked at (saccade included), seconds.
    pub duration_s: f64,
}

/// One spoken keyword.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TriggerConfig {
    /// When the keyword is heard, seconds.
    pub time_s: f64,
    /// The keyword, e.g. `handover`.
    pub keyword: String,
    /// Target slot it addresses: 0 = object to manipulate, 1 = placement target, …
    pub slot: u8,
}

/// Frame encoding of the node's image outputs.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FrameEncoding {
    /// JPEG (small recordings).
    #[default]
    Jpeg,
    /// Raw RGB8.
    Rgb8,
}

/// Options for the `sim-scene` node's outputs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OutputConfig {
    /// `jpeg` or `rgb8` for `ego_image` and `robot_image`.
    pub encoding: FrameEncoding,
    /// JPEG quality 1..=100.
    pub jpeg_quality: u8,
    /// Restart the episode after `duration_s` instead of exiting.
    #[serde(rename = "loop")]
    pub loop_episode: bool,
}

impl Default for OutputConfig {
    fn default() -> Self {
        Self {
            encoding: FrameEncoding::Jpeg,
            jpeg_quality: 85,
            loop_episode: false,
        }
    }
}

fn default_seed() -> u64 {
    7
}

fn default_frame_rate_hz() -> f64 {
    10.0
}

fn default_g1_model() -> PathBuf {
    PathBuf::from("../shared/models/unitree_g1/g1_29dof.xml")
}

impl SceneConfig {
    /// Parses a scene from YAML text (no file: a relative `g1_model` is resolved without the
    /// config's directory). Validates it.
    pub fn from_yaml_str(text: &str) -> Result<Self, SimError> {
        Self::parse(text, None)
    }

    /// Reads, parses and validates a scene YAML file.
    pub fn from_yaml_file(path: impl AsRef<Path>) -> Result<Self, SimError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|source| SimError::ReadConfig {
            path: path.to_owned(),
            source,
        })?;
        Self::parse(&text, Some(path))
    }

    fn parse(text: &str, origin: Option<&Path>) -> Result<Self, SimError> {
        let mut config: SceneConfig =
            serde_yaml::from_str(text).map_err(|e| SimError::ParseConfig {
                origin: origin.map(Path::to_owned),
                message: e.to_string(),
            })?;
        config.base_dir = origin.and_then(Path::parent).map(|dir| {
            if dir.as_os_str().is_empty() {
                PathBuf::from(".")
            } else {
                dir.to_owned()
            }
        });
        config.validate()?;
        Ok(config)
    }

    /// Seconds between two steps.
    pub fn dt_s(&self) -> f64 {
        1.0 / self.frame_rate_hz
    }

    /// The episode length: `duration_s`, or the end of the last scripted event + 0.5 s.
    pub fn episode_duration_s(&self) -> f64 {
        self.duration_s.unwrap_or_else(|| {
            let gaze_end = self.gaze_targets.iter().map(|t| t.start_s + t.duration_s);
            let trigger_end = self.triggers.iter().map(|t| t.time_s);
            gaze_end.chain(trigger_end).fold(0.0, f64::max) + 0.5
        })
    }

    /// Number of steps in one episode.
    pub fn episode_steps(&self) -> u64 {
        (self.episode_duration_s() * self.frame_rate_hz)
            .round()
            .max(1.0) as u64
    }

    /// Checks ranges, names and references; the error names the offending key.
    pub fn validate(&self) -> Result<(), SimError> {
        let invalid = |field: String, reason: &str| {
            Err(SimError::InvalidConfig {
                field,
                reason: reason.to_owned(),
            })
        };
        if !(self.frame_rate_hz.is_finite()
            && self.frame_rate_hz > 0.0
            && self.frame_rate_hz <= 1000.0)
        {
            return invalid("frame_rate_hz".into(), "must be in (0, 1000]");
        }
        if let Some(d) = self.duration_s
            && !(d.is_finite() && d > 0.0)
        {
            return invalid("duration_s".into(), "must be a positive number of seconds");
        }
        check_camera(
            "ego_camera",
            self.ego_camera.width,
            self.ego_camera.height,
            self.ego_camera.fovy_deg,
        )?;
        if self.ego_camera.width > MAX_EGO_SIDE || self.ego_camera.height > MAX_EGO_SIDE {
            return invalid("ego_camera".into(), "width and height must be at most 1408");
        }
        let rc = &self.robot_camera;
        check_camera("robot_camera", rc.width, rc.height, rc.fovy_deg)?;
        if !(0.0..=90.0).contains(&rc.pitch_deg) {
            return invalid("robot_camera.pitch_deg".into(), "must be in [0, 90]");
        }
        let g = &self.gaze;
        for (name, value) in [("jitter_deg", g.jitter_deg), ("drift_deg", g.drift_deg)] {
            if !(value.is_finite() && (0.0..=10.0).contains(&value)) {
                return invalid(format!("gaze.{name}"), "must be in [0, 10] degrees");
            }
        }
        if !(g.drift_tau_s.is_finite() && g.drift_tau_s > 0.0) {
            return invalid("gaze.drift_tau_s".into(), "must be positive");
        }
        if !(g.saccade_min_ms > 0.0
            && g.saccade_min_ms <= g.saccade_max_ms
            && g.saccade_max_ms <= 500.0)
        {
            return invalid(
                "gaze.saccade_min_ms".into(),
                "need 0 < saccade_min_ms <= saccade_max_ms <= 500",
            );
        }
        let h = &self.head;
        let head_ok = (0.0..=1.0).contains(&h.follow_gain)
            && h.follow_tau_s.is_finite()
            && h.follow_tau_s > 0.0;
        if !head_ok {
            return invalid(
                "head".into(),
                "follow_gain must be in [0, 1] and follow_tau_s positive",
            );
        }
        if !(1..=100).contains(&self.output.jpeg_quality) {
            return invalid("output.jpeg_quality".into(), "must be in 1..=100");
        }
        self.validate_objects()?;
        self.validate_script()
    }

    fn validate_objects(&self) -> Result<(), SimError> {
        let mut seen = std::collections::BTreeSet::new();
        for (i, object) in self.objects.iter().enumerate() {
            let field = format!("objects[{i}].name");
            let valid_chars = object
                .name
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-');
            if object.name.is_empty()
                || !valid_chars
                || object.name.starts_with("g1")
                || object.name == "table"
            {
                return Err(SimError::InvalidConfig {
                    field,
                    reason: format!(
                        "`{}`: use letters, digits, `_` or `-` (not `table` or a `g1` prefix)",
                        object.name
                    ),
                });
            }
            if !seen.insert(object.name.as_str()) {
                return Err(SimError::InvalidConfig {
                    field,
                    reason: format!("duplicate name `{}`", object.name),
                });
            }
            let colours = [object.rgba, object.rgba2].into_iter().flatten().flatten();
            if object
                .pos
                .iter()
                .chain(object.z.iter())
                .any(|v| !v.is_finite())
                || colours.clone().any(|c| !(0.0..=1.0).contains(&c))
            {
                return Err(SimError::InvalidConfig {
                    field: format!("objects[{i}]"),
                    reason: "positions must be finite and colours in [0, 1]".into(),
                });
            }
        }
        Ok(())
    }

    fn validate_script(&self) -> Result<(), SimError> {
        let mut previous_end = f64::NEG_INFINITY;
        for (i, target) in self.gaze_targets.iter().enumerate() {
            let field = format!("gaze_targets[{i}]");
            if !(target.start_s.is_finite() && target.start_s >= 0.0 && target.duration_s > 0.0) {
                return Err(SimError::InvalidConfig {
                    field,
                    reason: "need start_s >= 0 and duration_s > 0".into(),
                });
            }
            if target.start_s < previous_end - 1e-9 {
                return Err(SimError::InvalidConfig {
                    field,
                    reason: "targets must be in time order and must not overlap".into(),
                });
            }
            previous_end = target.start_s + target.duration_s;
            self.check_target_name(&target.target)
                .map_err(|reason| SimError::InvalidConfig {
                    field: format!("gaze_targets[{i}].target"),
                    reason,
                })?;
        }
        for (i, trigger) in self.triggers.iter().enumerate() {
            if !(trigger.time_s.is_finite() && trigger.time_s >= 0.0)
                || trigger.keyword.trim().is_empty()
                || trigger.slot > MAX_SLOT
            {
                return Err(SimError::InvalidConfig {
                    field: format!("triggers[{i}]"),
                    reason: format!("need time_s >= 0, a non-empty keyword and slot <= {MAX_SLOT}"),
                });
            }
        }
        Ok(())
    }

    /// Checks that `object` or `object/part` names an object of the scene and a part of its kind.
    fn check_target_name(&self, target: &str) -> Result<(), String> {
        let (object_name, part) = match target.split_once('/') {
            Some((object, part)) => (object, Some(part)),
            None => (target, None),
        };
        let object = self
            .objects
            .iter()
            .find(|o| o.name == object_name)
            .ok_or_else(|| format!("`{target}`: no object named `{object_name}`"))?;
        if let Some(part) = part
            && !object.kind.parts().contains(&part)
        {
            return Err(format!(
                "`{target}`: a {} has the parts {:?}",
                object.kind.as_str(),
                object.kind.parts()
            ));
        }
        Ok(())
    }
}

fn check_camera(field: &str, width: u32, height: u32, fovy_deg: f64) -> Result<(), SimError> {
    if !(16..=4096).contains(&width) || !(16..=4096).contains(&height) {
        return Err(SimError::InvalidConfig {
            field: field.to_owned(),
            reason: format!("image size {width}x{height} out of range (16..=4096)"),
        });
    }
    if !(fovy_deg.is_finite() && fovy_deg > 1.0 && fovy_deg < 170.0) {
        return Err(SimError::InvalidConfig {
            field: format!("{field}.fovy_deg"),
            reason: "must be in (1, 170) degrees".into(),
        });
    }
    Ok(())
}
