//! The learned segmenter: SimSam (crates/vision-models), gaze2act's promptable segmenter
//! trained on its simulator, used the way SAM is. The same code runs MobileSAM's released
//! weights (`model: mobile-sam`, a model folder with the TinyViT encoder): its clicks go in as
//! SAM's sparse points only, and its masks come at 4 input pixels per mask pixel instead of 2.
//!
//! - Point prompt ([`Segmenter::at_point`]): a square window around the point (the ego view's
//!   objects are small) goes through the model with one click and multi-mask output; the masks
//!   whose predicted IoU passes come back, finest first.
//! - Automatic mode ([`Segmenter::candidates`]): SAM's automatic mask generator — a grid of
//!   clicks over the image embedded once, each answered with every granularity, kept by
//!   predicted IoU and stability, deduplicated by non-maximum suppression. Two changes make
//!   it fit a CPU and the robot view's small objects: the image is embedded zoomed
//!   (`automatic_input_size`), and each click's decoder sees only a window of tokens around
//!   it (`decoder_window`, [`SimSam::decode_windows`]); answers that the window's edge cuts
//!   are surfaces and are dropped. NMS runs on the low-resolution masks, and only the
//!   survivors' windows are brought to full size. An object wider than a window at that zoom
//!   is cut by every one; an optional second pass embeds the frame smaller
//!   (`coarse_input_size`) for it, clicking only where the first found nothing.
//! - Whole objects ([`Segmenter::objects`]): candidates that no larger candidate contains and
//!   that are not the size of a table or a wall; the second pass's only where they hold none
//!   of the first pass's objects (else they are one merged with a neighbour).
//! - Mask prompt ([`Segmenter::at_mask`], the tracker): a window around the carried mask,
//!   embedded smaller than the trained size (`track_input_size`) and decoded placed in the
//!   trained frame, prompted with the mask's box and the mask itself at a weight that leaves
//!   the band between them to the image (`track_prior_logit`), single-mask output.

use std::path::{Path, PathBuf};
use std::sync::Mutex;

use gaze2act_messages::PixelPoint;
use gaze2act_vision_models::DeviceChoice;
use gaze2act_vision_models::sam::{self, PromptTensors};
use gaze2act_vision_models::sim_sam::{self, ClickPrompt, SimSam, TokenWindow, click_maps_in};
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
    /// Point prompts: the window's side at the model's input, pixels (a multiple of 16, at most
    /// the model's trained 384), decoded placed in the trained frame. Default 320: ~25 % faster
    /// than 384 at an ego click IoU median of 0.80 against 0.82 (288: 0.73).
    pub point_input_size: usize,
    /// Point-prompt masks with a lower predicted IoU are dropped (the best one never). Default 0.5.
    pub min_predicted_iou: f32,
    /// Automatic mode: clicks per image side (a `n × n` grid; see `square_spacing`). Default
    /// 20.
    pub points_per_side: usize,
    /// Automatic mode: `points_per_side` clicks along the image's longer side only, and as
    /// many along the shorter side as keep the clicks equally far apart both ways (20 × 15 on a
    /// 4:3 frame instead of 20 × 20: a quarter fewer clicks, none closer than along the long
    /// side). Default true.
    pub square_spacing: bool,
    /// Automatic mode: clicks decoded together. Default 16 (larger batches are slower on a
    /// CPU: their activations leave the cache).
    pub points_per_batch: usize,
    /// Automatic mode: each click's decoder attends to this many image-embedding tokens around
    /// it per side (stride 8 at the model's input; 0: the model's trained grid, 48). A small
    /// window is several times faster, and the answers its edge cuts (surfaces, not objects)
    /// are dropped. Default 16.
    pub decoder_window: usize,
    /// Automatic mode: the image's longer side at the model's input, pixels (a multiple of
    /// 16). Above the model's trained size (384) it is a zoom: small objects cover more
    /// tokens, at the image encoder's cost growing with the area. Default 576.
    pub automatic_input_size: usize,
    /// Automatic mode: a second pass with the frame embedded at this smaller longer side
    /// (pixels, a multiple of 16; 0: none). An object wider than the decoder window at
    /// `automatic_input_size` (a placement bowl) is cut by every window and dropped there; at
    /// the coarser scale it fits one. Its wide answers (`coarse_min_extent`) join the first
    /// pass's where they overlap none of them by more than `nms_iou`, so the finer outlines
    /// are kept. Off by default (0): it costs ~110 ms on 2 CPU threads
    /// (configs/perception-sim-sam-coarse.yml sets 480).
    pub coarse_input_size: usize,
    /// The second pass's clicks along the longer side (spaced as `square_spacing` says).
    /// Default 12: it looks for large objects.
    pub coarse_points_per_side: usize,
    /// The second pass keeps an answer only where its box's longer side is at least this
    /// fraction of a first-pass decoder window's side (in image pixels): a smaller one fits
    /// such a window, and is left to the first pass (floor tiles, slivers). Default 0.5.
    pub coarse_min_extent: f32,
    /// Automatic mode, for speed: the grid is decoded coarse clicks first (every other row
    /// and column), and a later click is not decoded where earlier clicks' finest stable
    /// answers already cover it (it would answer the same masks): one whole answer, or two
    /// answers that their window cuts (surfaces, which may swallow a small object). With the
    /// default 20 × 15 grid about 140 of the 300 clicks are decoded, and the object-level
    /// suites find as many objects as with every click of SAM's 16 × 16 (README, "Learned
    /// segmentation"). Default true.
    pub skip_covered_clicks: bool,
    /// Automatic mode: an answer that its window's edge cuts on one side only (per axis) is
    /// part of an object that may still fit a window: its click is decoded once more in the
    /// window moved that way (the visible part's far edge one token inside it), and kept if
    /// that window holds it whole. Recovers objects near the window's size (bowls) whose
    /// centres no click lands near. Default false.
    pub recentre_cut_answers: bool,
    /// Automatic mode: each mask that survives NMS is prompted once more with its click, its
    /// box and itself (SAM's iterative refinement), in the same window. Default false.
    pub refine_candidates: bool,
    /// Automatic mode: fewest predicted IoU, stability score (IoU of the mask thresholded at
    /// ±`stability_offset` logits) and pixels of a kept mask. Defaults 0.0, 0.6, 1.0, 60:
    /// fitted to the committed model, whose predicted IoU is low on transparent objects even
    /// when its mask is right (SAM's own 0.88/0.95 suit SAM's calibration).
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
    /// Mask prompts: the window's side at the model's input, pixels (a multiple of 16, at most
    /// the model's trained 384); the window is decoded placed in the trained frame. The image
    /// encoder's cost goes with the area: 256 is ~2× faster than 384 and tracks as well
    /// (`eval track`); 224 and below lose the target. Default 256.
    pub track_input_size: usize,
    /// Mask prompts: the carried mask's weight in the dense prompt, logits inside (+) and
    /// outside (−) it, added to the box's ±2. Near the box's own 2 the band between mask and
    /// box is about neutral, so the image decides the rim: fed back frame after frame, a mask
    /// prompted at the confident 8 shrinks (area ×0.92 in 10 steps on the object-level suite,
    /// IoU 0.97 → 0.91) where one near the box's weight holds. The weight is fitted to the
    /// model: 1.5 to the committed `models/sim-sam` (10 steps: IoU 0.92, area ×0.96; at 2 its
    /// answers shrink, area ×0.91, and `eval track` falls to 0.28); the second training
    /// stage's model held at 2 (below about 1.6 its answer was the box's). Default 1.5.
    pub track_prior_logit: f32,
    /// Whole objects: a candidate this much inside a larger candidate is a part of it
    /// (default 0.7: the rim and inside of a cup, which the ego view sees from above, stick
    /// out of the whole cup's mask by a few pixels, and kept as an object they outmatch it);
    /// candidates above this fraction of the image are surfaces (default 0.25).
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
            point_input_size: 320,
            min_predicted_iou: 0.5,
            points_per_side: 20,
            square_spacing: true,
            points_per_batch: 16,
            decoder_window: 16,
            automatic_input_size: 576,
            coarse_input_size: 0,
            coarse_points_per_side: 12,
            coarse_min_extent: 0.5,
            skip_covered_clicks: true,
            recentre_cut_answers: false,
            refine_candidates: false,
            pred_iou_threshold: 0.0,
            stability_threshold: 0.6,
            stability_offset: 1.0,
            min_area_px: 60,
            nms_iou: 0.7,
            track_window: 1.6,
            track_input_size: 256,
            track_prior_logit: 1.5,
            contained_fraction: 0.7,
            max_object_fraction: 0.25,
            device: DeviceChoice::Cpu,
        }
    }
}

/// The model folder `path` names: absolute as is, relative against `GAZE2ACT_ROOT`, the working
/// directory and its ancestors, this checkout, and the pretrained-weights folder
/// (`$GAZE2ACT_DEPS/weights`, where scripts/setup.sh writes `mobile-sam`); `Err` lists where it
/// looked.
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
    bases.push(gaze2act_vision_models::weights::weights_dir());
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

/// An automatic-mode answer that passed the filters: its low-resolution mask where its window
/// lies in the whole frame's low-resolution map (mask pixels, stride 2 at the model's input).
struct Patch {
    score: f32,
    /// The click that made it (input pixels) and its decoder window.
    click: [f32; 2],
    window: TokenWindow,
    /// The window's logits, 4 mask pixels per token.
    logits: Tensor,
    /// `logits > 0`, row-major.
    bits: Vec<bool>,
    area: usize,
    /// The mask's bounding box in the frame's map, `[y0, y1) × [x0, x1)`.
    rows: (usize, usize),
    cols: (usize, usize),
}

impl Patch {
    /// The mask's box in input pixels (`mask_px` per mask pixel, [`sim_sam::Config::mask_stride`]).
    fn input_box(&self, mask_px: f32) -> [f32; 4] {
        [
            mask_px * self.cols.0 as f32,
            mask_px * self.rows.0 as f32,
            mask_px * self.cols.1 as f32,
            mask_px * self.rows.1 as f32,
        ]
    }

    /// The window in the frame's low-resolution map (4 mask pixels per token): top-left
    /// corner and size, `(y0, x0, h, w)`.
    fn rect(&self) -> (usize, usize, usize, usize) {
        window_rect(&self.window)
    }

    /// `None` when the mask is empty.
    fn new(
        score: f32,
        click: [f32; 2],
        window: TokenWindow,
        logits: Tensor,
        bits: Vec<bool>,
    ) -> Option<Self> {
        let (y0, x0, _, w) = window_rect(&window);
        let (rows, cols, area) = mask_bounds(&bits, w)?;
        Some(Patch {
            score,
            click,
            window,
            logits,
            bits,
            area,
            rows: (y0 + rows.0, y0 + rows.1),
            cols: (x0 + cols.0, x0 + cols.1),
        })
    }

    /// IoU of the two low-resolution masks (only their boxes' overlap can intersect).
    fn iou(&self, other: &Patch) -> f32 {
        let (y0, y1) = (self.rows.0.max(other.rows.0), self.rows.1.min(other.rows.1));
        let (x0, x1) = (self.cols.0.max(other.cols.0), self.cols.1.min(other.cols.1));
        let ((ay, ax, _, aw), (by, bx, _, bw)) = (self.rect(), other.rect());
        let mut inter = 0usize;
        for y in y0..y1 {
            let (a, b) = ((y - ay) * aw, (y - by) * bw);
            for x in x0..x1 {
                inter += usize::from(self.bits[a + x - ax] && other.bits[b + x - bx]);
            }
        }
        inter as f32 / (self.area + other.area - inter) as f32
    }
}

/// One click of the automatic mode, in its decoder window; for refinement with a previous
/// answer's logits (the window's size) and box (input pixels).
struct WindowPrompt<'a> {
    click: [f32; 2],
    window: TokenWindow,
    prior: Option<(&'a Tensor, [f32; 4])>,
}

/// A token window in the frame's low-resolution map (4 mask pixels per token):
/// `(y0, x0, h, w)`.
fn window_rect(window: &TokenWindow) -> (usize, usize, usize, usize) {
    (
        4 * window.y0 as usize,
        4 * window.x0 as usize,
        4 * window.h as usize,
        4 * window.w as usize,
    )
}

/// Where the automatic mode's answers lie in the frame's low-resolution map (`mask_px` input
/// pixels per mask pixel), as votes: a click at 2 or more needs no decoding
/// ([`SimSamSegmenterConfig::skip_covered_clicks`]).
struct Coverage {
    side: usize,
    votes: Vec<u8>,
    mask_px: f32,
}

impl Coverage {
    /// An empty map of `side × side` mask pixels (4 per embedding token).
    fn new(side: usize, mask_px: f32) -> Self {
        Self {
            side,
            votes: vec![0; side * side],
            mask_px,
        }
    }

    /// Adds `votes` under a window's mask (`window`'s size, row-major).
    fn add(&mut self, window: &TokenWindow, mask: &[bool], votes: u8) {
        let (y0, x0, _, w) = window_rect(window);
        for (i, _) in mask.iter().enumerate().filter(|(_, b)| **b) {
            let (y, x) = (y0 + i / w, x0 + i % w);
            if y < self.side && x < self.side {
                let v = &mut self.votes[y * self.side + x];
                *v = v.saturating_add(votes);
            }
        }
    }

    /// Whether the input-frame point is covered (2 votes).
    fn at_input(&self, point: [f32; 2]) -> bool {
        let (x, y) = (
            (point[0] / self.mask_px) as usize,
            (point[1] / self.mask_px) as usize,
        );
        x < self.side && y < self.side && self.votes[y * self.side + x] >= 2
    }
}

/// One positive click per prompt row (input pixels), with the rows' mask prompts `[N, 1, ·, ·]`
/// (none for a model without click maps and no previous answer: SAM's `no_mask_embed`).
fn positive_clicks(clicks: &[[f32; 2]], masks: Option<Tensor>, device: Device) -> PromptTensors {
    let n = clicks.len() as i64;
    PromptTensors {
        points: Some(
            Tensor::from_slice(&clicks.concat())
                .view([n, 1, 1, 2])
                .to_device(device),
        ),
        labels: Some(Tensor::ones([n, 1, 1], (Kind::Int64, device))),
        boxes: None,
        masks,
    }
}

/// The whole embedding of one image as one window: decoded placed in the trained frame, which
/// it is when the input has the trained size.
fn whole(embedding: &Tensor) -> Result<TokenWindow, PerceptionError> {
    let (_, _, h, w) = embedding
        .size4()
        .map_err(|e| PerceptionError::backend(NAME, e.into()))?;
    Ok(TokenWindow { y0: 0, x0: 0, h, w })
}

/// The embedding rows and columns that see the image rather than its padding.
fn valid_grid(pre: &sam::Preprocessed, config: &sim_sam::Config) -> (i64, i64) {
    let stride = config.embedding_stride();
    let (rh, rw) = pre.resized_size;
    (rh.div_ceil(stride) as i64, rw.div_ceil(stride) as i64)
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
        if config.automatic_input_size == 0 || !config.automatic_input_size.is_multiple_of(16) {
            return Err(bad(format!(
                "automatic_input_size {} must be a positive multiple of 16",
                config.automatic_input_size
            )));
        }
        if !config.coarse_input_size.is_multiple_of(16)
            || config.coarse_input_size >= config.automatic_input_size
        {
            return Err(bad(format!(
                "coarse_input_size {} must be 0 (no second pass) or a multiple of 16 below \
                 automatic_input_size {}",
                config.coarse_input_size, config.automatic_input_size
            )));
        }
        if !(config.coarse_min_extent.is_finite() && config.coarse_min_extent >= 0.0) {
            return Err(bad(format!(
                "coarse_min_extent {} must be a finite fraction ≥ 0 of a decoder window",
                config.coarse_min_extent
            )));
        }
        if config.points_per_side == 0
            || config.points_per_batch == 0
            || (config.coarse_input_size > 0 && config.coarse_points_per_side == 0)
        {
            return Err(bad(
                "points_per_side, coarse_points_per_side and points_per_batch must be positive"
                    .into(),
            ));
        }
        let device = config
            .device
            .device()
            .map_err(|e| PerceptionError::backend(NAME, e))?;
        let dir = resolve_model_dir(&config.model).map_err(|tried| {
            bad(format!(
                "no trained model at {} (looked in {}); the checkout ships models/sim-sam, \
                 scripts/setup.sh converts MobileSAM's weights to `mobile-sam`, or train one \
                 with `gaze2act train segmenter --config configs/train-segmenter.yml --out DIR` \
                 and set `model: DIR/model`",
                config.model.display(),
                tried
                    .iter()
                    .map(|p| p.display().to_string())
                    .collect::<Vec<_>>()
                    .join(", ")
            ))
        })?;
        let model = SimSam::load(&dir, device).map_err(|e| PerceptionError::backend(NAME, e))?;
        let trained = model.config().image_size;
        for (key, t) in [
            ("point_input_size", config.point_input_size),
            ("track_input_size", config.track_input_size),
        ] {
            if t == 0 || !t.is_multiple_of(16) || t > trained {
                return Err(bad(format!(
                    "{key} {t} must be a positive multiple of 16, at most the model's trained \
                     {trained}"
                )));
            }
        }
        if !(config.track_prior_logit.is_finite() && config.track_prior_logit >= 0.0) {
            return Err(bad(format!(
                "track_prior_logit {} must be a finite number ≥ 0",
                config.track_prior_logit
            )));
        }
        Ok(Self {
            model: Mutex::new(model),
            config: config.clone(),
            device,
        })
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, SimSam> {
        self.model.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Embeds the preprocessed image and answers one positive click (model-input pixels)
    /// with every granularity: logits `[k, m, m]` and their predicted IoUs.
    fn answer(
        &self,
        model: &SimSam,
        pre: &sam::Preprocessed,
        click: [f32; 2],
    ) -> Result<(Tensor, Vec<f32>), PerceptionError> {
        let err = |e| PerceptionError::backend(NAME, e);
        let points = [(click[0], click[1], 1)];
        let map = [ClickPrompt {
            points: &points,
            bbox: None,
        }];
        let out = tch::no_grad(|| -> Result<_, PerceptionError> {
            let embedding = model.embed(&pre.pixels).map_err(err)?;
            let window = whole(&embedding)?;
            let maps = (model.config().click_maps)
                .then(|| click_maps_in(&map, model.config(), None, &window, self.device));
            let prompts = positive_clicks(&[click], maps, self.device);
            model
                .decode_windows(&embedding, &[window], &prompts, true)
                .map_err(err)
        })?;
        Ok((out.masks.get(0).get(0), floats(&out.iou_scores)?))
    }

    /// SAM's automatic mask generator up to NMS: a grid of clicks over the embedded image,
    /// each answered with every granularity inside its decoder window; the answers that pass
    /// the predicted-IoU and stability floors and that the window's edge does not cut.
    fn automatic_patches(
        &self,
        model: &SimSam,
        pre: &sam::Preprocessed,
        embedding: &Tensor,
        points_per_side: usize,
        skip: &dyn Fn([f32; 2]) -> bool,
    ) -> Result<Vec<Patch>, PerceptionError> {
        let stride = model.config().embedding_stride();
        let (rh, rw) = pre.resized_size;
        let grid = (pre.input_size / stride) as i64;
        let valid = valid_grid(pre, model.config());
        let side = match self.config.decoder_window {
            0 => grid,
            s => s as i64,
        }
        .min(model.config().grid() as i64);
        let (cols, rows) = grid_shape(points_per_side, self.config.square_spacing, (rw, rh));
        let click = |c: usize, r: usize| {
            [
                (c as f32 + 0.5) / cols as f32 * rw as f32,
                (r as f32 + 0.5) / rows as f32 * rh as f32,
            ]
        };
        let mut order: Vec<(usize, usize)> =
            (0..cols * rows).map(|i| (i % cols, i / cols)).collect();
        if self.config.skip_covered_clicks {
            // Every other row and column first: the coarse clicks find what the rest may skip.
            let coarse = |&(c, r): &(usize, usize)| c.is_multiple_of(2) && r.is_multiple_of(2);
            order.sort_by_key(|p| !coarse(p));
        }
        let clicks: Vec<[f32; 2]> = order
            .into_iter()
            .map(|(c, r)| click(c, r))
            .filter(|&c| !skip(c))
            .collect();
        let mut covered = self
            .config
            .skip_covered_clicks
            .then(|| Coverage::new(4 * grid as usize, model.config().mask_stride()));
        let mut patches = Vec::new();
        let mut decoded = 0;
        let mut moved = self.config.recentre_cut_answers.then(Vec::new);
        let mut next = clicks.into_iter();
        loop {
            let chunk: Vec<[f32; 2]> = next
                .by_ref()
                .filter(|&c| !covered.as_ref().is_some_and(|m| m.at_input(c)))
                .take(self.config.points_per_batch)
                .collect();
            if chunk.is_empty() {
                break;
            }
            decoded += chunk.len();
            let prompts: Vec<WindowPrompt> = chunk
                .iter()
                .map(|&click| WindowPrompt {
                    click,
                    window: TokenWindow::around(click[0], click[1], side, valid, stride),
                    prior: None,
                })
                .collect();
            let answers = self.decode_patches(
                model,
                embedding,
                &prompts,
                true,
                valid,
                covered.as_mut(),
                moved.as_mut(),
            )?;
            patches.extend(answers.into_iter().map(|(_, p)| p));
        }
        let moved = moved.map(distinct_windows).unwrap_or_default();
        for chunk in moved.chunks(self.config.points_per_batch) {
            let answers = self.decode_patches(model, embedding, chunk, true, valid, None, None)?;
            patches.extend(answers.into_iter().map(|(_, p)| p));
        }
        tracing::debug!(
            "sim_sam automatic: {decoded} of {} clicks decoded, {} again in moved windows",
            cols * rows,
            moved.len()
        );
        Ok(patches)
    }

    /// SAM's iterative refinement of automatic masks: each prompted again, in its window,
    /// with its click, its box and its own logits; an answer the filters refuse keeps the
    /// first one.
    fn refine(
        &self,
        model: &SimSam,
        pre: &sam::Preprocessed,
        embedding: &Tensor,
        patches: Vec<Patch>,
    ) -> Result<Vec<Patch>, PerceptionError> {
        let valid = valid_grid(pre, model.config());
        let px = model.config().mask_stride();
        let mut refined = Vec::with_capacity(patches.len());
        let mut rest = patches.into_iter();
        loop {
            let chunk: Vec<Patch> = rest.by_ref().take(self.config.points_per_batch).collect();
            if chunk.is_empty() {
                break;
            }
            let prompts: Vec<WindowPrompt> = chunk
                .iter()
                .map(|p| WindowPrompt {
                    click: p.click,
                    window: p.window,
                    prior: Some((&p.logits, p.input_box(px))),
                })
                .collect();
            let answers =
                self.decode_patches(model, embedding, &prompts, false, valid, None, None)?;
            drop(prompts);
            // One answer per prompt at most (single-mask output), in the prompts' order.
            let mut answers = answers.into_iter().peekable();
            for (i, p) in chunk.into_iter().enumerate() {
                match answers.next_if(|(at, _)| *at == i).map(|(_, a)| a) {
                    Some(mut a) => {
                        a.score = p.score;
                        refined.push(a);
                    }
                    None => refined.push(p),
                }
            }
        }
        Ok(refined)
    }

    /// Decodes `prompts` in their windows (one size) and keeps the answers that pass the
    /// predicted-IoU and stability floors and that their window's edge does not cut, each
    /// with the index of its prompt. With `covered`, each prompt's finest stable answer votes
    /// there: twice when whole, once when its window cuts it. With `moved`, each answer cut
    /// on one side per axis adds its click in the window moved that way
    /// ([`SimSamSegmenterConfig::recentre_cut_answers`]).
    #[allow(clippy::too_many_arguments)]
    fn decode_patches(
        &self,
        model: &SimSam,
        embedding: &Tensor,
        prompts: &[WindowPrompt],
        multimask: bool,
        valid: (i64, i64),
        mut covered: Option<&mut Coverage>,
        mut moved: Option<&mut Vec<WindowPrompt<'static>>>,
    ) -> Result<Vec<(usize, Patch)>, PerceptionError> {
        let err = |e| PerceptionError::backend(NAME, e);
        let config = model.config();
        let rows = prompts.len() as i64;
        let windows: Vec<TokenWindow> = prompts.iter().map(|p| p.window).collect();
        // A model without click maps gets a mask prompt only as a previous answer (refinement).
        let prompted = config.click_maps || prompts.iter().any(|p| p.prior.is_some());
        let maps = prompted.then(|| {
            let maps: Vec<Tensor> = prompts
                .iter()
                .map(|p| {
                    let points = [(p.click[0], p.click[1], 1)];
                    let prompt = [ClickPrompt {
                        points: &points,
                        bbox: p.prior.map(|(_, b)| b),
                    }];
                    let prior = p.prior.map(|(logits, _)| logits.unsqueeze(0).unsqueeze(0));
                    click_maps_in(&prompt, config, prior.as_ref(), &p.window, self.device)
                })
                .collect();
            Tensor::cat(&maps, 0)
        });
        let clicks: Vec<[f32; 2]> = prompts.iter().map(|p| p.click).collect();
        let tensors = positive_clicks(&clicks, maps, self.device);
        let out = tch::no_grad(|| model.decode_windows(embedding, &windows, &tensors, multimask))
            .map_err(err)?;
        let (h, w) = (4 * windows[0].h, 4 * windows[0].w);
        let k = out.iou_scores.size()[2];
        let logits = out
            .masks
            .reshape([rows * k, h, w])
            .to_kind(Kind::Float)
            .to_device(Device::Cpu);
        let iou = floats(&out.iou_scores)?;
        let stable = floats(&stability(&logits, f64::from(self.config.stability_offset)))?;
        // Every answer's bits in one read.
        let bits: Vec<bool> = read_back(&logits.gt(0.0), "masks")?;
        let pixels = (h * w) as usize;
        let mut patches = Vec::new();
        for (i, prompt) in prompts.iter().enumerate() {
            let mut finest: Option<(usize, &[bool], bool)> = None;
            for j in 0..k as usize {
                let at = i * k as usize + j;
                if iou[at] < self.config.pred_iou_threshold
                    || stable[at] < self.config.stability_threshold
                {
                    continue;
                }
                let mask = &bits[at * pixels..(at + 1) * pixels];
                let sides = CutSides::of(mask, h as usize, w as usize, &prompt.window, valid);
                let cut = sides.any();
                if let (true, Some(out)) = (cut, moved.as_deref_mut()) {
                    out.extend(sides.moved(mask, w as usize, &prompt.window, valid).map(
                        |window| WindowPrompt {
                            click: prompt.click,
                            window,
                            prior: None,
                        },
                    ));
                }
                if covered.is_some() {
                    let area = mask.iter().filter(|b| **b).count();
                    if area > 0 && finest.is_none_or(|(a, _, _)| area < a) {
                        finest = Some((area, mask, cut));
                    }
                }
                if cut {
                    continue;
                }
                patches.extend(
                    Patch::new(
                        iou[at] * stable[at],
                        prompt.click,
                        prompt.window,
                        logits.get(at as i64),
                        mask.to_vec(),
                    )
                    .map(|p| (i, p)),
                );
            }
            if let (Some(cover), Some((_, mask, cut))) = (covered.as_deref_mut(), finest) {
                cover.add(&prompt.window, mask, if cut { 1 } else { 2 });
            }
        }
        Ok(patches)
    }

    /// The automatic mode's candidates: the fine pass's, then those the coarse pass adds
    /// ([`SimSamSegmenterConfig::coarse_input_size`]), which skips clicks on the fine pass's
    /// candidates and keeps answers at least `coarse_min_extent` of a fine window across that
    /// overlap none of them by more than `nms_iou`.
    fn automatic_passes(
        &self,
        image: &RgbImage,
    ) -> Result<(Vec<Mask>, Vec<Mask>), PerceptionError> {
        check_image(image, "segmenter input")?;
        let model = self.lock();
        let fine = self.automatic_pass(
            &model,
            image,
            self.config.automatic_input_size,
            self.config.points_per_side,
            &|_| false,
        )?;
        let mut coarse = Vec::new();
        if self.config.coarse_input_size > 0 {
            let answers = self.automatic_pass(
                &model,
                image,
                self.config.coarse_input_size,
                self.config.coarse_points_per_side,
                &|p| fine.iter().any(|m| m.contains_point(p)),
            )?;
            // A first-pass decoder window's side in image pixels.
            let tokens = match self.config.decoder_window {
                0 => model.config().grid(),
                t => t.min(model.config().grid()),
            };
            let window_px = (tokens * model.config().embedding_stride()) as f32
                * image.width().max(image.height()) as f32
                / self.config.automatic_input_size as f32;
            let min_extent = self.config.coarse_min_extent * window_px;
            for mask in answers {
                let extent = mask.bbox().map_or(0, |b| b.width().max(b.height())) as f32;
                if extent >= min_extent
                    && fine
                        .iter()
                        .chain(&coarse)
                        .all(|m| m.iou(&mask) <= self.config.nms_iou)
                {
                    coarse.push(mask);
                }
            }
            tracing::debug!(
                "sim_sam automatic: {} candidates at {} px, {} more at {} px",
                fine.len(),
                self.config.automatic_input_size,
                coarse.len(),
                self.config.coarse_input_size
            );
        }
        Ok((fine, coarse))
    }

    /// One scale of the automatic mode: the frame embedded at `input_size` (longer side, unpadded),
    /// a grid of `points_per_side` clicks decoded in windows, NMS (and refinement), then the
    /// survivors at the image's size, best first.
    fn automatic_pass(
        &self,
        model: &SimSam,
        image: &RgbImage,
        input_size: usize,
        points_per_side: usize,
        skip: &dyn Fn(PixelPoint) -> bool,
    ) -> Result<Vec<Mask>, PerceptionError> {
        let started = std::time::Instant::now();
        let pre = sam::preprocess(image, input_size, self.device);
        let (oh, ow) = pre.original_size;
        let (rh, rw) = pre.resized_size;
        let to_image = |c: [f32; 2]| {
            PixelPoint::new(c[0] * ow as f32 / rw as f32, c[1] * oh as f32 / rh as f32)
        };
        // The windows stay inside the image, so the padding is never decoded: not embedding
        // it is ~20 % of the encoder's time on a 4:3 frame, at the same candidates.
        let pixels = pre.unpadded_pixels(sim_sam::INPUT_MULTIPLE);
        let embedding =
            tch::no_grad(|| model.embed(&pixels)).map_err(|e| PerceptionError::backend(NAME, e))?;
        let t_embed = started.elapsed();
        let patches = self.automatic_patches(model, &pre, &embedding, points_per_side, &|c| {
            skip(to_image(c))
        })?;
        let (t_grid, answers) = (started.elapsed(), patches.len());
        let mut patches = non_maximum_suppression(patches, self.config.nms_iou);
        if self.config.refine_candidates && !patches.is_empty() {
            patches = self.refine(model, &pre, &embedding, patches)?;
            patches = non_maximum_suppression(patches, self.config.nms_iou);
        }
        let t_nms = started.elapsed();
        let masks = self.full_size(&pre, &patches, model.config().mask_stride())?;
        tracing::debug!(
            "sim_sam automatic at {input_size} px: embedding {t_embed:.1?}, grid {:.1?} \
             ({answers} answers), nms/refine {:.1?} ({} kept), full size {:.1?}",
            t_grid - t_embed,
            t_nms - t_grid,
            patches.len(),
            started.elapsed() - t_nms
        );
        Ok(masks)
    }

    /// The NMS survivors at the image's size: only their windows are upsampled, together.
    fn full_size(
        &self,
        pre: &sam::Preprocessed,
        patches: &[Patch],
        mask_px: f32,
    ) -> Result<Vec<Mask>, PerceptionError> {
        if patches.is_empty() {
            return Ok(Vec::new());
        }
        let (oh, ow) = pre.original_size;
        let (rh, rw) = pre.resized_size;
        // Original pixels per low-resolution mask pixel.
        let px = f64::from(mask_px);
        let (sy, sx) = (px * oh as f64 / rh as f64, px * ow as f64 / rw as f64);
        let (_, _, h, w) = patches[0].rect();
        let (out_h, out_w) = (
            ((h as f64 * sy).round() as i64).max(1),
            ((w as f64 * sx).round() as i64).max(1),
        );
        let windows: Vec<Tensor> = patches
            .iter()
            .map(|p| p.logits.view([1, 1, h as i64, w as i64]))
            .collect();
        let up = Tensor::cat(&windows, 0).upsample_bilinear2d([out_h, out_w], false, None, None);
        let bits: Vec<u8> = read_back(&up.gt(0.0).to_kind(Kind::Uint8), "masks")?;
        let mut masks = Vec::with_capacity(patches.len());
        for (p, one) in patches.iter().zip(bits.chunks((out_h * out_w) as usize)) {
            let window = Mask::from_bitmap(out_w as u32, out_h as u32, one)?;
            let (y0, x0, _, _) = p.rect();
            let (x0, y0) = (
                (x0 as f64 * sx).round() as u32,
                (y0 as f64 * sy).round() as u32,
            );
            let mask = window.placed(ow as u32, oh as u32, x0, y0);
            if mask.area() >= self.config.min_area_px {
                masks.push(mask);
            }
        }
        Ok(masks)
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
        let bits: Vec<u8> = read_back(&full.gt(0.0).to_kind(Kind::Uint8), "a mask")?;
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

/// The automatic grid's clicks per row and per column on an image of `(width, height)`: `n`
/// each way, or with `square` `n` along the longer side and as many along the shorter as keep
/// the spacing equal.
fn grid_shape(n: usize, square: bool, (width, height): (usize, usize)) -> (usize, usize) {
    if !square || width == height {
        return (n, n);
    }
    let shorter =
        |long: usize, short: usize| ((n * short) as f64 / long as f64).round().max(1.0) as usize;
    if width > height {
        (n, shorter(width, height))
    } else {
        (shorter(height, width), n)
    }
}

/// A mask's rows `[y0, y1)`, columns `[x0, x1)` and area.
type Bounds = ((usize, usize), (usize, usize), usize);

/// The bounds of a row-major mask `w` wide; `None` when it is empty.
fn mask_bounds(bits: &[bool], w: usize) -> Option<Bounds> {
    let (mut rows, mut cols, mut area) = ((usize::MAX, 0), (usize::MAX, 0), 0);
    for (i, _) in bits.iter().enumerate().filter(|(_, b)| **b) {
        rows = (rows.0.min(i / w), rows.1.max(i / w + 1));
        cols = (cols.0.min(i % w), cols.1.max(i % w + 1));
        area += 1;
    }
    (area > 0).then_some((rows, cols, area))
}

/// Which edges of its window cut a mask: those it reaches that are not the image's. A cut
/// answer is a piece of something larger than the window.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct CutSides {
    top: bool,
    bottom: bool,
    left: bool,
    right: bool,
}

impl CutSides {
    /// The cut edges of the mask `bits` (`h × w`) decoded in `window`.
    fn of(bits: &[bool], h: usize, w: usize, window: &TokenWindow, valid: (i64, i64)) -> Self {
        let row = |y: usize| (0..w).any(|x| bits[y * w + x]);
        let col = |x: usize| (0..h).any(|y| bits[y * w + x]);
        Self {
            top: window.y0 > 0 && row(0),
            left: window.x0 > 0 && col(0),
            bottom: window.y0 + window.h < valid.0 && row(h - 1),
            right: window.x0 + window.w < valid.1 && col(w - 1),
        }
    }

    fn any(&self) -> bool {
        self.top || self.bottom || self.left || self.right
    }

    /// The window moved towards the cut edges, so that the mask's part on the far side stays
    /// one token inside it; `None` when a cut crosses the window both ways on an axis (it is
    /// larger than any window), the image's edge leaves nowhere to move, or the mask is empty.
    fn moved(
        &self,
        bits: &[bool],
        w: usize,
        window: &TokenWindow,
        valid: (i64, i64),
    ) -> Option<TokenWindow> {
        if (self.top && self.bottom) || (self.left && self.right) {
            return None;
        }
        let (rows, cols, _) = mask_bounds(bits, w)?;
        // Mask pixels to tokens (4 per token), then the new start along one axis.
        let start = |start: i64, len: i64, span: (usize, usize), low: bool, high: bool, n: i64| {
            let shift = if low {
                // Keep the far (high) end one token inside: start = far end + 1 − len.
                (span.1.div_ceil(4) as i64 + 1 - len).min(0)
            } else if high {
                (span.0 as i64 / 4 - 1).max(0)
            } else {
                0
            };
            (start + shift).clamp(0, n - len)
        };
        let y0 = start(window.y0, window.h, rows, self.top, self.bottom, valid.0);
        let x0 = start(window.x0, window.w, cols, self.left, self.right, valid.1);
        (y0 != window.y0 || x0 != window.x0).then_some(TokenWindow { y0, x0, ..*window })
    }
}

/// The moved windows once each: a window within a token of one already listed is dropped.
fn distinct_windows(prompts: Vec<WindowPrompt<'static>>) -> Vec<WindowPrompt<'static>> {
    let mut kept: Vec<WindowPrompt> = Vec::with_capacity(prompts.len());
    for p in prompts {
        let near = |k: &WindowPrompt| {
            (k.window.y0 - p.window.y0).abs() <= 1 && (k.window.x0 - p.window.x0).abs() <= 1
        };
        if !kept.iter().any(near) {
            kept.push(p);
        }
    }
    kept
}

/// The indices of the candidates that are whole objects: at most `limit` pixels (larger ones
/// are surfaces) and not `inside` (a fraction) within a larger candidate of that size, which
/// they are a part of.
fn whole_objects(candidates: &[Mask], limit: f64, inside: f32) -> Vec<usize> {
    let small: Vec<usize> = (0..candidates.len())
        .filter(|&i| (candidates[i].area() as f64) <= limit)
        .collect();
    small
        .iter()
        .copied()
        .filter(|&i| {
            let m = &candidates[i];
            !small.iter().any(|&j| {
                let o = &candidates[j];
                o.area() > m.area() && m.fraction_inside(o) >= inside
            })
        })
        .collect()
}

/// Greedy NMS, best score first, on the low-resolution masks.
fn non_maximum_suppression(mut patches: Vec<Patch>, max_iou: f32) -> Vec<Patch> {
    patches.sort_by(|a, b| b.score.total_cmp(&a.score));
    let mut kept: Vec<Patch> = Vec::new();
    for p in patches {
        if kept.iter().all(|k| k.iou(&p) <= max_iou) {
            kept.push(p);
        }
    }
    kept
}

fn floats(t: &Tensor) -> Result<Vec<f32>, PerceptionError> {
    read_back(&t.to_kind(Kind::Float), "scores")
}

/// A tensor's values, flattened, on the host; `what` names them in the error.
fn read_back<T>(t: &Tensor, what: &str) -> Result<Vec<T>, PerceptionError>
where
    Vec<T>: TryFrom<Tensor, Error = tch::TchError>,
{
    Vec::<T>::try_from(t.to_device(Device::Cpu).flatten(0, -1)).map_err(|e| {
        PerceptionError::Backend {
            backend: NAME.into(),
            reason: format!("reading {what} back: {e}"),
        }
    })
}

impl Segmenter for SimSamSegmenter {
    fn name(&self) -> &str {
        NAME
    }

    fn candidates(&self, image: &RgbImage) -> Result<Vec<Mask>, PerceptionError> {
        let (mut fine, coarse) = self.automatic_passes(image)?;
        fine.extend(coarse);
        Ok(fine)
    }

    fn objects(&self, image: &RgbImage) -> Result<Vec<Mask>, PerceptionError> {
        Ok(self.automatic(image)?.objects)
    }

    fn automatic(&self, image: &RgbImage) -> Result<AutomaticMasks, PerceptionError> {
        let (fine, coarse) = self.automatic_passes(image)?;
        let limit = self.config.max_object_fraction as f64
            * f64::from(image.width())
            * f64::from(image.height());
        let inside = self.config.contained_fraction;
        let mut objects: Vec<Mask> = whole_objects(&fine, limit, inside)
            .into_iter()
            .map(|i| fine[i].clone())
            .collect();
        let fine_objects = objects.len();
        let first_coarse = fine.len();
        let mut candidates = fine;
        candidates.extend(coarse);
        if candidates.len() > first_coarse {
            // A coarse answer is an object only where the fine pass found none: holding one
            // of its objects, it is that object merged with a neighbour.
            for i in whole_objects(&candidates, limit, inside) {
                let m = &candidates[i];
                if i >= first_coarse
                    && !objects[..fine_objects]
                        .iter()
                        .any(|o| o.fraction_inside(m) >= inside)
                {
                    objects.push(m.clone());
                }
            }
        }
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
        let pre = sam::preprocess(&crop, self.config.point_input_size, self.device);
        let click = pre.to_input_frame([
            f64::from(point.u - x0 as f32),
            f64::from(point.v - y0 as f32),
        ]);
        let (logits, iou) = self.answer(&model, &pre, [click[0] as f32, click[1] as f32])?;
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
            let mask = self.to_mask(&logits.get(i as i64), &pre)?;
            if mask.is_empty() {
                continue;
            }
            masks.push(mask.placed(w, h, x0, y0));
        }
        masks.sort_by_key(Mask::area);
        masks.dedup();
        Ok(masks)
    }

    fn at_mask(&self, image: &RgbImage, prior: &Mask) -> Result<Option<Mask>, PerceptionError> {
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
        let pre = sam::preprocess(&crop, self.config.track_input_size, self.device);
        let corner = |x: u32, y: u32| {
            pre.to_input_frame([f64::from(x) - f64::from(x0), f64::from(y) - f64::from(y0)])
        };
        let ([bx0, by0], [bx1, by1]) = (corner(b.x0, b.y0), corner(b.x1, b.y1));
        let bbox = [bx0 as f32, by0 as f32, bx1 as f32, by1 as f32];
        let err = |e| PerceptionError::backend(NAME, e);
        let logits = tch::no_grad(|| -> Result<Tensor, PerceptionError> {
            let embedding = model.embed(&pre.pixels).map_err(err)?;
            let window = whole(&embedding)?;
            let (gh, gw) = (window.h, window.w);
            // The carried mask as a previous answer, ±track_prior_logit, on top of its box's
            // ±BOX_LOGIT (click_maps_in adds it).
            let logit = f64::from(self.config.track_prior_logit);
            let prior = Tensor::from_slice(crop_prior.bits())
                .view([1, 1, side as i64, side as i64])
                .to_kind(Kind::Float)
                .to_device(self.device)
                .upsample_nearest2d([4 * gh, 4 * gw], None, None)
                * (2.0 * logit)
                - logit;
            let prompt = [ClickPrompt {
                points: &[],
                bbox: Some(bbox),
            }];
            let prompts = PromptTensors {
                points: None,
                labels: None,
                boxes: Some(
                    Tensor::from_slice(&bbox)
                        .view([1, 1, 4])
                        .to_device(self.device),
                ),
                masks: Some(click_maps_in(
                    &prompt,
                    model.config(),
                    Some(&prior),
                    &window,
                    self.device,
                )),
            };
            let out = model
                .decode_windows(&embedding, &[window], &prompts, false)
                .map_err(err)?;
            Ok(out.masks.get(0).get(0).get(0))
        })?;
        let mask = self.to_mask(&logits, &pre)?.placed(w, h, x0, y0);
        Ok((!mask.is_empty()).then_some(mask))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_square_spaced_grid_has_fewer_rows_on_a_landscape_frame() {
        assert_eq!(grid_shape(16, false, (576, 432)), (16, 16));
        assert_eq!(grid_shape(16, true, (576, 432)), (16, 12));
        assert_eq!(grid_shape(20, true, (576, 432)), (20, 15));
        assert_eq!(grid_shape(20, true, (432, 576)), (15, 20));
        assert_eq!(grid_shape(3, true, (1000, 10)), (3, 1));
    }

    /// A `side × side`-token window's mask (4 pixels per token) set inside the pixel box
    /// `[y0, y1) × [x0, x1)`.
    fn mask(side: usize, (y0, y1): (usize, usize), (x0, x1): (usize, usize)) -> Vec<bool> {
        let m = 4 * side;
        (0..m * m)
            .map(|i| (y0..y1).contains(&(i / m)) && (x0..x1).contains(&(i % m)))
            .collect()
    }

    #[test]
    fn a_window_moves_towards_the_side_that_cuts_its_answer() {
        let valid = (54, 72);
        let window = TokenWindow {
            y0: 10,
            x0: 20,
            h: 16,
            w: 16,
        };
        // Cut by the top edge only, the mask's bottom at pixel 40 (token 10): the window moves
        // up until that bottom is one token inside it.
        let top = mask(16, (0, 40), (20, 30));
        let sides = CutSides::of(&top, 64, 64, &window, valid);
        assert_eq!(
            sides,
            CutSides {
                top: true,
                bottom: false,
                left: false,
                right: false
            }
        );
        let moved = sides.moved(&top, 64, &window, valid).expect("moved");
        assert_eq!(
            (moved.y0, moved.x0, moved.h, moved.w),
            (10 + 11 - 16, 20, 16, 16)
        );
        // Cut on the right, from pixel 44 (token 11): it moves right to start a token before.
        let right = mask(16, (20, 30), (44, 64));
        let sides = CutSides::of(&right, 64, 64, &window, valid);
        assert!(sides.right && !sides.left && !sides.top && !sides.bottom);
        let moved = sides.moved(&right, 64, &window, valid).expect("moved");
        assert_eq!((moved.y0, moved.x0), (10, 20 + 10));
        // Cut both ways on an axis: larger than any window, nowhere to move.
        let across = mask(16, (0, 64), (20, 30));
        let sides = CutSides::of(&across, 64, 64, &window, valid);
        assert!(sides.top && sides.bottom);
        assert!(sides.moved(&across, 64, &window, valid).is_none());
        // The image's own edge is not a cut, and a move stops at it.
        let corner = TokenWindow {
            y0: 0,
            x0: 0,
            ..window
        };
        let at_edge = mask(16, (0, 40), (0, 10));
        assert!(!CutSides::of(&at_edge, 64, 64, &corner, valid).any());
        let near_edge = TokenWindow { y0: 2, ..window };
        let sides = CutSides::of(&top, 64, 64, &near_edge, valid);
        let moved = sides.moved(&top, 64, &near_edge, valid).expect("moved");
        assert_eq!(moved.y0, 0);
    }

    #[test]
    fn moved_windows_within_a_token_of_another_are_decoded_once() {
        let at = |y0, x0| WindowPrompt {
            click: [0.0, 0.0],
            window: TokenWindow {
                y0,
                x0,
                h: 16,
                w: 16,
            },
            prior: None,
        };
        let kept = distinct_windows(vec![at(5, 5), at(6, 4), at(7, 5), at(5, 5)]);
        let corners: Vec<(i64, i64)> = kept.iter().map(|p| (p.window.y0, p.window.x0)).collect();
        assert_eq!(corners, vec![(5, 5), (7, 5)]);
    }
}
