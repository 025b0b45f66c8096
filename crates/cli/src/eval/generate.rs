//! Renders the cases of a simulated suite: one short sim episode per case (the gaze on the target
//! from t = 0, one trigger), the fixation frame's images and ground-truth masks saved as PNG.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use gaze2act_sim::{
    GazeTargetConfig, HeadConfig, LabelImage, OutputConfig, RenderConfig, SceneConfig, SimFrame,
    SimScene, TriggerConfig,
};
use serde::Serialize;

use super::cases::{CaseRecord, prediction_paths};
use super::masks::BinaryMask;
use super::suite::{Group, SampledCase, Suite};

/// What case generation did, written to `DIR/generation.json` and printed.
#[derive(Debug, Default, Serialize)]
pub struct GenerationReport {
    pub suite: String,
    pub cases: usize,
    /// Samples that were rejected and redrawn, by reason.
    pub resampled: BTreeMap<String, usize>,
    /// Frames after the trigger frame that were skipped because their gaze sample was no usable
    /// fixation on the target (the next frame was tried).
    pub fixation_retries: usize,
    pub seconds: f64,
    pub seconds_per_case: f64,
    /// Whether the G1 robot was in the scenes (`false`: the robot camera on a fixed mount).
    pub g1: bool,
}

/// Why a sampled case was not kept.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Reject {
    Layout,
    RobotTargetSmall,
    NoHandContact,
    RobotPartSmall,
    EgoTargetSmall,
    NoFixation,
    GazeOffTarget,
}

impl Reject {
    fn as_str(self) -> &'static str {
        match self {
            Self::Layout => "no_layout",
            Self::RobotTargetSmall => "robot_target_too_small_or_occluded",
            Self::NoHandContact => "hand_not_on_target",
            Self::RobotPartSmall => "robot_part_too_small_or_occluded",
            Self::EgoTargetSmall => "ego_target_too_small",
            Self::NoFixation => "no_fixation_sample",
            Self::GazeOffTarget => "gaze_off_target_in_ego",
        }
    }
}

/// The case order: group by group, or round-robin over the groups when `limit` is set (so that
/// a small slice covers every category). Case ids do not depend on it.
fn case_order(suite: &Suite, limit: Option<usize>) -> Vec<(usize, usize)> {
    let Some(limit) = limit else {
        return suite
            .groups
            .iter()
            .enumerate()
            .flat_map(|(g, group)| (0..group.cases).map(move |i| (g, i)))
            .collect();
    };
    let mut order = Vec::new();
    let longest = suite.groups.iter().map(|g| g.cases).max().unwrap_or(0);
    for i in 0..longest {
        for (g, group) in suite.groups.iter().enumerate() {
            if i < group.cases && order.len() < limit {
                order.push((g, i));
            }
        }
    }
    order
}

/// Generates the cases of `suite` (read from `suite_path`) under `out`.
pub fn generate_suite(
    suite_path: &Path,
    suite: &Suite,
    out: &Path,
    limit: Option<usize>,
) -> Result<(Vec<CaseRecord>, GenerationReport)> {
    let base_dir = suite_path
        .parent()
        .map(|d| {
            if d.as_os_str().is_empty() {
                PathBuf::from(".")
            } else {
                d.to_owned()
            }
        })
        .map(|d| std::fs::canonicalize(&d).unwrap_or(d));
    let order = case_order(suite, limit);
    let started = Instant::now();
    let mut report = GenerationReport {
        suite: suite.name.clone(),
        ..GenerationReport::default()
    };
    let mut records = Vec::with_capacity(order.len());
    for (n, &(g, i)) in order.iter().enumerate() {
        let group = &suite.groups[g];
        let (category, case_id) = suite.case_name(group, i);
        let case_started = Instant::now();
        let mut rng = suite.case_rng(g, i);
        let mut kept = None;
        let mut rejects = Vec::new();
        for _attempt in 0..suite.acceptance.max_attempts {
            let Some(sampled) = suite.sample(group, i, &mut rng) else {
                rejects.push(Reject::Layout);
                continue;
            };
            let config = scene_config(suite, group, &sampled, base_dir.clone());
            let mut scene = SimScene::load(&config)
                .with_context(|| format!("{case_id}: loading the sim scene"))?;
            report.g1 = scene.g1_model().is_some();
            match capture(&mut scene, suite, &sampled, &mut report.fixation_retries)? {
                Ok(captured) => {
                    kept = Some((sampled, config, captured));
                    break;
                }
                Err(reason) => rejects.push(reason),
            }
        }
        for reason in &rejects {
            *report
                .resampled
                .entry(reason.as_str().to_owned())
                .or_default() += 1;
        }
        let Some((sampled, config, captured)) = kept else {
            bail!(
                "{case_id}: no acceptable sample in {} attempts (rejected: {:?}); loosen `acceptance` or the layout region",
                suite.acceptance.max_attempts,
                rejects.iter().map(|r| r.as_str()).collect::<Vec<_>>()
            );
        };
        let record = save_case(
            out, suite, &category, &case_id, group, &sampled, &config, &captured,
        )?;
        eprintln!(
            "[{}/{}] {case_id}: gaze on {}{} at ({:.1}, {:.1}), robot mask {} px{}, ego mask {} px, {} resampled, {:.1} s",
            n + 1,
            order.len(),
            sampled.target,
            sampled
                .part
                .as_ref()
                .map(|p| format!("/{p}"))
                .unwrap_or_default(),
            record.gaze[0],
            record.gaze[1],
            record.gt_pixels.unwrap_or(0),
            record
                .gt_part_pixels
                .map(|n| format!(" (part {n} px)"))
                .unwrap_or_default(),
            record.gt_ego_pixels.unwrap_or(0),
            rejects.len(),
            case_started.elapsed().as_secs_f64()
        );
        records.push(record);
    }
    report.cases = records.len();
    report.seconds = started.elapsed().as_secs_f64();
    report.seconds_per_case = report.seconds / records.len().max(1) as f64;
    Ok((records, report))
}

/// The sim scene script of one sampled case.
pub(crate) fn scene_config(
    suite: &Suite,
    group: &Group,
    sampled: &SampledCase,
    base_dir: Option<PathBuf>,
) -> SceneConfig {
    let sim = &suite.sim;
    let h = &suite.head;
    let dt = 1.0 / sim.frame_rate_hz;
    let duration_s = sim.trigger_s + f64::from(sim.max_extra_frames + 1) * dt + 0.5 * dt;
    let target = match &sampled.part {
        Some(part) => format!("{}/{part}", sampled.target),
        None => sampled.target.clone(),
    };
    SceneConfig {
        seed: sampled.sim_seed,
        frame_rate_hz: sim.frame_rate_hz,
        duration_s: Some(duration_s),
        g1_model: sim.g1_model.clone(),
        g1: sim.g1,
        robot: match &sampled.robot_joints {
            Some(joints) => gaze2act_sim::RobotConfig {
                joints: joints.clone(),
                ..Default::default()
            },
            None => Default::default(),
        },
        ego_camera: suite.ego_camera(group),
        robot_camera: sim.robot_camera.clone(),
        render: RenderConfig {
            ego_labels: true,
            robot_labels: true,
            ..RenderConfig::default()
        },
        head: HeadConfig {
            position: sampled.head_position,
            look_at: sampled.head_look_at,
            sway_m: h.sway_m,
            sway_deg: h.sway_deg,
            follow_gain: h.follow_gain,
            follow_tau_s: h.follow_tau_s,
        },
        gaze: sim.gaze.clone(),
        objects: sampled.objects.clone(),
        gaze_targets: vec![GazeTargetConfig {
            target,
            start_s: 0.0,
            duration_s: duration_s + 1.0,
        }],
        triggers: vec![TriggerConfig {
            time_s: sim.trigger_s,
            keyword: "handover".to_owned(),
            slot: 0,
        }],
        output: OutputConfig::default(),
        base_dir,
    }
}

/// The frame kept for a case, with its ground truth.
struct Captured {
    frame: SimFrame,
    robot_object: BinaryMask,
    robot_part: Option<BinaryMask>,
    ego_object: BinaryMask,
    ego_part: Option<BinaryMask>,
}

/// Whether a G1 limb's pixels touch (within 2 px) or cover part of `object` in the robot view.
pub(crate) fn hand_touches(scene: &SimScene, labels: &LabelImage, object: &BinaryMask) -> bool {
    let limbs: Vec<u8> = scene
        .labels()
        .names()
        .iter()
        .enumerate()
        .filter(|(_, n)| n.starts_with("g1/") && n.ends_with("_arm"))
        .filter_map(|(i, _)| u8::try_from(i).ok())
        .collect();
    let (w, h) = (labels.width as usize, labels.height as usize);
    (0..h).any(|y| {
        (0..w).any(|x| {
            object.data[y * w + x]
                && (y.saturating_sub(2)..(y + 3).min(h)).any(|yy| {
                    (x.saturating_sub(2)..(x + 3).min(w))
                        .any(|xx| limbs.contains(&labels.data[yy * w + xx]))
                })
        })
    })
}

fn mask_of(labels: &LabelImage, ids: &[u8]) -> Result<BinaryMask> {
    BinaryMask::new(labels.width, labels.height, labels.mask(ids))
}

/// Steps to the trigger, then takes the first frame (within `max_extra_frames`) whose gaze
/// sample is a fixation on the target; checks the robot-view visibility.
fn capture(
    scene: &mut SimScene,
    suite: &Suite,
    sampled: &SampledCase,
    retries: &mut usize,
) -> Result<Result<Captured, Reject>> {
    let accept = &suite.acceptance;
    let object_ids = scene.labels().ids_for(&sampled.target);
    let part_ids = sampled
        .part
        .as_ref()
        .map(|p| scene.labels().ids_for(&format!("{}/{p}", sampled.target)));
    let mut triggered = false;
    let mut extra = 0;
    let mut last_reject = Reject::NoFixation;
    while !scene.is_finished() {
        let frame = scene.step().context("stepping the sim")?;
        triggered |= !frame.triggers.is_empty();
        if !triggered {
            continue;
        }
        let (Some(robot_labels), Some(ego_labels)) = (&frame.robot_labels, &frame.ego_labels)
        else {
            bail!("the sim rendered no label images");
        };
        // The robot camera and the objects do not move: its checks decide at once.
        let robot_object = mask_of(robot_labels, &object_ids)?;
        if robot_object.area() < accept.min_target_px {
            return Ok(Err(Reject::RobotTargetSmall));
        }
        if sampled.robot_joints.is_some() && !hand_touches(scene, robot_labels, &robot_object) {
            return Ok(Err(Reject::NoHandContact));
        }
        let robot_part = match &part_ids {
            Some(ids) => {
                let mask = mask_of(robot_labels, ids)?;
                if mask.area() < accept.min_part_px {
                    return Ok(Err(Reject::RobotPartSmall));
                }
                Some(mask)
            }
            None => None,
        };
        let ego_object = mask_of(ego_labels, &object_ids)?;
        if ego_object.area() < accept.min_ego_target_px {
            last_reject = Reject::EgoTargetSmall;
        } else if let Some(gaze) = frame.gaze.filter(|g| !g.in_saccade) {
            let wanted = part_ids.as_ref().unwrap_or(&object_ids);
            let on_target = ego_labels
                .at(gaze.point)
                .is_some_and(|id| wanted.contains(&id));
            if on_target || !accept.gaze_on_target {
                let ego_part = part_ids
                    .as_ref()
                    .map(|ids| mask_of(ego_labels, ids))
                    .transpose()?;
                return Ok(Ok(Captured {
                    frame,
                    robot_object,
                    robot_part,
                    ego_object,
                    ego_part,
                }));
            }
            last_reject = Reject::GazeOffTarget;
        } else {
            last_reject = Reject::NoFixation;
        }
        extra += 1;
        *retries += 1;
        if extra > suite.sim.max_extra_frames {
            break;
        }
    }
    Ok(Err(last_reject))
}

#[allow(clippy::too_many_arguments)]
fn save_case(
    out: &Path,
    suite: &Suite,
    category: &str,
    case_id: &str,
    group: &Group,
    sampled: &SampledCase,
    config: &SceneConfig,
    captured: &Captured,
) -> Result<CaseRecord> {
    let dir = out.join(case_id);
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    let rel = |name: &str| format!("{case_id}/{name}");
    let frame = &captured.frame;
    frame
        .ego_rgb
        .save_png(dir.join("ego.png"))
        .with_context(|| format!("writing {case_id}/ego.png"))?;
    frame
        .robot_rgb
        .save_png(dir.join("robot.png"))
        .with_context(|| format!("writing {case_id}/robot.png"))?;
    captured.robot_object.save_png(&dir.join("gt_object.png"))?;
    captured
        .ego_object
        .save_png(&dir.join("gt_ego_object.png"))?;
    if let Some(part) = &captured.robot_part {
        part.save_png(&dir.join("gt_part.png"))?;
    }
    if let Some(part) = &captured.ego_part {
        part.save_png(&dir.join("gt_ego_part.png"))?;
    }
    let yaml = serde_yaml::to_string(config).context("serialising the scene")?;
    std::fs::write(
        dir.join("scene.yml"),
        format!(
            "# Scene of eval case {case_id} (suite {}, operator at {}°, frame t = {:.2} s); replay with the sim.\n{yaml}",
            suite.name,
            sampled.operator_angle_deg,
            frame.t_ns as f64 * 1e-9
        ),
    )
    .with_context(|| format!("writing {case_id}/scene.yml"))?;
    let gaze = frame
        .gaze
        .map(|g| [g.point.u, g.point.v])
        .context("kept frame without gaze")?;
    let (out_json, out_mask) = prediction_paths(case_id);
    let ego = suite.ego_camera(group);
    Ok(CaseRecord {
        case: case_id.to_owned(),
        category: category.to_owned(),
        suite: suite.name.clone(),
        ego: rel("ego.png"),
        gaze,
        robot: rel("robot.png"),
        out_json,
        out_mask,
        gt_mask: Some(rel("gt_object.png")),
        gt_part_mask: captured.robot_part.as_ref().map(|_| rel("gt_part.png")),
        gt_point: None,
        gt_ego_mask: Some(rel("gt_ego_object.png")),
        target: Some(sampled.target.clone()),
        target_part: sampled.part.clone(),
        distractors: sampled.distractors.clone(),
        ego_camera: Some(frame.ego_geometry),
        robot_camera: Some(frame.robot_geometry),
        ego_size: Some([ego.width, ego.height]),
        gt_pixels: Some(captured.robot_object.area()),
        gt_ego_pixels: Some(captured.ego_object.area()),
        gt_part_pixels: captured.robot_part.as_ref().map(BinaryMask::area),
        gt_ego_part_pixels: captured.ego_part.as_ref().map(BinaryMask::area),
        homography: None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn limited_order_is_round_robin() {
        let suite: Suite = serde_yaml::from_str(
            r#"
name: t
seed: 1
groups:
  - { category: a, cases: 3, lookalikes: [{ kind: cup }] }
  - { category: b, cases: 1, lookalikes: [{ kind: cup }] }
  - { category: c, cases: 2, lookalikes: [{ kind: cup }] }
"#,
        )
        .expect("suite");
        assert_eq!(case_order(&suite, None).len(), 6);
        assert_eq!(
            case_order(&suite, Some(4)),
            vec![(0, 0), (1, 0), (2, 0), (0, 1)]
        );
    }
}
