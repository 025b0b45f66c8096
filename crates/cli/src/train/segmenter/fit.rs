//! The training loop: SAM's recipe at SimSam's size. Each step takes a few augmented crops, a
//! few prompts per crop (one click with multi-mask output, or a box, or several clicks), then a
//! correction round as in SAM's interactive training: a click in the error region of the first
//! answer plus that answer's logits as the mask prompt. The loss is SAM's form: a pixel loss +
//! dice on the best of the multi-mask outputs, plus the squared error of the predicted IoU.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result};
use gaze2act_vision_models::sam::PromptTensors;
use gaze2act_vision_models::sim_sam::{
    self, ClickPrompt, Config as ModelConfig, SimSam, TokenWindow, click_maps, click_maps_in,
};
use gaze2act_vision_models::weights::WarmStart;
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use tch::nn::OptimizerConfig;
use tch::{Device, Kind, Tensor, nn};

use super::examples::{Example, Instance, InstanceKind};

/// `train:` settings; every key optional.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FitConfig {
    pub steps: usize,
    /// Crops per step and prompts per crop.
    pub images_per_step: usize,
    pub prompts_per_image: usize,
    pub lr: f64,
    pub weight_decay: f64,
    /// Fraction of the steps spent warming the learning rate up.
    pub warmup_frac: f64,
    /// Chance that a step adds a correction round.
    pub correction_probability: f64,
    /// How the prompt kinds are drawn: one click (multi-mask), a box, 2–4 clicks with negatives.
    pub click_weight: f64,
    pub box_weight: f64,
    pub clicks_weight: f64,
    /// Chance that a prompt targets a whole object, a part, the robot, the table.
    pub object_weight: f64,
    pub part_weight: f64,
    pub robot_weight: f64,
    pub table_weight: f64,
    /// Fewest pixels (at the model input) of a mask a prompt may target.
    pub min_area_px: usize,
    /// Chance that a crop comes from the ego view (else the robot view).
    pub ego_fraction: f64,
    /// Crop scale of ego crops (see `augment.crop_scale`, which applies to robot crops): the
    /// ego view's objects are small, and at_point zooms in on the gaze.
    pub ego_crop_scale: [f64; 2],
    /// The mask loss: `focal_weight`·focal (α 0.25, γ 2) + `bce_weight`·cross-entropy +
    /// `dice_weight`·dice, on the best output. SAM uses 20·focal + dice; from scratch, without
    /// SAM's pretrained encoder and batch of 256, cross-entropy + dice leaves the all-background
    /// answer faster.
    pub focal_weight: f64,
    pub bce_weight: f64,
    pub dice_weight: f64,
    /// Train on this many fixed batches, cycled (the check that the model can fit a few
    /// examples at all; a real run leaves it unset).
    pub fixed_batches: Option<usize>,
    /// Start from a trained model's folder (e.g. `models/sim-sam`, relative to the working
    /// directory) instead of fresh weights: fine-tuning, on more steps or on other scenes. Its
    /// config.json must equal `model:`, unless `warm_start`.
    pub init: Option<PathBuf>,
    /// With `init`: `model:` may differ from the init model's config; the variables of the
    /// same name and shape start from its weights, the others fresh (both lists go to the log
    /// and the report). How the committed model's decoder went from two layers to one.
    pub warm_start: bool,
    /// Chance that a batch is decoded in windows of the embedding, as the automatic mode
    /// decodes (each prompt in a square of tokens around its first point or its box's centre,
    /// placed in the trained frame: `SimSam::decode_windows`); the masks, targets and
    /// correction clicks cover the window. The window's side in tokens is drawn from
    /// `window_tokens` (inclusive).
    pub window_probability: f64,
    pub window_tokens: [usize; 2],
    /// Held-out loss every this many steps (and at the end).
    pub eval_every: usize,
    pub seed: u64,
}

impl Default for FitConfig {
    fn default() -> Self {
        Self {
            steps: 3000,
            images_per_step: 4,
            prompts_per_image: 6,
            lr: 1e-3,
            weight_decay: 1e-4,
            warmup_frac: 0.03,
            correction_probability: 0.5,
            click_weight: 0.5,
            box_weight: 0.25,
            clicks_weight: 0.25,
            object_weight: 0.6,
            part_weight: 0.2,
            robot_weight: 0.12,
            table_weight: 0.08,
            min_area_px: 24,
            ego_fraction: 0.5,
            ego_crop_scale: [0.35, 1.0],
            focal_weight: 0.0,
            bce_weight: 1.0,
            dice_weight: 1.0,
            fixed_batches: None,
            init: None,
            warm_start: false,
            window_probability: 0.0,
            window_tokens: [16, 32],
            eval_every: 250,
            seed: 0,
        }
    }
}

impl FitConfig {
    pub fn lr_at(&self, step: usize) -> f64 {
        let total = self.steps.max(1) as f64;
        let warmup = (self.warmup_frac * total).max(1.0);
        let s = step as f64;
        if s < warmup {
            return self.lr * (s + 1.0) / warmup;
        }
        let progress = ((s - warmup) / (total - warmup).max(1.0)).min(1.0);
        self.lr * (0.02 + 0.98 * 0.5 * (1.0 + (std::f64::consts::PI * progress).cos()))
    }
}

/// The kind of prompt of one step (shared by its prompts, since a batch has boxes or not).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PromptKind {
    Click,
    Box,
    Clicks,
}

/// One prompt: points (x, y, label) in model-input pixels, an optional box, and its target.
#[derive(Debug, Clone)]
pub struct PromptSample {
    pub points: Vec<(f32, f32, i64)>,
    pub bbox: Option<[f32; 4]>,
    /// Index into the example's instances.
    pub target: usize,
}

pub fn draw_kind(config: &FitConfig, rng: &mut ChaCha8Rng) -> PromptKind {
    let w = [config.click_weight, config.box_weight, config.clicks_weight];
    match weighted(&w, rng) {
        0 => PromptKind::Click,
        1 => PromptKind::Box,
        _ => PromptKind::Clicks,
    }
}

fn weighted(weights: &[f64], rng: &mut ChaCha8Rng) -> usize {
    let total: f64 = weights.iter().map(|w| w.max(0.0)).sum();
    if total <= 0.0 {
        return 0;
    }
    let mut x = rng.random_range(0.0..total);
    for (i, w) in weights.iter().enumerate() {
        x -= w.max(0.0);
        if x < 0.0 {
            return i;
        }
    }
    weights.len() - 1
}

/// A uniformly drawn pixel of `mask` (`side` wide), as a pixel centre.
fn pixel_in(mask: &[bool], side: usize, want: bool, rng: &mut ChaCha8Rng) -> Option<(f32, f32)> {
    let count = mask.iter().filter(|&&m| m == want).count();
    if count == 0 {
        return None;
    }
    let k = rng.random_range(0..count);
    let i = mask
        .iter()
        .enumerate()
        .filter(|(_, m)| **m == want)
        .nth(k)
        .map(|(i, _)| i)?;
    Some(((i % side) as f32 + 0.5, (i / side) as f32 + 0.5))
}

fn bbox_of(mask: &[bool], side: usize) -> Option<[f32; 4]> {
    let (mut x0, mut y0, mut x1, mut y1) = (usize::MAX, usize::MAX, 0, 0);
    for (i, _) in mask.iter().enumerate().filter(|(_, m)| **m) {
        let (x, y) = (i % side, i / side);
        x0 = x0.min(x);
        y0 = y0.min(y);
        x1 = x1.max(x + 1);
        y1 = y1.max(y + 1);
    }
    (x0 != usize::MAX).then_some([x0 as f32, y0 as f32, x1 as f32, y1 as f32])
}

/// Prompts for one example: targets drawn by kind weight, then the prompt of `kind`.
pub fn draw_prompts(
    example: &Example,
    side: usize,
    kind: PromptKind,
    count: usize,
    config: &FitConfig,
    rng: &mut ChaCha8Rng,
) -> Vec<PromptSample> {
    let by_kind = |k: InstanceKind| -> Vec<usize> {
        example
            .instances
            .iter()
            .enumerate()
            .filter(|(_, i)| i.kind == k)
            .map(|(n, _)| n)
            .collect()
    };
    let pools = [
        by_kind(InstanceKind::Object),
        by_kind(InstanceKind::Part),
        by_kind(InstanceKind::Robot),
        by_kind(InstanceKind::Table),
    ];
    let weights: Vec<f64> = [
        config.object_weight,
        config.part_weight,
        config.robot_weight,
        config.table_weight,
    ]
    .iter()
    .zip(&pools)
    .map(|(w, p)| if p.is_empty() { 0.0 } else { *w })
    .collect();
    if weights.iter().all(|w| *w <= 0.0) {
        return Vec::new();
    }
    let mut out = Vec::with_capacity(count);
    for _ in 0..count {
        let pool = &pools[weighted(&weights, rng)];
        let target = pool[rng.random_range(0..pool.len())];
        let mask = &example.instances[target].mask;
        let Some(first) = pixel_in(mask, side, true, rng) else {
            continue;
        };
        let sample = match kind {
            PromptKind::Click => PromptSample {
                points: vec![(first.0, first.1, 1)],
                bbox: None,
                target,
            },
            PromptKind::Box => {
                let Some(b) = bbox_of(mask, side) else {
                    continue;
                };
                // SAM jitters boxes by 10 % of the side, at most 20 px.
                let (w, h) = (b[2] - b[0], b[3] - b[1]);
                let mut j = |extent: f32| {
                    let s = (0.1 * extent).min(20.0);
                    if s > 0.0 {
                        rng.random_range(-s..=s)
                    } else {
                        0.0
                    }
                };
                let bbox = [b[0] + j(w), b[1] + j(h), b[2] + j(w), b[3] + j(h)];
                PromptSample {
                    points: Vec::new(),
                    bbox: Some(bbox),
                    target,
                }
            }
            PromptKind::Clicks => {
                let mut points = vec![(first.0, first.1, 1)];
                let extra = rng.random_range(1..=3);
                for _ in 0..extra {
                    let positive = rng.random_bool(0.5);
                    if let Some(p) = pixel_in(mask, side, positive, rng) {
                        points.push((p.0, p.1, i64::from(positive)));
                    }
                }
                PromptSample {
                    points,
                    bbox: None,
                    target,
                }
            }
        };
        out.push(sample);
    }
    out
}

/// The prompt tensors of a flattened batch (one prompt per batch row), points padded with
/// label −10 (SAM's "no point").
pub fn prompt_tensors(prompts: &[&PromptSample], mask_inputs: Option<Tensor>) -> PromptTensors {
    let n = prompts.len() as i64;
    let most = prompts.iter().map(|p| p.points.len()).max().unwrap_or(0);
    let (points, labels) = if most == 0 {
        (None, None)
    } else {
        let mut xy = Vec::with_capacity(prompts.len() * most * 2);
        let mut labels = Vec::with_capacity(prompts.len() * most);
        for p in prompts {
            for k in 0..most {
                match p.points.get(k) {
                    Some(&(x, y, l)) => {
                        xy.extend([x, y]);
                        labels.push(l);
                    }
                    None => {
                        xy.extend([0.0, 0.0]);
                        labels.push(-10);
                    }
                }
            }
        }
        (
            Some(Tensor::from_slice(&xy).view([n, 1, most as i64, 2])),
            Some(Tensor::from_slice(&labels).view([n, 1, most as i64])),
        )
    };
    let boxes = prompts[0].bbox.map(|_| {
        let flat: Vec<f32> = prompts
            .iter()
            .flat_map(|p| p.bbox.unwrap_or([0.0; 4]))
            .collect();
        Tensor::from_slice(&flat).view([n, 1, 4])
    });
    PromptTensors {
        points,
        labels,
        boxes,
        masks: mask_inputs,
    }
}

/// Image tensors `[B, 3, S, S]` normalised like [`gaze2act_vision_models::sam::preprocess`].
pub fn pixels(examples: &[Example], device: Device) -> Tensor {
    let list: Vec<Tensor> = examples
        .iter()
        .map(|e| {
            gaze2act_vision_models::sam::preprocess(&e.rgb, e.rgb.width() as usize, device).pixels
        })
        .collect();
    Tensor::cat(&list, 0)
}

/// Targets `[N, 1, m, m]` at the mask resolution (area fractions of the input-resolution masks).
fn targets(masks: &[&Instance], side: usize, mask_side: usize, device: Device) -> Tensor {
    let n = masks.len() as i64;
    let flat: Vec<f32> = masks
        .iter()
        .flat_map(|i| i.mask.iter().map(|&m| if m { 1.0 } else { 0.0 }))
        .collect();
    let full = Tensor::from_slice(&flat)
        .view([n, 1, side as i64, side as i64])
        .to_device(device);
    let k = (side / mask_side) as i64;
    if k > 1 {
        full.avg_pool2d([k, k], [k, k], [0, 0], false, true, None::<i64>)
    } else {
        full
    }
}

/// Per-row focal, cross-entropy and dice losses of logits `[N, k, m, m]` against targets
/// `[N, 1, m, m]`: `[N, k]` each.
fn focal_dice(logits: &Tensor, target: &Tensor) -> (Tensor, Tensor, Tensor) {
    let p = logits.sigmoid();
    let t = target.expand_as(logits);
    let ce =
        logits.binary_cross_entropy_with_logits::<Tensor>(&t, None, None, tch::Reduction::None);
    let (not_p, not_t) = (p.neg() + 1.0, t.neg() + 1.0);
    let p_t: Tensor = &p * &t + &not_p * &not_t;
    let alpha: Tensor = &t * 0.25 + &not_t * 0.75;
    let modulating = (p_t.neg() + 1.0).square();
    let focal = (alpha * &ce * modulating).mean_dim([2, 3].as_slice(), false, Kind::Float);
    let inter = (&p * &t).sum_dim_intlist([2, 3].as_slice(), false, Kind::Float);
    let union = p.sum_dim_intlist([2, 3].as_slice(), false, Kind::Float)
        + t.sum_dim_intlist([2, 3].as_slice(), false, Kind::Float);
    let dice = ((inter * 2.0 + 1.0) / (union + 1.0)).neg() + 1.0;
    let bce = ce.mean_dim([2, 3].as_slice(), false, Kind::Float);
    (focal, bce, dice)
}

/// IoU of thresholded logits `[N, k, m, m]` with targets (≥ 0.5), `[N, k]`, no gradient.
fn hard_iou(logits: &Tensor, target: &Tensor) -> Tensor {
    tch::no_grad(|| {
        let p = logits.gt(0.0).to_kind(Kind::Float);
        let t = target.ge(0.5).to_kind(Kind::Float).expand_as(&p);
        let inter = (&p * &t).sum_dim_intlist([2, 3].as_slice(), false, Kind::Float);
        let union =
            (&p + &t)
                .clamp(0.0, 1.0)
                .sum_dim_intlist([2, 3].as_slice(), false, Kind::Float);
        inter / union.clamp_min(1.0)
    })
}

/// What one step measured.
#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct StepLoss {
    pub total: f64,
    pub focal: f64,
    pub dice: f64,
    pub iou_mse: f64,
    /// Mean IoU of the chosen masks (first round).
    pub mask_iou: f64,
}

/// One round's loss: SAM's, on the best of the outputs (by focal + dice) for each row.
fn round_loss(
    logits: &Tensor,
    iou_pred: &Tensor,
    target: &Tensor,
    config: &FitConfig,
) -> (Tensor, StepLoss, Tensor) {
    let (focal, bce, dice) = focal_dice(logits, target);
    let per = &focal * config.focal_weight + &bce * config.bce_weight + &dice * config.dice_weight;
    let best = per.argmin(1, true); // [N, 1]
    let pick = |t: &Tensor| t.gather(1, &best, false).squeeze_dim(1);
    let iou = hard_iou(logits, target);
    let iou_mse = (iou_pred - &iou).square().mean(Kind::Float);
    let mask_loss = pick(&per).mean(Kind::Float);
    let total = &mask_loss + &iou_mse;
    let measured = StepLoss {
        total: total.double_value(&[]),
        focal: pick(&focal).mean(Kind::Float).double_value(&[]),
        dice: pick(&dice).mean(Kind::Float).double_value(&[]),
        iou_mse: iou_mse.double_value(&[]),
        mask_iou: pick(&iou).mean(Kind::Float).double_value(&[]),
    };
    (total, measured, best)
}

/// A correction click per row: in the larger of the false-negative and false-positive regions
/// of `chosen` logits `[N, 1, m, m]`, mapped to model-input pixels.
fn correction_points(
    chosen: &Tensor,
    target: &Tensor,
    frame: &MaskFrame,
    rng: &mut ChaCha8Rng,
) -> Vec<Option<(f32, f32, i64)>> {
    let m = chosen.size()[2] as usize;
    let scale = frame.scale;
    let pred: Vec<f32> =
        Vec::try_from(chosen.gt(0.0).to_kind(Kind::Float).flatten(0, -1)).unwrap_or_default();
    let truth: Vec<f32> =
        Vec::try_from(target.ge(0.5).to_kind(Kind::Float).flatten(0, -1)).unwrap_or_default();
    let n = chosen.size()[0] as usize;
    (0..n)
        .map(|r| {
            let range = r * m * m..(r + 1) * m * m;
            let fn_mask: Vec<bool> = range
                .clone()
                .map(|i| truth[i] > 0.5 && pred[i] < 0.5)
                .collect();
            let fp_mask: Vec<bool> = range.map(|i| truth[i] < 0.5 && pred[i] > 0.5).collect();
            let (fn_n, fp_n) = (
                fn_mask.iter().filter(|&&b| b).count(),
                fp_mask.iter().filter(|&&b| b).count(),
            );
            let (mask, label) = if fn_n >= fp_n {
                (fn_mask, 1)
            } else {
                (fp_mask, 0)
            };
            let (ox, oy) = frame.offsets.get(r).copied().unwrap_or_default();
            pixel_in(&mask, m, true, rng).map(|(x, y)| (ox + x * scale, oy + y * scale, label))
        })
        .collect()
}

/// Where a batch's low-resolution masks lie in the input frame: input pixels per mask pixel,
/// and each row's top-left corner in input pixels (0 but for windowed decoding).
struct MaskFrame {
    scale: f32,
    offsets: Vec<(f32, f32)>,
}

/// The square token window a prompt is decoded in: around its first point, else its box's
/// centre (input pixels), inside the `grid`² embedding of `stride` pixels per token.
fn prompt_window(p: &PromptSample, side: i64, grid: i64, stride: usize) -> TokenWindow {
    let (x, y) = match (p.points.first(), p.bbox) {
        (Some(&(x, y, _)), _) => (x, y),
        (None, Some([x0, y0, x1, y1])) => ((x0 + x1) / 2.0, (y0 + y1) / 2.0),
        (None, None) => (0.0, 0.0),
    };
    TokenWindow::around(x, y, side, (grid, grid), stride)
}

/// `full` `[N, 1, m, m]` cut to each row's window (`[N, 1, 4s, 4s]`, stride 2 of the input).
fn cut_to_windows(full: &Tensor, windows: &[TokenWindow]) -> Tensor {
    let rows: Vec<Tensor> = windows
        .iter()
        .enumerate()
        .map(|(i, w)| {
            full.narrow(0, i as i64, 1)
                .narrow(2, 4 * w.y0, 4 * w.h)
                .narrow(3, 4 * w.x0, 4 * w.w)
        })
        .collect();
    Tensor::cat(&rows, 0)
}

/// The optimiser and its schedule around a model being trained.
pub struct Fitter {
    pub config: FitConfig,
    pub model_config: ModelConfig,
    pub vs: nn::VarStore,
    pub model: SimSam,
    optimizer: nn::Optimizer,
    pub step: usize,
    /// What a warm start (`train.warm_start`) left fresh and dropped.
    pub warm_start: Option<WarmStart>,
}

impl Fitter {
    pub fn new(model_config: &ModelConfig, config: &FitConfig, device: Device) -> Result<Self> {
        anyhow::ensure!(
            model_config.tiny_vit.is_none(),
            "model.tiny_vit: training MobileSAM's encoder is not supported; train SimSam's own \
             (leave tiny_vit out)"
        );
        tch::manual_seed(config.seed as i64);
        let mut vs = nn::VarStore::new(device);
        let model = SimSam::new(vs.root(), model_config).context("building SimSam")?;
        let mut warm = None;
        if let Some(dir) = &config.init {
            let theirs = sim_sam::read_config(dir).context("train.init")?;
            if config.warm_start {
                let started = sim_sam::warm_start(dir, &mut vs)
                    .with_context(|| format!("train.init: warm start from {}", dir.display()))?;
                tracing::info!(
                    "warm start from {}: {} variables fresh {:?}, {} keys dropped {:?}",
                    dir.display(),
                    started.fresh.len(),
                    started.fresh,
                    started.unused.len(),
                    started.unused
                );
                warm = Some(started);
            } else {
                anyhow::ensure!(
                    &theirs == model_config,
                    "train.init: {} was trained with another model config ({theirs:?}); set \
                     `model:` to it, or `train.warm_start: true` to start the parts that match \
                     from it",
                    dir.display()
                );
                sim_sam::load_weights(dir, &mut vs)
                    .with_context(|| format!("train.init: loading {}", dir.display()))?;
            }
        }
        let optimizer = nn::AdamW {
            wd: config.weight_decay,
            ..Default::default()
        }
        .build(&vs, config.lr)?;
        Ok(Self {
            config: config.clone(),
            model_config: model_config.clone(),
            vs,
            model,
            optimizer,
            step: 0,
            warm_start: warm,
        })
    }

    /// The loss of one batch: `examples` with their prompts (all of one kind). `train`: also
    /// takes an optimiser step.
    pub fn batch(
        &mut self,
        examples: &[Example],
        prompts: &[Vec<PromptSample>],
        kind: PromptKind,
        correction: bool,
        train: bool,
        rng: &mut ChaCha8Rng,
    ) -> Result<StepLoss> {
        let device = self.vs.device();
        let side = self.model_config.image_size;
        let mask_side = self.model_config.mask_side();
        let mut rows = Vec::new();
        let mut row_image = Vec::new();
        for (i, list) in prompts.iter().enumerate() {
            for p in list {
                rows.push(p);
                row_image.push(i as i64);
            }
        }
        anyhow::ensure!(!rows.is_empty(), "a batch without prompts");
        let grid = self.model_config.grid() as i64;
        // Drawn only when windows are on, so that a config without them draws the same
        // random stream as before they existed (the committed model's command); held-out
        // batches stay whole-frame, comparable between runs.
        let p = self.config.window_probability.clamp(0.0, 1.0);
        let windows: Option<Vec<TokenWindow>> =
            (train && p > 0.0 && rng.random_bool(p)).then(|| {
                let [lo, hi] = self.config.window_tokens;
                let hi = hi.clamp(1, grid as usize);
                let side = rng.random_range(lo.clamp(1, hi)..=hi) as i64;
                let stride = self.model_config.embedding_stride();
                rows.iter()
                    .map(|p| prompt_window(p, side, grid, stride))
                    .collect()
            });
        let frame = MaskFrame {
            scale: side as f32 / mask_side as f32,
            offsets: match &windows {
                // Token → input pixels: the embedding's stride.
                Some(ws) => ws
                    .iter()
                    .map(|w| {
                        let stride = self.model_config.embedding_stride() as f32;
                        (w.x0 as f32 * stride, w.y0 as f32 * stride)
                    })
                    .collect(),
                None => vec![(0.0, 0.0); rows.len()],
            },
        };
        let run = |fitter: &mut Self, rng: &mut ChaCha8Rng| -> Result<(Tensor, StepLoss)> {
            let embeddings = fitter.model.embed(&pixels(examples, device))?;
            let index = Tensor::from_slice(&row_image).to_device(device);
            let per_row = embeddings.index_select(0, &index);
            let instances: Vec<&Instance> = rows
                .iter()
                .zip(&row_image)
                .map(|(p, &i)| &examples[i as usize].instances[p.target])
                .collect();
            let full_target = targets(&instances, side, mask_side, device);
            let target = match &windows {
                Some(ws) => cut_to_windows(&full_target, ws),
                None => full_target,
            };
            let multimask = kind == PromptKind::Click;
            let maps = |rows: &[&PromptSample], prior: Option<&Tensor>| {
                let prompts: Vec<ClickPrompt> = rows
                    .iter()
                    .map(|p| ClickPrompt {
                        points: &p.points,
                        bbox: p.bbox,
                    })
                    .collect();
                match &windows {
                    None => click_maps(&prompts, &fitter.model_config, prior, device),
                    Some(ws) => {
                        let each: Vec<Tensor> = prompts
                            .iter()
                            .zip(ws)
                            .enumerate()
                            .map(|(i, (p, w))| {
                                let prior = prior.map(|t| t.narrow(0, i as i64, 1));
                                click_maps_in(
                                    std::slice::from_ref(p),
                                    &fitter.model_config,
                                    prior.as_ref(),
                                    w,
                                    device,
                                )
                            })
                            .collect();
                        Tensor::cat(&each, 0)
                    }
                }
            };
            let decode = |fitter: &Self, prompts: PromptTensors, multimask| match &windows {
                None => fitter.model.decode(&per_row, &prompts, multimask),
                Some(ws) => fitter
                    .model
                    .decode_windows(&per_row, ws, &prompts, multimask),
            };
            let first = decode(
                fitter,
                prompt_tensors(&rows, Some(maps(&rows, None))).to_device(device),
                multimask,
            )?;
            let logits = first.masks.squeeze_dim(1);
            let iou_pred = first.iou_scores.squeeze_dim(1);
            let (mut total, measured, best) =
                round_loss(&logits, &iou_pred, &target, &fitter.config);
            if correction {
                let m = logits.size()[2];
                let chosen = tch::no_grad(|| {
                    logits
                        .gather(
                            1,
                            &best.view([-1, 1, 1, 1]).expand([-1, 1, m, m], false),
                            false,
                        )
                        .detach()
                });
                let clicks = correction_points(&chosen, &target, &frame, rng);
                let corrected: Vec<PromptSample> = rows
                    .iter()
                    .zip(&clicks)
                    .map(|(p, c)| {
                        let mut p = (*p).clone();
                        if let Some(c) = c {
                            p.points.push(*c);
                        }
                        p
                    })
                    .collect();
                let refs: Vec<&PromptSample> = corrected.iter().collect();
                let second = decode(
                    fitter,
                    prompt_tensors(&refs, Some(maps(&refs, Some(&chosen)))).to_device(device),
                    false,
                )?;
                let (loss2, _, _) = round_loss(
                    &second.masks.squeeze_dim(1),
                    &second.iou_scores.squeeze_dim(1),
                    &target,
                    &fitter.config,
                );
                total += loss2;
            }
            Ok((total, measured))
        };
        if train {
            self.optimizer.set_lr(self.config.lr_at(self.step));
            let (loss, measured) = run(self, rng)?;
            self.optimizer.zero_grad();
            loss.backward();
            self.optimizer.clip_grad_norm(1.0);
            self.optimizer.step();
            self.step += 1;
            Ok(measured)
        } else {
            tch::no_grad(|| run(self, rng)).map(|(_, m)| m)
        }
    }
}

trait ToDevice {
    fn to_device(self, device: Device) -> Self;
}

impl ToDevice for PromptTensors {
    fn to_device(self, device: Device) -> Self {
        PromptTensors {
            points: self.points.map(|t| t.to_device(device)),
            labels: self.labels.map(|t| t.to_device(device)),
            boxes: self.boxes.map(|t| t.to_device(device)),
            masks: self.masks.map(|t| t.to_device(device)),
        }
    }
}

/// Wall-clock helper for the progress lines.
pub struct Clock(Instant);

impl Clock {
    pub fn start() -> Self {
        Self(Instant::now())
    }
    pub fn seconds(&self) -> f64 {
        self.0.elapsed().as_secs_f64()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn sample(points: Vec<(f32, f32, i64)>, bbox: Option<[f32; 4]>) -> PromptSample {
        PromptSample {
            points,
            bbox,
            target: 0,
        }
    }

    #[test]
    fn a_prompt_s_window_is_around_its_click_or_box_and_inside_the_grid() {
        // 8 input px per token: a click at (100, 60) is token (12.5, 7.5).
        let w = prompt_window(&sample(vec![(100.0, 60.0, 1)], None), 4, 48, 8);
        assert_eq!((w.x0, w.y0, w.w, w.h), (11, 6, 4, 4));
        let w = prompt_window(&sample(vec![], Some([0.0, 0.0, 40.0, 40.0])), 16, 48, 8);
        assert_eq!((w.x0, w.y0), (0, 0), "clamped inside the grid");
        let w = prompt_window(&sample(vec![(383.0, 383.0, 1)], None), 16, 48, 8);
        assert_eq!((w.x0 + w.w, w.y0 + w.h), (48, 48));
    }

    #[test]
    fn windowed_targets_and_correction_clicks_are_in_the_window_and_the_frame() {
        // Row 0's mask is its index map; the cut must be the window's part of it.
        let full = Tensor::arange(2 * 16 * 16, (Kind::Float, Device::Cpu)).view([2, 1, 16, 16]);
        let windows = [
            TokenWindow {
                y0: 1,
                x0: 2,
                h: 2,
                w: 2,
            },
            TokenWindow {
                y0: 0,
                x0: 0,
                h: 2,
                w: 2,
            },
        ];
        let cut = cut_to_windows(&full, &windows);
        assert_eq!(cut.size(), [2, 1, 8, 8]);
        assert!(
            cut.get(0)
                .equal(&full.get(0).narrow(1, 4, 8).narrow(2, 8, 8))
        );
        assert!(
            cut.get(1)
                .equal(&full.get(1).narrow(1, 0, 8).narrow(2, 0, 8))
        );

        // One missed pixel (target on, prediction off) at window pixel (3, 5): the correction
        // click is there, moved by the window's offset, in input pixels (2 per mask pixel).
        let mut truth = vec![0f32; 64];
        truth[5 * 8 + 3] = 1.0;
        let target = Tensor::from_slice(&truth).view([1, 1, 8, 8]);
        let chosen = Tensor::full([1, 1, 8, 8], -1.0, (Kind::Float, Device::Cpu));
        let frame = MaskFrame {
            scale: 2.0,
            offsets: vec![(16.0, 8.0)],
        };
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let clicks = correction_points(&chosen, &target, &frame, &mut rng);
        assert_eq!(clicks, [Some((16.0 + 3.5 * 2.0, 8.0 + 5.5 * 2.0, 1))]);
    }
}
