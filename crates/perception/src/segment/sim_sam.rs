//! The learned segmenter: SimSam (crates/vision-models), gaze2act's promptable segmenter
//! trained on its simulator, used the way SAM is.
//!
//! - Point prompt ([`Segmenter::at_point`]): a square window around the point (the ego view's
//!   objects are small) goes through the model with one click and multi-mask output; the masks
//!   whose predicted IoU passes come back, finest first.
//! - Automatic mode ([`Segmenter::candidates`]): SAM's automatic mask generator — a grid of
//!   clicks over the image embedded once, each answered with every granularity, kept by
//!   predicted IoU and stability, deduplicated by non-maximum suppression.
//! - Whole objects ([`Segmenter::objects`]): candidates that no larger candidate contains and
//!   that are not the size of a table or a wall.
//! - Mask prompt ([`Segmenter::from_mask`], the tracker): a window around the carried mask,
//!   prompted with the mask's box (single-mask output).

use std::path::{Path, PathBuf};
use std::sync::Mutex;

use gaze2act_messages::PixelPoint;
use gaze2act_vision_models::DeviceChoice;
use gaze2act_vision_models::sam::{self, PromptTensors};
use gaze2act_vision_models::sim_sam::{self, ClickPrompt, SimSam, click_maps};
use image::RgbImage;
use serde::{Deserialize, Serialize};
use tch::{Device, Kind, Tensor};

use super::{AutomaticMasks, Segmenter};
use crate::{Mask, PerceptionError};

const NAME: &str = "sim_sam";

/// Settings of `segmenter: {backend: sim_sam, …}`; every key has a default.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SimSamSegmenterConfig {
    /// The trained model's folder (config.json + model.safetensors). A relative path is looked
    /// up under `GAZE2ACT_ROOT`, the working directory and its ancestors, and this checkout.
    /// Default `models/sim-sam` (the committed one).
    pub model: PathBuf,
    /// Point prompts see a square window around the point, this fraction of the image's shorter
    /// side (1: the whole image). Default 0.45.
    pub point_window: f32,
    /// Point-prompt masks with a lower predicted IoU are dropped (the best one never). Default 0.5.
    pub min_predicted_iou: f32,
    /// Automatic mode: clicks per image side (a `n × n` grid). Default 16.
    pub points_per_side: usize,
    /// Automatic mode: clicks decoded together. Default 64.
    pub points_per_batch: usize,
    /// Automatic mode: fewest predicted IoU, stability score (IoU of the mask thresholded at
    /// ±`stability_offset` logits) and pixels of a kept mask. Defaults 0.7, 0.85, 1.0, 60.
    pub pred_iou_threshold: f32,
    pub stability_threshold: f32,
    pub stability_offset: f32,
    pub min_area_px: usize,
    /// Automatic mode: a mask overlapping a better one by more than this IoU is dropped.
    /// Default 0.7.
    pub nms_iou: f32,
    /// Mask prompts see a square window this many times the prior mask's larger side (at least
    /// 64 px). Default 1.6.
    pub track_window: f32,
    /// Whole objects: a candidate this much inside a larger candidate is a part of it
    /// (default 0.9); candidates above this fraction of the image are surfaces (default 0.25).
    pub contained_fraction: f32,
    pub max_object_fraction: f32,
    /// `cpu`, `cuda` or `auto`. Default cpu.
    pub device: DeviceChoice,
}

impl Default for SimSamSegmenterConfig {
    fn default() -> Self {
        Self {
            model: PathBuf::from("models/sim-sam"),
            point_window: 0.45,
            min_predicted_iou: 0.5,
            points_per_side: 16,
            points_per_batch: 64,
            pred_iou_threshold: 0.7,
            stability_threshold: 0.85,
            stability_offset: 1.0,
            min_area_px: 60,
            nms_iou: 0.7,
            track_window: 1.6,
            contained_fraction: 0.9,
            max_object_fraction: 0.25,
            device: DeviceChoice::Cpu,
        }
    }
}

/// The model folder `path` names: absolute as is, relative against `GAZE2ACT_ROOT`, the working
/// directory and its ancestors, and this checkout; `Err` lists where it looked.
pub fn resolve_model_dir(path: &Path) -> Result<PathBuf, Vec<PathBuf>> {
    if path.is_absolute() {
        return if path.is_dir() {
            Ok(path.to_owned())
        } else {
            Err(vec![path.to_owned()])
        };
    }
    let mut bases: Vec<PathBuf> = Vec::new();
    if let Some(root) = std::env::var_os("GAZE2ACT_ROOT") {
        bases.push(PathBuf::from(root));
    }
    if let Ok(cwd) = std::env::current_dir() {
        bases.extend(cwd.ancestors().map(Path::to_owned));
    }
    bases.push(Path::new(env!("CARGO_MANIFEST_DIR")).join("../.."));
    let tried: Vec<PathBuf> = bases.iter().map(|b| b.join(path)).collect();
    tried
        .iter()
        .find(|p| p.join(sim_sam::CONFIG_FILE).is_file())
        .cloned()
        .ok_or(tried)
}

pub struct SimSamSegmenter {
    // tch modules are Send but not Sync; one call at a time uses the model.
    model: Mutex<SimSam>,
    config: SimSamSegmenterConfig,
    device: Device,
}

/// The low-resolution answers for a set of clicks on one embedded image.
struct Answers {
    /// `[N, k, m, m]` logits.
    logits: Tensor,
    /// `[N, k]`.
    iou: Tensor,
}

impl SimSamSegmenter {
    pub fn new(config: &SimSamSegmenterConfig) -> Result<Self, PerceptionError> {
        let bad = |reason: String| PerceptionError::Backend {
            backend: NAME.into(),
            reason,
        };
        if !(config.point_window > 0.0 && config.point_window <= 1.0) {
            return Err(bad(format!(
                "point_window {} must be in (0, 1]",
                config.point_window
            )));
        }
        if config.points_per_side == 0 || config.points_per_batch == 0 {
            return Err(bad(
                "points_per_side and points_per_batch must be positive".into()
            ));
        }
        let device = config
            .device
            .device()
            .map_err(|e| PerceptionError::backend(NAME, e))?;
        let dir = resolve_model_dir(&config.model).map_err(|tried| {
            bad(format!(
                "no trained model at {} (looked in {}); the checkout ships models/sim-sam, or \
                 train one with `gaze2act train segmenter --config configs/train-segmenter.yml \
                 --out DIR` and set `model: DIR/model`",
                config.model.display(),
                tried
                    .iter()
                    .map(|p| p.display().to_string())
                    .collect::<Vec<_>>()
                    .join(", ")
            ))
        })?;
        let model = SimSam::load(&dir, device).map_err(|e| PerceptionError::backend(NAME, e))?;
        Ok(Self {
            model: Mutex::new(model),
            config: config.clone(),
            device,
        })
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, SimSam> {
        self.model.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Embeds `image` (resized to the model's input, padded) and answers `clicks` (model-input
    /// pixels), `points_per_batch` at a time, with every granularity.
    fn answer(
        &self,
        model: &SimSam,
        pre: &sam::Preprocessed,
        clicks: &[[f32; 2]],
    ) -> Result<Answers, PerceptionError> {
        let err = |e| PerceptionError::backend(NAME, e);
        tch::no_grad(|| {
            let embeddings = model.embed(&pre.pixels).map_err(err)?;
            let mut logits = Vec::new();
            let mut iou = Vec::new();
            for chunk in clicks.chunks(self.config.points_per_batch) {
                let n = chunk.len() as i64;
                let xy: Vec<f32> = chunk.iter().flat_map(|p| [p[0], p[1]]).collect();
                let clicks: Vec<[(f32, f32, i64); 1]> =
                    chunk.iter().map(|p| [(p[0], p[1], 1)]).collect();
                let maps: Vec<ClickPrompt> = clicks
                    .iter()
                    .map(|c| ClickPrompt {
                        points: c,
                        bbox: None,
                    })
                    .collect();
                let prompts = PromptTensors {
                    points: Some(
                        Tensor::from_slice(&xy)
                            .view([n, 1, 1, 2])
                            .to_device(self.device),
                    ),
                    labels: Some(Tensor::ones([n, 1, 1], (Kind::Int64, self.device))),
                    boxes: None,
                    masks: Some(click_maps(&maps, model.config(), None, self.device)),
                };
                let rows = embeddings.expand([n, -1, -1, -1], false);
                let out = model.decode(&rows, &prompts, true).map_err(err)?;
                logits.push(out.masks.squeeze_dim(1));
                iou.push(out.iou_scores.squeeze_dim(1));
            }
            Ok(Answers {
                logits: Tensor::cat(&logits, 0),
                iou: Tensor::cat(&iou, 0),
            })
        })
    }

    /// A square window of `side` (clamped to the image) centred on `(cx, cy)` and kept inside
    /// the image: its top-left corner and side.
    fn window(image: &RgbImage, cx: f32, cy: f32, side: f32) -> (u32, u32, u32) {
        let (w, h) = image.dimensions();
        let side = (side.round() as u32).clamp(1, w.min(h));
        let x0 = (cx - side as f32 / 2.0)
            .round()
            .clamp(0.0, (w - side) as f32) as u32;
        let y0 = (cy - side as f32 / 2.0)
            .round()
            .clamp(0.0, (h - side) as f32) as u32;
        (x0, y0, side)
    }

    /// Low-resolution logits `[m, m]` → a mask of the preprocessed image's original size.
    fn to_mask(&self, logits: &Tensor, pre: &sam::Preprocessed) -> Result<Mask, PerceptionError> {
        let full =
            sam::postprocess_masks(logits, pre).map_err(|e| PerceptionError::backend(NAME, e))?;
        let (h, w) = pre.original_size;
        let bits: Vec<u8> = Vec::<u8>::try_from(full.gt(0.0).to_kind(Kind::Uint8).flatten(0, -1))
            .map_err(|e| PerceptionError::Backend {
            backend: NAME.into(),
            reason: format!("reading a mask back: {e}"),
        })?;
        Mask::from_bitmap(w as u32, h as u32, &bits)
    }
}

fn check_image(image: &RgbImage, what: &'static str) -> Result<(), PerceptionError> {
    let (width, height) = image.dimensions();
    if width == 0 || height == 0 {
        return Err(PerceptionError::EmptyImage {
            what,
            width,
            height,
        });
    }
    Ok(())
}

/// SAM's stability score of logits `[N, m, m]`: the IoU of the masks thresholded at ±offset.
fn stability(logits: &Tensor, offset: f64) -> Tensor {
    let hi = logits
        .gt(offset)
        .sum_dim_intlist([1, 2].as_slice(), false, Kind::Float);
    let lo = logits
        .gt(-offset)
        .sum_dim_intlist([1, 2].as_slice(), false, Kind::Float);
    hi / lo.clamp_min(1.0)
}

fn floats(t: &Tensor) -> Result<Vec<f32>, PerceptionError> {
    Vec::<f32>::try_from(t.to_kind(Kind::Float).to_device(Device::Cpu).flatten(0, -1)).map_err(
        |e| PerceptionError::Backend {
            backend: NAME.into(),
            reason: format!("reading scores back: {e}"),
        },
    )
}

impl Segmenter for SimSamSegmenter {
    fn name(&self) -> &str {
        NAME
    }

    fn candidates(&self, image: &RgbImage) -> Result<Vec<Mask>, PerceptionError> {
        check_image(image, "segmenter input")?;
        let model = self.lock();
        let pre = sim_sam::preprocess(image, model.config(), self.device);
        let (rh, rw) = pre.resized_size;
        let n = self.config.points_per_side;
        let clicks: Vec<[f32; 2]> = (0..n * n)
            .map(|i| {
                let (c, r) = (i % n, i / n);
                [
                    (c as f32 + 0.5) / n as f32 * rw as f32,
                    (r as f32 + 0.5) / n as f32 * rh as f32,
                ]
            })
            .collect();
        let answers = self.answer(&model, &pre, &clicks)?;
        let (rows, k) = (answers.iou.size()[0], answers.iou.size()[1]);
        let m = answers.logits.size()[2];
        let logits = answers.logits.view([rows * k, m, m]);
        let iou = floats(&answers.iou)?;
        let stable = floats(&stability(&logits, f64::from(self.config.stability_offset)))?;
        let mut kept: Vec<(f32, i64)> = (0..(rows * k) as usize)
            .filter(|&i| {
                iou[i] >= self.config.pred_iou_threshold
                    && stable[i] >= self.config.stability_threshold
            })
            .map(|i| (iou[i] * stable[i], i as i64))
            .collect();
        kept.sort_by(|a, b| b.0.total_cmp(&a.0));
        let mut masks: Vec<Mask> = Vec::new();
        for (_, i) in kept {
            let mask = self.to_mask(&logits.get(i), &pre)?;
            if mask.area() < self.config.min_area_px {
                continue;
            }
            if masks.iter().any(|m| m.iou(&mask) > self.config.nms_iou) {
                continue;
            }
            masks.push(mask);
        }
        Ok(masks)
    }

    fn objects(&self, image: &RgbImage) -> Result<Vec<Mask>, PerceptionError> {
        Ok(self.automatic(image)?.objects)
    }

    fn automatic(&self, image: &RgbImage) -> Result<AutomaticMasks, PerceptionError> {
        let candidates = self.candidates(image)?;
        let limit = self.config.max_object_fraction as f64
            * f64::from(image.width())
            * f64::from(image.height());
        let small: Vec<&Mask> = candidates
            .iter()
            .filter(|m| (m.area() as f64) <= limit)
            .collect();
        let objects = small
            .iter()
            .filter(|m| {
                !small.iter().any(|o| {
                    o.area() > m.area() && m.fraction_inside(o) >= self.config.contained_fraction
                })
            })
            .map(|m| (*m).clone())
            .collect();
        Ok(AutomaticMasks {
            candidates,
            objects,
        })
    }

    fn at_point(&self, image: &RgbImage, point: PixelPoint) -> Result<Vec<Mask>, PerceptionError> {
        check_image(image, "segmenter input")?;
        let (w, h) = image.dimensions();
        if !(point.u.is_finite() && point.v.is_finite())
            || point.u < 0.0
            || point.v < 0.0
            || point.u >= w as f32
            || point.v >= h as f32
        {
            return Err(PerceptionError::Invalid {
                what: "point prompt",
                reason: format!("({}, {}) is not inside the {w}×{h} image", point.u, point.v),
            });
        }
        // The window: square, around the point, inside the image where it fits.
        let (x0, y0, side) = Self::window(
            image,
            point.u,
            point.v,
            self.config.point_window * w.min(h) as f32,
        );
        let crop = image::imageops::crop_imm(image, x0, y0, side, side).to_image();
        let model = self.lock();
        let pre = sim_sam::preprocess(&crop, model.config(), self.device);
        let click = pre.to_input_frame([
            f64::from(point.u - x0 as f32),
            f64::from(point.v - y0 as f32),
        ]);
        let answers = self.answer(&model, &pre, &[[click[0] as f32, click[1] as f32]])?;
        let iou = floats(&answers.iou.get(0))?;
        let best = iou
            .iter()
            .enumerate()
            .max_by(|a, b| a.1.total_cmp(b.1))
            .map_or(0, |(i, _)| i);
        let mut masks = Vec::new();
        for (i, &score) in iou.iter().enumerate() {
            if i != best && score < self.config.min_predicted_iou {
                continue;
            }
            let mask = self.to_mask(&answers.logits.get(0).get(i as i64), &pre)?;
            if mask.is_empty() {
                continue;
            }
            masks.push(mask.placed(w, h, x0, y0));
        }
        masks.sort_by_key(Mask::area);
        masks.dedup();
        Ok(masks)
    }

    fn from_mask(&self, image: &RgbImage, prior: &Mask) -> Result<Option<Mask>, PerceptionError> {
        check_image(image, "segmenter input")?;
        let (w, h) = image.dimensions();
        if prior.width() != w || prior.height() != h {
            return Err(PerceptionError::MaskSize {
                what: "prior mask",
                expected: (w, h),
                got: format!("{}×{}", prior.width(), prior.height()),
            });
        }
        let Some(b) = prior.bbox() else {
            return Ok(None);
        };
        let (cx, cy) = ((b.x0 + b.x1) as f32 / 2.0, (b.y0 + b.y1) as f32 / 2.0);
        let longer = b.width().max(b.height()) as f32;
        let (x0, y0, side) =
            Self::window(image, cx, cy, (longer * self.config.track_window).max(64.0));
        let crop = image::imageops::crop_imm(image, x0, y0, side, side).to_image();
        let crop_prior = Mask::from_fn(side, side, |x, y| prior.get(x0 + x, y0 + y));
        let model = self.lock();
        let pre = sim_sam::preprocess(&crop, model.config(), self.device);
        let corner = |x: u32, y: u32| {
            pre.to_input_frame([f64::from(x) - f64::from(x0), f64::from(y) - f64::from(y0)])
        };
        let ([bx0, by0], [bx1, by1]) = (corner(b.x0, b.y0), corner(b.x1, b.y1));
        let err = |e| PerceptionError::backend(NAME, e);
        let logits = tch::no_grad(|| -> Result<Tensor, PerceptionError> {
            let embeddings = model.embed(&pre.pixels).map_err(err)?;
            let boxes = Tensor::from_slice(&[bx0 as f32, by0 as f32, bx1 as f32, by1 as f32])
                .view([1, 1, 4])
                .to_device(self.device);
            // The carried mask as a confident previous answer, plus its box.
            let m = model.config().mask_side() as i64;
            let prior = Tensor::from_slice(crop_prior.bits())
                .view([1, 1, side as i64, side as i64])
                .to_kind(Kind::Float)
                .to_device(self.device)
                .upsample_nearest2d([m, m], None, None)
                * (2.0 * sim_sam::CLICK_LOGIT)
                - sim_sam::CLICK_LOGIT;
            let bbox = [bx0 as f32, by0 as f32, bx1 as f32, by1 as f32];
            let prompt = [ClickPrompt {
                points: &[],
                bbox: Some(bbox),
            }];
            let prompts = PromptTensors {
                points: None,
                labels: None,
                boxes: Some(boxes),
                masks: Some(click_maps(
                    &prompt,
                    model.config(),
                    Some(&prior),
                    self.device,
                )),
            };
            let out = model.decode(&embeddings, &prompts, false).map_err(err)?;
            Ok(out.masks.get(0).get(0).get(0))
        })?;
        let mask = self.to_mask(&logits, &pre)?.placed(w, h, x0, y0);
        Ok((!mask.is_empty()).then_some(mask))
    }
}
