//! The training report: the loss curve, and the trained model scored on the held-out scenes
//! the way grounding uses it — a click on each object in the ego view (the mask's IoU with the
//! ground truth), and the robot view's automatic candidates (the best candidate's IoU with
//! each object, "given the right candidate"). Written as `report.json` and `report.png`.

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::{Context, Result};
use gaze2act_perception::Mask;
use gaze2act_perception::segment::{Segmenter, SimSamSegmenter, SimSamSegmenterConfig};
use gaze2act_vision_models::weights::WarmStart;
use serde::Serialize;

use super::data::{Manifest, read_label_names, read_view, scene_objects};
use super::examples::{InstanceKind, instance_labels};
use super::fit::StepLoss;
use super::{SegmenterTrainArgs, SegmenterTrainConfig};
use crate::eval::suite::Suite;

/// Losses over the run.
#[derive(Debug, Default, Serialize)]
pub struct Curve {
    /// (step, mean of the 25 steps up to it).
    pub train: Vec<(usize, StepLoss)>,
    /// (step, the fixed held-out batches' mean).
    pub held_out: Vec<(usize, StepLoss)>,
}

pub fn mean(losses: &[StepLoss]) -> StepLoss {
    let n = losses.len().max(1) as f64;
    let sum = |f: fn(&StepLoss) -> f64| losses.iter().map(f).sum::<f64>() / n;
    StepLoss {
        total: sum(|l| l.total),
        focal: sum(|l| l.focal),
        dice: sum(|l| l.dice),
        iou_mse: sum(|l| l.iou_mse),
        mask_iou: sum(|l| l.mask_iou),
    }
}

/// One held-out object in one view.
#[derive(Debug, Serialize)]
pub struct ObjectScore {
    pub scene: String,
    pub frame: usize,
    pub view: &'static str,
    pub object: String,
    /// The sim's object kind (cup, glass, …).
    pub kind: String,
    pub pixels: usize,
    /// Translucent (alpha < 0.9).
    pub transparent: bool,
    /// A G1 limb touches or covers it in this view (robot view only).
    pub hand_contact: bool,
    /// Ego view: IoU of the point-prompted mask (the finest mask with the best predicted IoU,
    /// as the grounder's first choice) clicked at the object's most interior pixel; `best_iou`:
    /// the best of the returned masks.
    pub point_iou: Option<f32>,
    pub point_best_iou: Option<f32>,
    /// Robot view: the best IoU of any automatic candidate with the object.
    pub candidate_iou: Option<f32>,
}

/// Fractions and medians of a set of scores.
#[derive(Debug, Default, Serialize)]
pub struct Summary {
    pub objects: usize,
    pub point_iou_median: Option<f32>,
    pub point_best_iou_median: Option<f32>,
    /// Robot view: fraction with a candidate of IoU ≥ 0.5.
    pub candidate_at_05: Option<f64>,
    pub candidate_iou_median: Option<f32>,
}

#[derive(Debug, Serialize)]
pub struct Report {
    pub config: String,
    pub command: String,
    pub steps: usize,
    pub seconds: f64,
    pub seconds_per_step: f64,
    pub train_scenes: usize,
    pub held_out_scenes: usize,
    pub parameters: usize,
    /// `train.warm_start`: the variables that started fresh and the init model's keys dropped.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub warm_start: Option<WarmStart>,
    pub curve: Curve,
    /// Held-out scores: all, by kind, transparent, hand contact.
    pub held_out: BTreeMap<String, Summary>,
    pub objects: Vec<ObjectScore>,
}

fn median(mut v: Vec<f32>) -> Option<f32> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f32::total_cmp);
    Some(v[v.len() / 2])
}

fn summarise<'a>(scores: impl Iterator<Item = &'a ObjectScore>) -> Summary {
    let scores: Vec<&ObjectScore> = scores.collect();
    let point: Vec<f32> = scores.iter().filter_map(|s| s.point_iou).collect();
    let best: Vec<f32> = scores.iter().filter_map(|s| s.point_best_iou).collect();
    let cand: Vec<f32> = scores.iter().filter_map(|s| s.candidate_iou).collect();
    Summary {
        objects: scores.len(),
        point_iou_median: median(point),
        point_best_iou_median: median(best),
        candidate_at_05: (!cand.is_empty())
            .then(|| cand.iter().filter(|&&i| i >= 0.5).count() as f64 / cand.len() as f64),
        candidate_iou_median: median(cand),
    }
}

/// Scores the model in `model_dir` on the held-out scenes (the first frame of each).
pub fn score_held_out(
    manifest: &Manifest,
    suite: &Suite,
    data_dir: &Path,
    model_dir: &Path,
) -> Result<Vec<ObjectScore>> {
    let segmenter = SimSamSegmenter::new(&SimSamSegmenterConfig {
        model: model_dir.to_owned(),
        ..SimSamSegmenterConfig::default()
    })?;
    let objects = scene_objects(suite, manifest.scenes.len())?;
    let mut out = Vec::new();
    for (k, scene) in manifest
        .scenes
        .iter()
        .enumerate()
        .filter(|(_, s)| s.held_out)
    {
        let dir = data_dir.join(&scene.dir);
        let names = read_label_names(&dir)?;
        let instances = instance_labels(&names);
        let robot_ids: Vec<u8> = instances
            .iter()
            .filter(|(_, k, _)| *k == InstanceKind::Robot)
            .flat_map(|(_, _, ids)| ids.clone())
            .collect();
        let frame = 0;
        for view_name in ["ego", "robot"] {
            let view = read_view(&dir, frame, view_name)?;
            let (w, h) = view.rgb.dimensions();
            let mask_of = |ids: &[u8]| {
                Mask::from_fn(w, h, |x, y| ids.contains(&view.labels.get_pixel(x, y).0[0]))
            };
            let robot = mask_of(&robot_ids);
            let robot_near = Mask::from_fn(w, h, |x, y| {
                (x.saturating_sub(2)..(x + 3).min(w))
                    .any(|xx| (y.saturating_sub(2)..(y + 3).min(h)).any(|yy| robot.get(xx, yy)))
            });
            let candidates = if view_name == "robot" {
                Some(segmenter.candidates(&view.rgb)?)
            } else {
                None
            };
            for (name, kind, ids) in &instances {
                if *kind != InstanceKind::Object {
                    continue;
                }
                let truth = mask_of(ids);
                if truth.area() < if view_name == "ego" { 20 } else { 150 } {
                    continue;
                }
                let config = objects[k].iter().find(|o| &o.name == name);
                let mut score = ObjectScore {
                    scene: scene.dir.clone(),
                    frame,
                    view: view_name,
                    object: name.clone(),
                    kind: config.map_or("?".into(), |o| o.kind.as_str().to_owned()),
                    pixels: truth.area(),
                    transparent: config.and_then(|o| o.rgba).is_some_and(|c| c[3] < 0.9),
                    hand_contact: view_name == "robot" && truth.intersection(&robot_near) > 0,
                    point_iou: None,
                    point_best_iou: None,
                    candidate_iou: None,
                };
                match &candidates {
                    Some(c) => {
                        score.candidate_iou =
                            Some(c.iter().map(|m| m.iou(&truth)).fold(0.0, f32::max));
                    }
                    None => {
                        let Some(click) = truth.interior_point() else {
                            continue;
                        };
                        let masks = segmenter.at_point(&view.rgb, click)?;
                        score.point_iou = masks.first().map(|m| m.iou(&truth));
                        score.point_best_iou =
                            Some(masks.iter().map(|m| m.iou(&truth)).fold(0.0, f32::max));
                    }
                }
                out.push(score);
            }
        }
    }
    Ok(out)
}

impl Report {
    pub fn new(
        args: &SegmenterTrainArgs,
        config: &SegmenterTrainConfig,
        manifest: &Manifest,
        curve: Curve,
        seconds: f64,
        model_dir: &Path,
        data_dir: &Path,
    ) -> Result<Self> {
        let config_dir = args.config.parent().unwrap_or(Path::new("."));
        let suite = Suite::from_file(&config_dir.join(&config.data.scenes))?;
        let objects = score_held_out(manifest, &suite, data_dir, model_dir)
            .context("scoring the trained model on the held-out scenes")?;
        let mut held_out = BTreeMap::new();
        held_out.insert("all".to_owned(), summarise(objects.iter()));
        let kinds: std::collections::BTreeSet<&str> =
            objects.iter().map(|o| o.kind.as_str()).collect();
        for kind in kinds {
            held_out.insert(
                format!("kind:{kind}"),
                summarise(objects.iter().filter(|o| o.kind == kind)),
            );
        }
        held_out.insert(
            "transparent".to_owned(),
            summarise(objects.iter().filter(|o| o.transparent)),
        );
        held_out.insert(
            "hand_contact".to_owned(),
            summarise(objects.iter().filter(|o| o.hand_contact)),
        );
        let parameters = {
            let checkpoint = model_dir.join(gaze2act_vision_models::sim_sam::WEIGHTS_FILE);
            tch::Tensor::read_safetensors(&checkpoint)
                .map(|t| t.iter().map(|(_, t)| t.numel()).sum())
                .unwrap_or(0)
        };
        let steps = curve.train.last().map_or(0, |(s, _)| *s);
        Ok(Self {
            config: args.config.display().to_string(),
            command: std::env::args().collect::<Vec<_>>().join(" "),
            steps,
            seconds,
            seconds_per_step: seconds / steps.max(1) as f64,
            train_scenes: manifest.scenes.iter().filter(|s| !s.held_out).count(),
            held_out_scenes: manifest.scenes.iter().filter(|s| s.held_out).count(),
            parameters,
            warm_start: None,
            curve,
            held_out,
            objects,
        })
    }

    /// The one-line summary `train segmenter` prints.
    pub fn summary(&self) -> serde_json::Value {
        serde_json::json!({
            "steps": self.steps,
            "seconds": self.seconds.round(),
            "parameters": self.parameters,
            "held_out": self.held_out.get("all"),
            "transparent": self.held_out.get("transparent"),
            "hand_contact": self.held_out.get("hand_contact"),
        })
    }

    pub fn write(&self, out: &Path) -> Result<()> {
        let path = out.join("report.json");
        std::fs::write(&path, serde_json::to_string_pretty(self)?)
            .with_context(|| format!("writing {}", path.display()))?;
        let plot = out.join("report.png");
        if let Err(e) = super::plot::draw(self, &plot) {
            tracing::warn!("no {}: {e:#}", plot.display());
        }
        Ok(())
    }
}
