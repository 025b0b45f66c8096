//! `gaze2act eval track`: how well the configured tracker keeps a target's mask through a
//! simulated episode in which the G1's hand reaches onto it.
//!
//! One scene (a scene script, the robot camera at `--size`), the tracker started from the
//! target's ground-truth mask on the first frame, then each frame: the arm on the target's side
//! still for the first tenth, a minimum-jerk reach onto the object (the same goal posture as the
//! reach expert of `train::sim_reach`, stretched `reach` times) over the next half, held in
//! contact to the end. Each frame's tracked mask is scored against the target's visible pixels.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use gaze2act_messages::TargetStatus;
use gaze2act_perception::{Mask, MaskTracker, PerceptionConfig};
use gaze2act_sim::{RobotConfig, SceneConfig, SimScene};
use image::RgbImage;
use serde::Serialize;

use super::masks::BinaryMask;
use crate::train::sim_reach::{JOINTS, arm_joint_map, jittered_state, reach_goal};

/// What `eval track` was asked to run.
pub struct TrackEpisode<'a> {
    pub scene: &'a Path,
    pub object: &'a str,
    pub size: (u32, u32),
    pub seconds: f64,
    pub rate_hz: f64,
    /// How far the arm stretches toward its goal posture (1: the expert's; more pushes into it).
    pub reach: f32,
}

/// One frame's score.
#[derive(Debug, Serialize)]
pub struct FrameScore {
    pub frame: usize,
    #[serde(serialize_with = "status_str")]
    pub status: TargetStatus,
    /// IoU of the tracked mask with the target's visible pixels (`None`: the target is hidden).
    pub iou: Option<f32>,
    pub visible_px: usize,
    /// An arm pixel is within 2 px of the target's.
    pub hand_contact: bool,
}

fn status_str<S: serde::Serializer>(s: &TargetStatus, out: S) -> Result<S::Ok, S::Error> {
    out.serialize_str(s.as_str())
}

#[derive(Debug, Serialize)]
pub struct TrackReport {
    pub scene: String,
    pub object: String,
    pub size: String,
    pub frames: usize,
    pub seconds: f64,
    /// The tracker's prompted segmenter (`tracker.segmenter`), or `snap` without one.
    pub segmenter: String,
    pub median_iou: Option<f32>,
    pub mean_iou: Option<f32>,
    /// Nearest-rank 10th percentile: the bad stretch.
    pub p10_iou: Option<f32>,
    /// Median over the frames with the hand in contact.
    pub contact_median_iou: Option<f32>,
    pub contact_frames: usize,
    pub tracked: usize,
    pub held: usize,
    pub lost: usize,
    pub per_frame: Vec<FrameScore>,
}

/// The scene of `episode` at its size and rate, with nothing but the objects and the robot.
fn scene_config(episode: &TrackEpisode) -> Result<SceneConfig> {
    let mut config = SceneConfig::from_yaml_file(episode.scene)
        .with_context(|| format!("reading the scene {}", episode.scene.display()))?;
    (config.robot_camera.width, config.robot_camera.height) = episode.size;
    config.frame_rate_hz = episode.rate_hz;
    config.duration_s = None;
    config.triggers.clear();
    config.render.robot_labels = true;
    config.render.ego_labels = false;
    Ok(config)
}

/// The arm's posture at time fraction `t` of the episode.
fn posture(held: &[f32; JOINTS], goal: &[f32; JOINTS], reach: f32, t: f32) -> [f32; JOINTS] {
    let tau = ((t - 0.1) / 0.5).clamp(0.0, 1.0);
    let s = reach * tau * tau * tau * (10.0 - 15.0 * tau + 6.0 * tau * tau);
    std::array::from_fn(|j| held[j] + s * (goal[j] - held[j]))
}

/// Median and nearest-rank quantile of IoUs, as the benches compute them (`None` when empty).
fn median(sorted: &[f32]) -> Option<f32> {
    let v: Vec<f64> = sorted.iter().map(|&x| f64::from(x)).collect();
    (!v.is_empty()).then(|| crate::bench_cmd::median(v) as f32)
}

fn nearest_rank(sorted: &[f32], q: f64) -> Option<f32> {
    let v: Vec<f64> = sorted.iter().map(|&x| f64::from(x)).collect();
    (!v.is_empty()).then(|| crate::bench_timing::nearest_rank(&v, q) as f32)
}

/// Runs the episode with `config`'s tracker and scores every frame after the first.
pub fn run_episode(episode: &TrackEpisode, config: &PerceptionConfig) -> Result<TrackReport> {
    if !(episode.seconds > 0.0 && episode.rate_hz > 0.0) {
        bail!(
            "--seconds {} and --rate {} must be positive",
            episode.seconds,
            episode.rate_hz
        );
    }
    let scene_config = scene_config(episode)?;
    let target = scene_config
        .objects
        .iter()
        .find(|o| o.name == episode.object)
        .with_context(|| {
            format!(
                "the scene has no object `{}` (it has {:?})",
                episode.object,
                scene_config
                    .objects
                    .iter()
                    .map(|o| &o.name)
                    .collect::<Vec<_>>()
            )
        })?;
    let mut scene = SimScene::load(&scene_config).context("loading the simulated scene")?;
    if scene.g1_model().is_none() {
        bail!(
            "{} has no G1 model, so no arm can reach: set g1_model (setup.sh puts Unitree's in \
             $GAZE2ACT_DEPS/shared/models/unitree_g1)",
            episode.scene.display()
        );
    }
    let ids = scene.labels().ids_for(episode.object);
    let robot = RobotConfig::default();
    let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(0);
    let held = jittered_state(&robot, 0.0, &mut rng);
    let goal = reach_goal(&held, &robot, target.pos);
    let frames = (episode.seconds * episode.rate_hz).round().max(2.0) as usize;
    let frame_ns = (1e9 / episode.rate_hz) as u64;

    let mut tracker = MaskTracker::new(config.tracker.clone())?;
    let segmenter = config
        .tracker
        .segmenter
        .as_ref()
        .map_or("snap", |s| s.backend_name())
        .to_owned();
    let mut per_frame = Vec::with_capacity(frames);
    for i in 0..frames {
        let t = i as f32 / (frames - 1) as f32;
        scene.set_robot_joints(&arm_joint_map(&posture(&held, &goal, episode.reach, t)))?;
        let frame = scene.step().context("rendering the robot frame")?;
        let labels = frame
            .robot_labels
            .as_ref()
            .context("the scene rendered no robot labels")?;
        let visible = labels.mask(&ids);
        let truth = Mask::from_fn(labels.width, labels.height, |x, y| {
            visible[(y * labels.width + x) as usize]
        });
        let binary = BinaryMask::new(labels.width, labels.height, visible)?;
        let hand_contact = super::generate::hand_touches(&scene, labels, &binary);
        let rgb = frame.robot_rgb;
        let image = RgbImage::from_raw(rgb.width, rgb.height, rgb.data)
            .context("the rendered frame has the wrong number of bytes")?;
        let stamp = i as u64 * frame_ns;
        if i == 0 {
            let point = truth.interior_point().with_context(|| {
                format!("`{}` is not visible in the first frame", episode.object)
            })?;
            tracker.set_target(0, &image, truth, Some(point), stamp)?;
            continue;
        }
        let out = tracker
            .update(&image, stamp)
            .with_context(|| format!("tracking frame {i}"))?;
        let tracked = out
            .iter()
            .find(|t| t.slot == 0)
            .context("slot 0 vanished")?;
        per_frame.push(FrameScore {
            frame: i,
            status: tracked.status,
            iou: (!truth.is_empty()).then(|| tracked.mask.iou(&truth)),
            visible_px: truth.area(),
            hand_contact,
        });
    }

    let sorted = |contact_only: bool| {
        let mut v: Vec<f32> = per_frame
            .iter()
            .filter(|f| !contact_only || f.hand_contact)
            .filter_map(|f| f.iou)
            .collect();
        v.sort_by(f32::total_cmp);
        v
    };
    let all = sorted(false);
    let contact = sorted(true);
    let count = |s: TargetStatus| per_frame.iter().filter(|f| f.status == s).count();
    Ok(TrackReport {
        scene: episode.scene.display().to_string(),
        object: episode.object.to_owned(),
        size: format!("{}x{}", episode.size.0, episode.size.1),
        frames: per_frame.len(),
        seconds: episode.seconds,
        segmenter,
        median_iou: median(&all),
        mean_iou: (!all.is_empty()).then(|| all.iter().sum::<f32>() / all.len() as f32),
        p10_iou: nearest_rank(&all, 0.1),
        contact_median_iou: median(&contact),
        contact_frames: per_frame.iter().filter(|f| f.hand_contact).count(),
        tracked: count(TargetStatus::Tracked),
        held: count(TargetStatus::Held),
        lost: count(TargetStatus::Lost),
        per_frame,
    })
}

/// The report as a few lines for the terminal.
pub fn render_summary(r: &TrackReport) -> String {
    let f = |v: Option<f32>| v.map_or_else(|| "-".to_owned(), |v| format!("{v:.3}"));
    format!(
        "tracking {} in {} at {} over {:.1} s ({} frames), tracker segmenter {}\n  \
         mask IoU median {}  mean {}  p10 {}\n  \
         hand in contact: {} frames, IoU median {}\n  \
         status: {} tracked, {} held, {} lost\n",
        r.object,
        r.scene,
        r.size,
        r.seconds,
        r.frames,
        r.segmenter,
        f(r.median_iou),
        f(r.mean_iou),
        f(r.p10_iou),
        r.contact_frames,
        f(r.contact_median_iou),
        r.tracked,
        r.held,
        r.lost
    )
}

/// Default scene of `eval track`, relative to the checkout.
pub fn default_scene() -> PathBuf {
    PathBuf::from("configs/sim/scene-test.yml")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_reach_waits_moves_then_holds() {
        let held = [0f32; JOINTS];
        let goal = [1f32; JOINTS];
        assert_eq!(posture(&held, &goal, 1.0, 0.05)[0], 0.0);
        let mid = posture(&held, &goal, 1.0, 0.35)[0];
        assert!((0.4..0.6).contains(&mid), "{mid}");
        assert_eq!(posture(&held, &goal, 1.1, 0.8)[0], 1.1);
        assert_eq!(median(&[1.0, 2.0, 4.0]), Some(2.0));
        assert_eq!(nearest_rank(&[1.0, 2.0, 3.0, 4.0], 0.1), Some(1.0));
    }
}
