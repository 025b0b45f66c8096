//! The segmenter's training scenes: rendered by `gaze2act-sim` from a scene suite, each with
//! the G1's arms in a random posture (often reaching toward, over or onto an object), saved as
//! both views' RGB and ground-truth label images.
//!
//! Layout of `DIR/data/`: `manifest.json` ([`Manifest`]) and one folder per scene,
//! `scene-NNNNN/`, holding `labels.json` (label names by id) and per frame `fK-ego.png`,
//! `fK-ego-labels.png`, `fK-robot.png`, `fK-robot-labels.png` (labels: 8-bit ids).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, bail, ensure};
use gaze2act_sim::{LabelImage, ObjectConfig, RobotConfig, SimScene};
use image::GrayImage;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::eval::generate::scene_config;
use crate::eval::suite::{SampledCase, Suite};
use crate::train::sim_reach::{JOINTS, arm_joint_map, jittered_state, reach_goal};

/// `data:` of the segmenter's training config.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DataConfig {
    /// The scene suite (configs/train/segmenter-scenes.yml); relative to the config's folder's
    /// repository root, like the eval suites' paths.
    pub scenes: PathBuf,
    /// How many scenes to render (scene k is case k of the suite's round-robin order).
    pub count: usize,
    /// Frames rendered per loaded scene, each with its own arm posture (the head moves on).
    pub frames_per_scene: usize,
    /// Chance that an arm reaches toward a random object rather than holding its posture.
    pub reach_probability: f64,
    /// Fraction of the way to the reach posture, drawn uniformly in this range (above 1: past
    /// the object, so the hand lands on or in front of it).
    pub reach_fraction: [f64; 2],
    /// ± uniform noise on every arm joint, radians.
    pub joint_jitter_rad: f64,
    /// Every n-th scene is held out for the report's IoU (never trained on).
    pub held_out_every: usize,
}

/// What `DIR/data/manifest.json` records: the config it was made with and each scene.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Manifest {
    pub config: DataConfig,
    pub scenes: Vec<SceneRecord>,
    pub seconds: f64,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct SceneRecord {
    /// Folder under `data/`.
    pub dir: String,
    /// The suite group's category.
    pub category: String,
    pub frames: usize,
    pub held_out: bool,
}

/// One rendered view of a frame: the image and its label ids.
pub struct LabelledView {
    pub rgb: image::RgbImage,
    pub labels: GrayImage,
}

/// Renders the scenes `data` asks for into `dir`, or reuses them when `dir/manifest.json` was
/// made with the same settings (then nothing is rendered).
pub fn render_dataset(data: &DataConfig, suite_path: &Path, dir: &Path) -> Result<Manifest> {
    let manifest_path = dir.join("manifest.json");
    if let Ok(text) = std::fs::read_to_string(&manifest_path) {
        match serde_json::from_str::<Manifest>(&text) {
            Ok(m) if m.config == *data => {
                eprintln!(
                    "[data] reusing {} scenes in {}",
                    m.scenes.len(),
                    dir.display()
                );
                return Ok(m);
            }
            _ => eprintln!(
                "[data] {} is stale: rendering again",
                manifest_path.display()
            ),
        }
    }
    ensure!(data.count > 0, "data.count must be positive");
    ensure!(
        data.frames_per_scene > 0,
        "data.frames_per_scene must be positive"
    );
    ensure!(
        data.held_out_every >= 2,
        "data.held_out_every must be at least 2"
    );
    let suite = Suite::from_file(suite_path)?;
    let base_dir = suite_path
        .parent()
        .map(|d| std::fs::canonicalize(d).unwrap_or_else(|_| d.to_owned()));
    let order = round_robin(&suite, data.count);
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let started = Instant::now();
    let mut scenes = Vec::with_capacity(order.len());
    for (k, &(g, i)) in order.iter().enumerate() {
        let group = &suite.groups[g];
        let (sampled, mut rng) = sample_scene(&suite, g, i)
            .with_context(|| format!("scene {k}: {}", suite_path.display()))?;
        let name = format!("scene-{k:05}");
        let scene_dir = dir.join(&name);
        let held_out = k % data.held_out_every == data.held_out_every - 1;
        if is_complete(&scene_dir, data.frames_per_scene) {
            // Rendered by an interrupted run with the same settings (scenes are deterministic).
            scenes.push(SceneRecord {
                dir: name,
                category: group.category.clone(),
                frames: data.frames_per_scene,
                held_out,
            });
            continue;
        }
        let mut config = scene_config(&suite, group, &sampled, base_dir.clone());
        // One frame per step; the head keeps turning toward the gazed object meanwhile.
        config.duration_s = Some((data.frames_per_scene as f64 + 0.5) / config.frame_rate_hz);
        let mut scene =
            SimScene::load(&config).with_context(|| format!("scene {k}: loading the sim"))?;
        std::fs::create_dir_all(&scene_dir)?;
        let positions: Vec<[f64; 2]> = sampled.objects.iter().map(|o| o.pos).collect();
        let mut frames = 0;
        for f in 0..data.frames_per_scene {
            if scene.g1_model().is_some() {
                let joints = arm_posture(data, &config.robot, &positions, &mut rng);
                scene.set_robot_joints(&joints)?;
            }
            let frame = scene.step().context("stepping the sim")?;
            let (Some(ego_labels), Some(robot_labels)) = (&frame.ego_labels, &frame.robot_labels)
            else {
                bail!("the sim rendered no label images (render.*_labels are off)");
            };
            for (view, rgb, labels) in [
                ("ego", &frame.ego_rgb, ego_labels),
                ("robot", &frame.robot_rgb, robot_labels),
            ] {
                rgb.save_png(scene_dir.join(format!("f{f}-{view}.png")))?;
                label_png(labels)?.save(scene_dir.join(format!("f{f}-{view}-labels.png")))?;
            }
            frames += 1;
        }
        std::fs::write(
            scene_dir.join("labels.json"),
            serde_json::to_string(scene.labels().names())?,
        )?;
        scenes.push(SceneRecord {
            dir: name,
            category: group.category.clone(),
            frames,
            held_out,
        });
        if (k + 1) % 25 == 0 || k + 1 == order.len() {
            eprintln!(
                "[data] {}/{} scenes, {:.2} s per scene",
                k + 1,
                order.len(),
                started.elapsed().as_secs_f64() / (k + 1) as f64
            );
        }
    }
    let manifest = Manifest {
        config: data.clone(),
        scenes,
        seconds: started.elapsed().as_secs_f64(),
    };
    std::fs::write(&manifest_path, serde_json::to_string_pretty(&manifest)?)?;
    Ok(manifest)
}

/// Whether a scene folder is complete: `labels.json` is written after every frame, so a scene
/// an interrupted run left half-done is rendered again.
fn is_complete(dir: &Path, frames: usize) -> bool {
    dir.join("labels.json").is_file()
        && (0..frames).all(|f| {
            ["ego", "ego-labels", "robot", "robot-labels"]
                .iter()
                .all(|v| dir.join(format!("f{f}-{v}.png")).is_file())
        })
}

/// Case `i` of group `g` (the same draw every time), and the RNG after it (which the frames'
/// arm postures continue).
fn sample_scene(suite: &Suite, g: usize, i: usize) -> Result<(SampledCase, ChaCha8Rng)> {
    let group = &suite.groups[g];
    let mut rng = suite.case_rng(g, i);
    match (0..25).find_map(|_| suite.sample(group, i, &mut rng)) {
        Some(sampled) => Ok((sampled, rng)),
        None => bail!(
            "{}: no layout without overlaps; widen `table`",
            group.category
        ),
    }
}

/// The objects of every scene of a dataset rendered from `suite` (drawn again: the sampling is
/// deterministic), by scene index.
pub fn scene_objects(suite: &Suite, count: usize) -> Result<Vec<Vec<ObjectConfig>>> {
    round_robin(suite, count)
        .into_iter()
        .map(|(g, i)| Ok(sample_scene(suite, g, i)?.0.objects))
        .collect()
}

/// The first `count` cases of the suite, round-robin over its groups (weighted by their
/// `cases`), cycling when `count` exceeds the suite.
fn round_robin(suite: &Suite, count: usize) -> Vec<(usize, usize)> {
    let total = suite.case_count().max(1);
    let longest = suite.groups.iter().map(|g| g.cases).max().unwrap_or(0);
    let mut one_pass = Vec::with_capacity(total);
    for i in 0..longest {
        for (g, group) in suite.groups.iter().enumerate() {
            if i < group.cases {
                one_pass.push((g, i));
            }
        }
    }
    (0..count)
        .map(|k| {
            let (g, i) = one_pass[k % one_pass.len()];
            // Later passes draw fresh cases of the same group.
            (g, i + (k / one_pass.len()) * suite.groups[g].cases)
        })
        .collect()
}

/// A random arm posture: each arm holds a jittered posture or reaches part- or past-way toward
/// a random object.
fn arm_posture(
    data: &DataConfig,
    robot: &RobotConfig,
    objects: &[[f64; 2]],
    rng: &mut ChaCha8Rng,
) -> BTreeMap<String, f64> {
    let held = jittered_state(robot, data.joint_jitter_rad, rng);
    let mut state = held;
    if !objects.is_empty() && rng.random_bool(data.reach_probability.clamp(0.0, 1.0)) {
        let target = objects[rng.random_range(0..objects.len())];
        let goal = reach_goal(&held, robot, target);
        let [lo, hi] = data.reach_fraction;
        let tau = if hi > lo {
            rng.random_range(lo..hi)
        } else {
            lo
        };
        for j in 0..JOINTS {
            state[j] = held[j] + tau as f32 * (goal[j] - held[j]);
        }
    }
    arm_joint_map(&state)
}

fn label_png(labels: &LabelImage) -> Result<GrayImage> {
    GrayImage::from_raw(labels.width, labels.height, labels.data.clone())
        .context("label image size does not match its data")
}

/// Reads one saved view back.
pub fn read_view(scene_dir: &Path, frame: usize, view: &str) -> Result<LabelledView> {
    let rgb_path = scene_dir.join(format!("f{frame}-{view}.png"));
    let labels_path = scene_dir.join(format!("f{frame}-{view}-labels.png"));
    let rgb = image::open(&rgb_path)
        .with_context(|| format!("reading {}", rgb_path.display()))?
        .to_rgb8();
    let labels = image::open(&labels_path)
        .with_context(|| format!("reading {}", labels_path.display()))?
        .to_luma8();
    ensure!(
        rgb.dimensions() == labels.dimensions(),
        "{}: {:?} but its labels are {:?}",
        rgb_path.display(),
        rgb.dimensions(),
        labels.dimensions()
    );
    Ok(LabelledView { rgb, labels })
}

/// The label names of a scene, by id.
pub fn read_label_names(scene_dir: &Path) -> Result<Vec<String>> {
    let path = scene_dir.join("labels.json");
    let text =
        std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
    serde_json::from_str(&text).with_context(|| format!("parsing {}", path.display()))
}

/// A seeded RNG for scene `k` of a run (independent of the others).
pub fn scene_rng(seed: u64, k: usize) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(k as u64);
    rng
}
