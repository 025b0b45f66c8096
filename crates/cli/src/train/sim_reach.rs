//! The simulated ambiguous-target task (`dataset.source: sim_reach`): two identical objects on
//! the table, one instruction for both, and only the gaze says which one to reach for.
//!
//! Each episode is one MuJoCo scene (`gaze2act-sim`): the look-alikes at random places, the
//! G1's arms at a jittered held posture. The robot camera's frame gets the visual prompt of the
//! gazed object's ground-truth mask (as the prompt renderer draws it live), the target slot is
//! that mask's box and centre, the state is the arm posture, and the expert's action chunk is a
//! minimum-jerk reach of the arm on the target's side toward it, closing that hand at the end.
//! The expert is a joint-space reach map (azimuth and distance of the target from the shoulder
//! to shoulder and elbow angles), not inverse kinematics: what the task asks of a policy is to
//! pick the posture of the gazed object rather than of its twin.

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use gaze2act_perception::{Mask, PromptConfig, PromptMode, SlotPrompt, render_prompts};
use gaze2act_policy::{Demonstration, Observation, TargetView};
use gaze2act_sim::{
    EgoCameraConfig, G1Mode, GazeTargetConfig, ObjectConfig, ObjectKind, OutputConfig, Pattern,
    RenderConfig, RobotCameraConfig, RobotConfig, SceneConfig, SimScene,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// GR00T's G1 joint order: both arms (7 each), then both Dex3 hands (7 each).
const ARM_JOINTS: [&str; 7] = [
    "shoulder_pitch",
    "shoulder_roll",
    "shoulder_yaw",
    "elbow",
    "wrist_roll",
    "wrist_pitch",
    "wrist_yaw",
];
pub const JOINTS: usize = 28;
/// Index of each group's first joint in the 28-vector.
const LEFT_ARM: usize = 0;
const RIGHT_ARM: usize = 7;
const LEFT_HAND: usize = 14;
const RIGHT_HAND: usize = 21;
/// The hand's grasp posture (Dex3 thumb 0-2, middle 0-1, index 0-1), radians, left hand; the
/// right hand mirrors the signs.
const GRASP: [f32; 7] = [0.0, 0.6, 0.9, -0.9, -1.0, -0.9, -1.0];

/// `dataset:` settings of the task; every key optional.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SimReachConfig {
    /// Training episodes (one demonstration each).
    pub episodes: usize,
    /// Held-out episodes the trained policy is scored on.
    pub eval_episodes: usize,
    pub seed: u64,
    /// The look-alikes' model and surface (both identical).
    pub kind: ObjectKind,
    pub pattern: Pattern,
    /// The prompt drawn on the robot frame: `contour`, `heatmap`, `contour+heatmap`, `none`.
    pub prompt: PromptMode,
    /// The instruction of every episode: the same for both objects, as in the paper's
    /// ambiguous tasks.
    pub instruction: String,
    pub robot_camera: CameraSize,
    /// Where the objects stand, world x and y ranges (metres), and how far apart at least.
    pub region_x: [f64; 2],
    pub region_y: [f64; 2],
    pub min_separation_m: f64,
    /// ± jitter of the held arm joints per episode (radians).
    pub state_jitter_rad: f64,
    /// Unitree's G1 MJCF (relative paths as in the scene configs) and whether to use it.
    pub g1_model: PathBuf,
    pub g1: G1Mode,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraSize {
    pub width: u32,
    pub height: u32,
}

impl Default for SimReachConfig {
    fn default() -> Self {
        Self {
            episodes: 96,
            eval_episodes: 32,
            seed: 0,
            kind: ObjectKind::Cup,
            pattern: Pattern::Checker,
            prompt: PromptMode::Contour,
            instruction: "reach for the outlined cup".into(),
            robot_camera: CameraSize {
                width: 160,
                height: 120,
            },
            region_x: [0.45, 0.72],
            region_y: [-0.3, 0.3],
            min_separation_m: 0.14,
            state_jitter_rad: 0.05,
            g1_model: PathBuf::from("../shared/models/unitree_g1/g1_29dof.xml"),
            g1: G1Mode::Auto,
        }
    }
}

/// One episode: the demonstration and, for scoring, the expert's chunk toward each look-alike
/// that was not gazed at.
#[derive(Debug)]
pub struct ReachEpisode {
    pub demo: Demonstration,
    pub decoys: Vec<Vec<f32>>,
}

/// The episodes of a run: training, then held-out.
pub struct ReachEpisodes {
    pub train: Vec<ReachEpisode>,
    pub eval: Vec<ReachEpisode>,
    /// Whether the G1 was in the scenes.
    pub g1: bool,
}

/// Renders every episode in one loaded scene (the twins moved, the arms set, per episode);
/// `progress(done, total)` after each.
pub fn generate(
    config: &SimReachConfig,
    horizon: usize,
    base_dir: Option<PathBuf>,
    mut progress: impl FnMut(usize, usize),
) -> Result<ReachEpisodes> {
    if config.episodes == 0 {
        bail!("dataset.episodes must be at least 1");
    }
    let robot = RobotConfig::default();
    let mut scene = SimScene::load(&scene_config(config, &robot, base_dir))
        .context("loading the task's sim scene")?;
    let g1 = scene.g1_model().is_some();
    let total = config.episodes + config.eval_episodes;
    let mut all = Vec::with_capacity(total);
    for i in 0..total {
        let mut rng = ChaCha8Rng::seed_from_u64(config.seed.wrapping_mul(1_000_003) ^ i as u64);
        let mut last_error = String::new();
        let mut episode = None;
        for _attempt in 0..8 {
            match render_episode(&mut scene, config, &robot, horizon, &mut rng)? {
                Ok(e) => {
                    episode = Some(e);
                    break;
                }
                Err(why) => last_error = why,
            }
        }
        let Some(episode) = episode else {
            bail!(
                "episode {i}: no usable layout in 8 tries ({last_error}): widen dataset.region_x/region_y"
            );
        };
        all.push(episode);
        progress(i + 1, total);
    }
    let eval = all.split_off(config.episodes);
    Ok(ReachEpisodes {
        train: all,
        eval,
        g1,
    })
}

/// The task's scene: the twins (placed per episode), a small ego camera nobody looks through.
fn scene_config(
    config: &SimReachConfig,
    robot: &RobotConfig,
    base_dir: Option<PathBuf>,
) -> SceneConfig {
    let objects: Vec<ObjectConfig> = (0..2)
        .map(|i| ObjectConfig {
            name: twin(i),
            kind: config.kind,
            pos: [config.region_x[0], config.region_y[0] + 0.3 * i as f64],
            z: None,
            yaw_deg: 0.0,
            rgba: None,
            rgba2: None,
            pattern: config.pattern,
        })
        .collect();
    SceneConfig {
        seed: config.seed,
        frame_rate_hz: 10.0,
        duration_s: None,
        g1_model: config.g1_model.clone(),
        g1: config.g1,
        robot: robot.clone(),
        ego_camera: EgoCameraConfig {
            width: 32,
            height: 32,
            ..EgoCameraConfig::default()
        },
        robot_camera: RobotCameraConfig {
            width: config.robot_camera.width,
            height: config.robot_camera.height,
            ..RobotCameraConfig::default()
        },
        render: RenderConfig {
            ego_labels: false,
            robot_labels: true,
            ..RenderConfig::default()
        },
        head: Default::default(),
        gaze: Default::default(),
        objects,
        gaze_targets: vec![GazeTargetConfig {
            target: twin(0),
            start_s: 0.0,
            duration_s: 1.0,
        }],
        triggers: Vec::new(),
        output: OutputConfig::default(),
        base_dir,
    }
}

fn twin(i: usize) -> String {
    format!("twin_{i}")
}

/// One episode, or why its layout was redrawn (the twins too close, the target hidden).
fn render_episode(
    scene: &mut SimScene,
    config: &SimReachConfig,
    robot: &RobotConfig,
    horizon: usize,
    rng: &mut ChaCha8Rng,
) -> Result<Result<ReachEpisode, String>> {
    let mut place = || {
        [
            rng.random_range(config.region_x[0]..=config.region_x[1]),
            rng.random_range(config.region_y[0]..=config.region_y[1]),
        ]
    };
    let positions = [place(), place()];
    let [a, b] = positions;
    if (a[0] - b[0]).hypot(a[1] - b[1]) < config.min_separation_m {
        return Ok(Err("look-alikes too close".into()));
    }
    let target = rng.random_range(0..2usize);
    let state = jittered_state(robot, config.state_jitter_rad, rng);
    for (i, pos) in positions.iter().enumerate() {
        scene.place_object(&twin(i), *pos, rng.random_range(-30.0..30.0))?;
    }
    if scene.g1_model().is_some() {
        scene.set_robot_joints(&arm_joint_map(&state))?;
    }
    let frame = scene.step().context("rendering the task's sim scene")?;
    let labels = frame
        .robot_labels
        .as_ref()
        .context("the sim rendered no robot labels")?;
    let ids = scene.labels().ids_for(&twin(target));
    let (w, h) = (labels.width, labels.height);
    let inside = labels.mask(&ids);
    let mask = Mask::from_fn(w, h, |x, y| inside[(y * w + x) as usize]);
    let (Some(centre), Some(bbox)) = (mask.centroid(), mask.bbox()) else {
        return Ok(Err("the gazed twin is not in the robot view".into()));
    };
    if mask.area() < 40 {
        return Ok(Err(format!(
            "the gazed twin shows {} px in the robot view",
            mask.area()
        )));
    }
    let rgb = &frame.robot_rgb;
    let mut image = image::RgbImage::from_raw(rgb.width, rgb.height, rgb.data.clone())
        .context("the sim's robot frame has the wrong size")?;
    let prompt = PromptConfig {
        mode: config.prompt,
        ..PromptConfig::default()
    };
    render_prompts(
        &mut image,
        &[SlotPrompt::new(0, &mask, Some(centre))],
        &prompt,
    )?;
    let view = TargetView {
        slot: 0,
        point: [centre.u / w as f32, centre.v / h as f32],
        bbox: [
            bbox.x0 as f32,
            bbox.y0 as f32,
            bbox.x1 as f32,
            bbox.y1 as f32,
        ],
    };
    let chunk = |pos: [f64; 2]| reach_chunk(&state, robot, pos, horizon);
    let observation = Observation::from_rgb(
        image.as_raw(),
        w,
        h,
        config.instruction.clone(),
        state.to_vec(),
        vec![view],
    )?;
    Ok(Ok(ReachEpisode {
        demo: Demonstration {
            observation,
            actions: chunk(positions[target]),
        },
        decoys: vec![chunk(positions[1 - target])],
    }))
}

/// The held posture of [`RobotConfig`] in GR00T's joint order, each arm joint jittered.
pub(crate) fn jittered_state(
    robot: &RobotConfig,
    jitter: f64,
    rng: &mut ChaCha8Rng,
) -> [f32; JOINTS] {
    let mut state = [0f32; JOINTS];
    for (side, start) in [("left", LEFT_ARM), ("right", RIGHT_ARM)] {
        for (j, name) in ARM_JOINTS.iter().enumerate() {
            let held = robot
                .joints
                .get(&format!("{side}_{name}_joint"))
                .copied()
                .unwrap_or(0.0);
            let noise = if jitter > 0.0 {
                rng.random_range(-jitter..=jitter)
            } else {
                0.0
            };
            state[start + j] = (held + noise) as f32;
        }
    }
    state
}

/// The arm joints of a state by G1 joint name (the 29-DoF G1 has no Dex3 hands to set).
pub(crate) fn arm_joint_map(state: &[f32; JOINTS]) -> std::collections::BTreeMap<String, f64> {
    let mut joints = std::collections::BTreeMap::new();
    for (side, start) in [("left", LEFT_ARM), ("right", RIGHT_ARM)] {
        for (j, name) in ARM_JOINTS.iter().enumerate() {
            joints.insert(format!("{side}_{name}_joint"), f64::from(state[start + j]));
        }
    }
    joints
}

/// The expert's goal posture for an object at world `pos`: the arm on its side turns toward
/// it and stretches with its distance; that hand closes.
pub(crate) fn reach_goal(
    state: &[f32; JOINTS],
    robot: &RobotConfig,
    pos: [f64; 2],
) -> [f32; JOINTS] {
    let yaw = robot.yaw_deg.to_radians();
    let (dx, dy) = (pos[0] - robot.pelvis_pos[0], pos[1] - robot.pelvis_pos[1]);
    // The object in the robot frame: x forward, y to the left.
    let (x, y) = (
        dx * yaw.cos() + dy * yaw.sin(),
        -dx * yaw.sin() + dy * yaw.cos(),
    );
    let left = y >= 0.0;
    let sign = if left { 1.0 } else { -1.0 };
    let shoulder_y = 0.15 * sign;
    let azimuth = (y - shoulder_y).atan2(x);
    let reach = ((x.hypot(y - shoulder_y) - 0.35) / 0.45).clamp(0.0, 1.0);
    let mut goal = *state;
    let (arm, hand) = if left {
        (LEFT_ARM, LEFT_HAND)
    } else {
        (RIGHT_ARM, RIGHT_HAND)
    };
    goal[arm] = (-0.6 - 0.8 * reach) as f32; // shoulder pitch: forward with distance
    goal[arm + 1] = (0.9 * azimuth + 0.1 * sign) as f32; // shoulder roll: toward the side
    goal[arm + 2] = (0.4 * azimuth) as f32; // shoulder yaw
    goal[arm + 3] = (1.1 - 0.8 * reach) as f32; // elbow: straighter further out
    goal[arm + 5] = (-0.2 + 0.3 * reach) as f32; // wrist pitch: level the hand
    for (j, g) in GRASP.iter().enumerate() {
        goal[hand + j] = g * sign as f32;
    }
    goal
}

/// H steps from `state` to the goal: minimum-jerk for the arm, the hand closing over the last
/// third.
pub fn reach_chunk(
    state: &[f32; JOINTS],
    robot: &RobotConfig,
    pos: [f64; 2],
    horizon: usize,
) -> Vec<f32> {
    let goal = reach_goal(state, robot, pos);
    let mut chunk = Vec::with_capacity(horizon * JOINTS);
    for t in 0..horizon {
        let tau = (t + 1) as f32 / horizon as f32;
        let arm = tau * tau * tau * (10.0 - 15.0 * tau + 6.0 * tau * tau);
        let grip = ((tau - 2.0 / 3.0) * 3.0).clamp(0.0, 1.0);
        for j in 0..JOINTS {
            let s = if j >= LEFT_HAND { grip } else { arm };
            chunk.push(state[j] + s * (goal[j] - state[j]));
        }
    }
    chunk
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_expert_reaches_with_the_arm_on_the_targets_side() {
        let robot = RobotConfig::default();
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let state = jittered_state(&robot, 0.0, &mut rng);
        assert!((f64::from(state[LEFT_ARM]) + 0.45).abs() < 1e-6);
        let left = reach_chunk(&state, &robot, [0.6, 0.25], 10);
        let right = reach_chunk(&state, &robot, [0.6, -0.25], 10);
        let last = |c: &[f32]| c[9 * JOINTS..].to_vec();
        let (l, r) = (last(&left), last(&right));
        // The left reach moves the left arm and closes the left hand; the right arm stays.
        assert!((l[LEFT_ARM] - state[LEFT_ARM]).abs() > 0.2);
        assert_eq!(
            &l[RIGHT_ARM..RIGHT_ARM + 7],
            &state[RIGHT_ARM..RIGHT_ARM + 7]
        );
        assert!(l[LEFT_HAND + 2] > 0.5 && l[RIGHT_HAND + 2] == 0.0);
        assert!((r[RIGHT_ARM] - state[RIGHT_ARM]).abs() > 0.2);
        // Smooth: it starts next to the state and ends at the goal.
        assert!((left[LEFT_ARM] - state[LEFT_ARM]).abs() < 0.01);
        let near = reach_chunk(&state, &robot, [0.45, 0.2], 10);
        let far = reach_chunk(&state, &robot, [0.75, 0.2], 10);
        assert!(last(&far)[LEFT_ARM + 3] < last(&near)[LEFT_ARM + 3]);
    }
}
