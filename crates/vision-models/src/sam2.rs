//! SAM 2, Segment Anything in Images and Videos (Ravi et al., 2024), image path: a Hiera image
//! encoder (multi-scale windowed / global attention, query pooling at stage transitions, a
//! windowed absolute positional embedding) with an FPN neck, SAM's prompt encoder, and a
//! two-way-transformer mask decoder that also reads the stride-4 and stride-8 features while
//! upscaling and predicts an object score.
//!
//! Ported from reading transformers' `Sam2Model` (5.27); the struct tree equals the Hub
//! checkpoints' key tree (`shared_image_embedding.*`, `vision_encoder.backbone.*`,
//! `vision_encoder.neck.*`, `prompt_encoder.*`, `mask_decoder.*`, `no_memory_embedding`, as
//! facebook/sam2.1-hiera-{tiny,small,base-plus,large} have them). Where SAM 2's math is SAM v1's,
//! this module uses [`crate::sam`]'s pieces ([`PositionalEmbedding`], [`Activation`], the mask
//! embedding, the ReLU MLP heads, [`Prompt`] / [`PromptTensors`], [`Preprocessed`]); the rest is
//! its own. Differences from SAM v1 worth knowing:
//! - the two positional tables are separate in SAM 2 (transformers does not tie them): the
//!   image-wide one is `shared_image_embedding`, the prompts' is
//!   `prompt_encoder.shared_embedding`; both are loaded;
//! - a box embeds as three tokens (its corners and a not-a-point token), and point labels 2 and
//!   3 (box corners given as points) are accepted;
//! - the mask decoder's output tokens start with `obj_score_token`; its IoU head ends in a
//!   sigmoid; its two-way blocks' MLP is ReLU; all its attentions downsample by
//!   `attention_downsample_rate`;
//! - with single-mask output, `dynamic_multimask_via_stability` (on in the Hub configs) replaces
//!   an unstable single mask by the best of the multimask outputs, as transformers does in eval
//!   mode;
//! - the image path adds `no_memory_embedding` to the lowest-resolution features (what SAM 2
//!   does for a frame without memories), and projects the stride-4 / stride-8 FPN levels with
//!   the decoder's `conv_s0` / `conv_s1` once per image ([`ImageEmbeddings`]);
//! - SAM 2's image processor resizes to 1024×1024 without keeping the aspect ratio (no padding),
//!   and postprocessing is one bilinear resize to the original size.
//!
//! Not ported: the video path (memory attention, memory encoder, object pointers, the
//! `Sam2VideoModel` keys such as `memory_*`, which [`Sam2::load`] ignores), the FPN's sine
//! positional encodings (only the memory path reads them), PerSAM's `attention_similarity` /
//! `target_embedding`, and dropout (inference behaviour only).
//!
//! [`PromptEncoder`] and [`MaskDecoder`] are public and stand alone (their forwards record
//! gradients); [`Sam2`]'s own methods run without gradients.

use std::path::Path;

use image::RgbImage;
use image::imageops::FilterType;
use serde::{Deserialize, Deserializer};
use tch::nn::{self, Module};
use tch::{Device, Kind, Tensor};

use crate::error::{Result, VisionError};
use crate::sam::{
    self, Activation, FeedForward, MaskEmbedding, PIXEL_MEAN, PIXEL_STD, PositionalEmbedding,
    Preprocessed, Prompt, PromptEmbeddings, PromptTensors, TwoWayTransformer, embedding, is_float,
    layer_norm, layer_norm_channels_first, linear,
};
use crate::weights::Checkpoint;

const MODEL: &str = "SAM2";
const WEIGHTS_HINT: &str = "; SAM 2's weights (Apache-2.0) are not fetched by setup.sh: download \
    a facebook/sam2.1-hiera-{tiny,small,base-plus,large} model.safetensors from the Hugging Face \
    Hub and point `weights` at it";

/// The key prefixes of the image path; a checkpoint key under one of them that the model has no
/// variable for is an error, other keys (the video path's) are ignored.
const IMAGE_PATH_PREFIXES: [&str; 5] = [
    "shared_image_embedding.",
    "vision_encoder.",
    "prompt_encoder.",
    "mask_decoder.",
    "no_memory_embedding",
];

/// An `int | [int, int]` config value (transformers accepts both), as `[height, width]`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Pair(pub [usize; 2]);

impl<'de> Deserialize<'de> for Pair {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        #[derive(Deserialize)]
        #[serde(untagged)]
        enum Either {
            One(usize),
            Two([usize; 2]),
        }
        Ok(match Either::deserialize(deserializer)? {
            Either::One(v) => Pair([v, v]),
            Either::Two(v) => Pair(v),
        })
    }
}

/// transformers' `Sam2HieraDetConfig` (the vision config's `backbone_config`); defaults are
/// transformers' (Hiera-T, facebook/sam2.1-hiera-tiny).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(default)]
pub struct HieraConfig {
    /// The patch embedding's width (stage 0's).
    pub hidden_size: usize,
    /// Unused by the model (the stages' heads are `num_attention_heads_per_stage`).
    pub num_attention_heads: usize,
    pub num_channels: usize,
    pub image_size: Pair,
    pub patch_kernel_size: Pair,
    pub patch_stride: Pair,
    pub patch_padding: Pair,
    /// The max-pooling of queries (and of the residual) at the first block of stages
    /// `1..=num_query_pool_stages`.
    pub query_stride: Pair,
    /// The background positional embedding's size, bicubically resized to the stage-0 grid.
    pub window_positional_embedding_background_size: Pair,
    pub num_query_pool_stages: usize,
    pub blocks_per_stage: Vec<usize>,
    pub embed_dim_per_stage: Vec<usize>,
    pub num_attention_heads_per_stage: Vec<usize>,
    /// Attention windows per stage (a stage's first block uses the previous stage's).
    pub window_size_per_stage: Vec<usize>,
    /// Blocks (counted over all stages) with global attention.
    pub global_attention_blocks: Vec<usize>,
    pub mlp_ratio: f64,
    pub hidden_act: Activation,
    pub layer_norm_eps: f64,
    pub initializer_range: f64,
}

impl Default for HieraConfig {
    fn default() -> Self {
        HieraConfig {
            hidden_size: 96,
            num_attention_heads: 1,
            num_channels: 3,
            image_size: Pair([1024, 1024]),
            patch_kernel_size: Pair([7, 7]),
            patch_stride: Pair([4, 4]),
            patch_padding: Pair([3, 3]),
            query_stride: Pair([2, 2]),
            window_positional_embedding_background_size: Pair([7, 7]),
            num_query_pool_stages: 3,
            blocks_per_stage: vec![1, 2, 7, 2],
            embed_dim_per_stage: vec![96, 192, 384, 768],
            num_attention_heads_per_stage: vec![1, 2, 4, 8],
            window_size_per_stage: vec![8, 4, 14, 7],
            global_attention_blocks: vec![5, 7, 9],
            mlp_ratio: 4.0,
            hidden_act: Activation::Gelu,
            layer_norm_eps: 1e-6,
            initializer_range: 0.02,
        }
    }
}

impl HieraConfig {
    pub fn num_blocks(&self) -> usize {
        self.blocks_per_stage.iter().sum()
    }

    /// `(stage, index in the stage)` of every block.
    fn blocks(&self) -> Vec<(usize, usize)> {
        self.blocks_per_stage
            .iter()
            .enumerate()
            .flat_map(|(s, &n)| (0..n).map(move |b| (s, b)))
            .collect()
    }

    pub fn validate(&self) -> Result<()> {
        let n = self.blocks_per_stage.len();
        if n == 0
            || self.embed_dim_per_stage.len() != n
            || self.num_attention_heads_per_stage.len() != n
            || self.window_size_per_stage.len() != n
        {
            return bad(format!(
                "backbone_config: blocks_per_stage, embed_dim_per_stage, \
                 num_attention_heads_per_stage and window_size_per_stage must have one (non-zero) \
                 length, got {n}, {}, {}, {}",
                self.embed_dim_per_stage.len(),
                self.num_attention_heads_per_stage.len(),
                self.window_size_per_stage.len()
            ));
        }
        if self.blocks_per_stage.contains(&0) {
            return bad("backbone_config: every stage needs a block".into());
        }
        if self.embed_dim_per_stage[0] != self.hidden_size {
            return bad(format!(
                "backbone_config: hidden_size {} differs from stage 0's embed dim {}",
                self.hidden_size, self.embed_dim_per_stage[0]
            ));
        }
        for (s, (&d, &h)) in self
            .embed_dim_per_stage
            .iter()
            .zip(&self.num_attention_heads_per_stage)
            .enumerate()
        {
            if h == 0 || d == 0 || !d.is_multiple_of(h) {
                return bad(format!(
                    "backbone_config: stage {s}'s dim {d} is not a positive multiple of its {h} heads"
                ));
            }
        }
        if self.num_query_pool_stages >= n && n > 1 {
            return bad(format!(
                "backbone_config: num_query_pool_stages {} must be below the {n} stages",
                self.num_query_pool_stages
            ));
        }
        let [qh, qw] = self.query_stride.0;
        for s in 1..=self.num_query_pool_stages.min(n - 1) {
            if self.embed_dim_per_stage[s] == self.embed_dim_per_stage[s - 1] {
                return bad(format!(
                    "backbone_config: stage {s} pools its queries, so its dim must differ from \
                     stage {}'s (the residual is pooled with the projection)",
                    s - 1
                ));
            }
            let first: usize = self.blocks_per_stage[..s].iter().sum();
            if self.global_attention_blocks.contains(&first) {
                return bad(format!(
                    "backbone_config: block {first} pools its queries (stage {s}'s first), so it \
                     cannot be global (transformers fails on it too)"
                ));
            }
            let prev_window = self.window_size_per_stage[s - 1];
            if qh == 0 || qh != qw || !prev_window.is_multiple_of(qh) {
                return bad(format!(
                    "backbone_config: query_stride {:?} must be square and divide stage {}'s window {prev_window}",
                    self.query_stride.0,
                    s - 1
                ));
            }
        }
        if let Some(b) = self
            .global_attention_blocks
            .iter()
            .find(|&&b| b >= self.num_blocks())
        {
            return bad(format!(
                "backbone_config: global_attention_blocks has {b}, beyond the {} blocks",
                self.num_blocks()
            ));
        }
        if self.window_size_per_stage[0] == 0 {
            return bad(
                "backbone_config: stage 0's window (pos_embed_window) must be positive".into(),
            );
        }
        Ok(())
    }
}

/// transformers' `Sam2VisionConfig`; defaults are transformers' (Hiera-T).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(default)]
pub struct VisionConfig {
    pub backbone_config: HieraConfig,
    /// The stages' widths, lowest resolution first (the neck's lateral convs' inputs).
    pub backbone_channel_list: Vec<usize>,
    /// `[h, w]` of the feature levels the decoder reads, highest resolution first (stride 4, 8,
    /// 16 of the input).
    pub backbone_feature_sizes: Vec<[usize; 2]>,
    pub fpn_hidden_size: usize,
    pub fpn_kernel_size: usize,
    pub fpn_stride: usize,
    pub fpn_padding: usize,
    /// Levels (stage indices) that add the upsampled lower-resolution level.
    pub fpn_top_down_levels: Vec<usize>,
    pub num_feature_levels: usize,
    // Unused by the model (kept so that a config.json round-trips).
    pub hidden_act: Activation,
    pub layer_norm_eps: f64,
    pub initializer_range: f64,
}

impl Default for VisionConfig {
    fn default() -> Self {
        VisionConfig {
            backbone_config: HieraConfig::default(),
            backbone_channel_list: vec![768, 384, 192, 96],
            backbone_feature_sizes: vec![[256, 256], [128, 128], [64, 64]],
            fpn_hidden_size: 256,
            fpn_kernel_size: 1,
            fpn_stride: 1,
            fpn_padding: 0,
            fpn_top_down_levels: vec![2, 3],
            num_feature_levels: 3,
            hidden_act: Activation::Gelu,
            layer_norm_eps: 1e-6,
            initializer_range: 0.02,
        }
    }
}

impl VisionConfig {
    pub fn validate(&self) -> Result<()> {
        let b = &self.backbone_config;
        b.validate()?;
        let reversed: Vec<usize> = b.embed_dim_per_stage.iter().rev().copied().collect();
        if self.backbone_channel_list != reversed {
            return bad(format!(
                "vision_config: backbone_channel_list {:?} must be embed_dim_per_stage reversed ({reversed:?})",
                self.backbone_channel_list
            ));
        }
        if self.num_feature_levels != 3
            || b.blocks_per_stage.len() < 3
            || self.backbone_feature_sizes.len() != 3
        {
            return bad(format!(
                "vision_config: the mask decoder reads 3 feature levels (num_feature_levels {}, \
                 {} stages, {} backbone_feature_sizes)",
                self.num_feature_levels,
                b.blocks_per_stage.len(),
                self.backbone_feature_sizes.len()
            ));
        }
        if self.fpn_hidden_size == 0 || self.fpn_kernel_size == 0 || self.fpn_stride == 0 {
            return bad(
                "vision_config: fpn_hidden_size, fpn_kernel_size and fpn_stride must be positive"
                    .into(),
            );
        }
        Ok(())
    }
}

/// transformers' `Sam2PromptEncoderConfig`; defaults are transformers'.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(default)]
pub struct PromptEncoderConfig {
    pub hidden_size: usize,
    /// The (square) frame of prompt coordinates, pixels of the model input.
    pub image_size: usize,
    /// `image_size / patch_size` is the image-embedding grid.
    pub patch_size: usize,
    pub mask_input_channels: usize,
    /// Point-type embeddings: 0 negative, 1 positive, 2 and 3 a box's corners.
    pub num_point_embeddings: usize,
    pub hidden_act: Activation,
    pub layer_norm_eps: f64,
    /// The init std of the random Fourier features.
    pub scale: f64,
}

impl Default for PromptEncoderConfig {
    fn default() -> Self {
        PromptEncoderConfig {
            hidden_size: 256,
            image_size: 1024,
            patch_size: 16,
            mask_input_channels: 16,
            num_point_embeddings: 4,
            hidden_act: Activation::Gelu,
            layer_norm_eps: 1e-6,
            scale: 1.0,
        }
    }
}

impl PromptEncoderConfig {
    pub fn image_embedding_size(&self) -> usize {
        self.image_size / self.patch_size.max(1)
    }

    /// The low-resolution mask size (mask inputs and outputs), `4 · image_embedding_size`.
    pub fn mask_input_size(&self) -> usize {
        4 * self.image_embedding_size()
    }

    /// SAM v1's config with the fields its mask embedding reads.
    fn as_sam(&self) -> sam::PromptEncoderConfig {
        sam::PromptEncoderConfig {
            hidden_size: self.hidden_size,
            image_size: self.image_size,
            patch_size: self.patch_size,
            mask_input_channels: self.mask_input_channels,
            num_point_embeddings: self.num_point_embeddings,
            hidden_act: self.hidden_act,
            layer_norm_eps: self.layer_norm_eps,
        }
    }

    pub fn validate(&self) -> Result<()> {
        if self.hidden_size == 0 || !self.hidden_size.is_multiple_of(2) {
            return bad(format!(
                "prompt_encoder_config: hidden_size {} must be positive and even",
                self.hidden_size
            ));
        }
        self.as_sam().validate().map_err(|e| match e {
            VisionError::Config { detail, .. } => VisionError::Config {
                model: MODEL,
                detail,
            },
            other => other,
        })
    }
}

/// transformers' `Sam2MaskDecoderConfig`; defaults are transformers'.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(default)]
pub struct MaskDecoderConfig {
    pub hidden_size: usize,
    /// Unused by the model (its MLPs are ReLU, as in transformers and Meta's SAM 2).
    pub hidden_act: Activation,
    pub mlp_dim: usize,
    /// Two-way blocks (also the depth of their MLPs, as in transformers).
    pub num_hidden_layers: usize,
    pub num_attention_heads: usize,
    /// Of the cross attentions and the final token-to-image attention.
    pub attention_downsample_rate: usize,
    pub num_multimask_outputs: usize,
    pub iou_head_depth: usize,
    pub iou_head_hidden_dim: usize,
    pub dynamic_multimask_via_stability: bool,
    pub dynamic_multimask_stability_delta: f64,
    pub dynamic_multimask_stability_thresh: f64,
}

impl Default for MaskDecoderConfig {
    fn default() -> Self {
        MaskDecoderConfig {
            hidden_size: 256,
            hidden_act: Activation::Gelu,
            mlp_dim: 2048,
            num_hidden_layers: 2,
            num_attention_heads: 8,
            attention_downsample_rate: 2,
            num_multimask_outputs: 3,
            iou_head_depth: 3,
            iou_head_hidden_dim: 256,
            dynamic_multimask_via_stability: true,
            dynamic_multimask_stability_delta: 0.05,
            dynamic_multimask_stability_thresh: 0.98,
        }
    }
}

impl MaskDecoderConfig {
    /// SAM's two-way transformer with SAM 2's key names, MLPs and norms.
    fn two_way(&self) -> sam::TwoWayLayout {
        sam::TwoWayLayout {
            hidden_size: self.hidden_size,
            mlp_dim: self.mlp_dim,
            num_hidden_layers: self.num_hidden_layers,
            num_attention_heads: self.num_attention_heads,
            block_downsample: self.attention_downsample_rate,
            final_downsample: self.attention_downsample_rate,
            out_proj: "o_proj",
            mlp: sam::TwoWayMlp::FeedForward,
            // nn.LayerNorm's default eps, as transformers builds them.
            layer_norm_eps: 1e-5,
        }
    }

    pub fn validate(&self) -> Result<()> {
        let c = self.hidden_size;
        if c == 0 || !c.is_multiple_of(8) {
            return bad(format!(
                "mask_decoder_config: hidden_size {c} must be a positive multiple of 8 (the mask upscaling)"
            ));
        }
        let heads = self.num_attention_heads;
        for rate in [1, self.attention_downsample_rate] {
            if rate == 0 || heads == 0 || c / rate == 0 || !(c / rate).is_multiple_of(heads) {
                return bad(format!(
                    "mask_decoder_config: hidden_size {c} / downsample {rate} is not a multiple of num_attention_heads {heads}"
                ));
            }
        }
        if self.iou_head_depth < 2 || self.num_hidden_layers < 2 || self.num_multimask_outputs == 0
        {
            return bad(format!(
                "mask_decoder_config: iou_head_depth {} and num_hidden_layers {} must be ≥ 2 (they \
                 are MLP depths too) and num_multimask_outputs {} ≥ 1",
                self.iou_head_depth, self.num_hidden_layers, self.num_multimask_outputs
            ));
        }
        Ok(())
    }
}

/// transformers' `Sam2Config` (a Hub `config.json` deserialises into it; unknown fields, such
/// as `model_type` or the video model's memory-attention / memory-encoder keys, are ignored).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(default)]
pub struct Config {
    pub vision_config: VisionConfig,
    pub prompt_encoder_config: PromptEncoderConfig,
    pub mask_decoder_config: MaskDecoderConfig,
    pub initializer_range: f64,
}

impl Default for Config {
    fn default() -> Self {
        Config {
            vision_config: VisionConfig::default(),
            prompt_encoder_config: PromptEncoderConfig::default(),
            mask_decoder_config: MaskDecoderConfig::default(),
            initializer_range: 0.02,
        }
    }
}

impl Config {
    /// facebook/sam2.1-hiera-tiny (transformers' defaults): 96-d, stages [1, 2, 7, 2].
    pub fn hiera_tiny() -> Self {
        Config::default()
    }

    /// facebook/sam2.1-hiera-small: Hiera-T's widths, stages [1, 2, 11, 2].
    pub fn hiera_small() -> Self {
        let mut c = Config::default();
        let b = &mut c.vision_config.backbone_config;
        b.blocks_per_stage = vec![1, 2, 11, 2];
        b.global_attention_blocks = vec![7, 10, 13];
        c
    }

    /// facebook/sam2.1-hiera-base-plus: 112-d, stages [2, 3, 16, 3].
    pub fn hiera_base_plus() -> Self {
        Config::hiera(
            [112, 224, 448, 896],
            [2, 3, 16, 3],
            [12, 16, 20],
            [14, 14],
            [8, 4, 14, 7],
        )
    }

    /// facebook/sam2.1-hiera-large: 144-d, stages [2, 6, 36, 4].
    pub fn hiera_large() -> Self {
        Config::hiera(
            [144, 288, 576, 1152],
            [2, 6, 36, 4],
            [23, 33, 43],
            [7, 7],
            [8, 4, 16, 8],
        )
    }

    fn hiera(
        dims: [usize; 4],
        blocks: [usize; 4],
        global: [usize; 3],
        background: [usize; 2],
        windows: [usize; 4],
    ) -> Self {
        let mut c = Config::default();
        c.vision_config.backbone_config = HieraConfig {
            hidden_size: dims[0],
            embed_dim_per_stage: dims.to_vec(),
            num_attention_heads_per_stage: vec![2, 4, 8, 16],
            blocks_per_stage: blocks.to_vec(),
            global_attention_blocks: global.to_vec(),
            window_positional_embedding_background_size: Pair(background),
            window_size_per_stage: windows.to_vec(),
            ..HieraConfig::default()
        };
        c.vision_config.backbone_channel_list = dims.iter().rev().copied().collect();
        c
    }

    /// Reads a Hub `config.json`.
    pub fn from_json_file(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|source| VisionError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        serde_json::from_str(&text).map_err(|e| VisionError::Config {
            model: MODEL,
            detail: format!("{}: {e}", path.display()),
        })
    }

    pub fn validate(&self) -> Result<()> {
        let (v, p, d) = (
            &self.vision_config,
            &self.prompt_encoder_config,
            &self.mask_decoder_config,
        );
        v.validate()?;
        p.validate()?;
        d.validate()?;
        let widths = [v.fpn_hidden_size, p.hidden_size, d.hidden_size];
        if widths.iter().any(|&w| w != widths[0]) {
            return bad(format!(
                "the FPN (fpn_hidden_size {}), the prompt encoder ({}) and the decoder ({}) must \
                 have one width",
                widths[0], widths[1], widths[2]
            ));
        }
        let g = p.image_embedding_size();
        let sizes = &v.backbone_feature_sizes;
        if sizes[2] != [g, g] || sizes[1] != [2 * g, 2 * g] || sizes[0] != [4 * g, 4 * g] {
            return bad(format!(
                "backbone_feature_sizes {sizes:?} must be 4×, 2× and 1× the prompt encoder's \
                 {g}² image-embedding grid (the decoder's upscaling)"
            ));
        }
        Ok(())
    }
}

fn bad<T>(detail: String) -> Result<T> {
    Err(VisionError::Config {
        model: MODEL,
        detail,
    })
}

fn conv2d(vs: nn::Path, n_in: usize, n_out: usize, k: Pair, stride: Pair, pad: Pair) -> nn::Conv2D {
    let [kh, kw] = k.0;
    nn::conv(
        vs,
        n_in as i64,
        n_out as i64,
        [kh as i64, kw as i64],
        nn::ConvConfigND::<[i64; 2]> {
            stride: [stride.0[0] as i64, stride.0[1] as i64],
            padding: [pad.0[0] as i64, pad.0[1] as i64],
            ..Default::default()
        },
    )
}

// ------------------------------------------------------------------------------------------
// Hiera image encoder.

/// `[B, H, W, C]` max-pooled by `stride` (transformers' `do_pool`).
fn pool(xs: &Tensor, stride: Option<[i64; 2]>) -> Tensor {
    match stride {
        None => xs.shallow_clone(),
        Some(s) => xs
            .permute([0, 3, 1, 2])
            .max_pool2d(s, s, [0, 0], [1, 1], false)
            .permute([0, 2, 3, 1]),
    }
}

/// `[B, H, W, C]` → `[B · nW, ws, ws, C]` windows, zero-padded bottom-right; and the padded size.
fn window_partition(xs: &Tensor, ws: i64) -> (Tensor, (i64, i64)) {
    let s = xs.size();
    let (b, h, w, c) = (s[0], s[1], s[2], s[3]);
    let (hp, wp) = (h + (ws - h % ws) % ws, w + (ws - w % ws) % ws);
    let windows = xs
        .constant_pad_nd([0, 0, 0, wp - w, 0, hp - h])
        .reshape([b, hp / ws, ws, wp / ws, ws, c])
        .permute([0, 1, 3, 2, 4, 5])
        .reshape([-1, ws, ws, c]);
    (windows, (hp, wp))
}

fn window_unpartition(windows: &Tensor, ws: i64, padded: (i64, i64), size: (i64, i64)) -> Tensor {
    let (hp, wp) = padded;
    let (nh, nw) = (hp / ws, wp / ws);
    let b = windows.size()[0] / (nh * nw);
    windows
        .reshape([b, nh, nw, ws, ws, -1])
        .permute([0, 1, 3, 2, 4, 5])
        .reshape([b, hp, wp, -1])
        .narrow(1, 0, size.0)
        .narrow(2, 0, size.1)
}

struct MultiScaleAttention {
    qkv: nn::Linear,
    proj: nn::Linear,
    num_heads: i64,
    query_stride: Option<[i64; 2]>,
}

impl MultiScaleAttention {
    /// `[B, H, W, dim]` → `[B, H', W', dim_out]` (H' = H / stride with query pooling).
    fn forward(&self, xs: &Tensor) -> Tensor {
        let s = xs.size();
        let (b, mut h, mut w) = (s[0], s[1], s[2]);
        let nh = self.num_heads;
        let qkv = self.qkv.forward(xs).reshape([b, h * w, 3, nh, -1]);
        let (mut q, k, v) = (qkv.select(2, 0), qkv.select(2, 1), qkv.select(2, 2));
        if self.query_stride.is_some() {
            let pooled = pool(&q.reshape([b, h, w, -1]), self.query_stride);
            (h, w) = (pooled.size()[1], pooled.size()[2]);
            q = pooled.reshape([b, h * w, nh, -1]);
        }
        let head_dim = k.size()[3];
        let out = Tensor::scaled_dot_product_attention(
            &q.transpose(1, 2),
            &k.transpose(1, 2),
            &v.transpose(1, 2),
            None::<Tensor>,
            0.0,
            false,
            (head_dim as f64).powf(-0.5),
            false,
        );
        self.proj
            .forward(&out.transpose(1, 2).reshape([b, h, w, -1]))
    }
}

/// transformers' `Sam2FeedForward` with 2 layers and the backbone's activation.
struct HieraMlp {
    proj_in: nn::Linear,
    proj_out: nn::Linear,
    act: Activation,
}

impl HieraMlp {
    fn forward(&self, xs: &Tensor) -> Tensor {
        self.proj_out
            .forward(&self.act.apply(&self.proj_in.forward(xs)))
    }
}

struct MultiScaleBlock {
    layer_norm1: nn::LayerNorm,
    attn: MultiScaleAttention,
    layer_norm2: nn::LayerNorm,
    mlp: HieraMlp,
    /// When the width changes (a stage's first block).
    proj: Option<nn::Linear>,
    window_size: i64,
    query_stride: Option<[i64; 2]>,
}

impl MultiScaleBlock {
    fn new(vs: nn::Path, c: &HieraConfig, stage: usize, block: usize, index: usize) -> Self {
        let first = stage > 0 && block == 0;
        let dim = c.embed_dim_per_stage[if first { stage - 1 } else { stage }];
        let dim_out = c.embed_dim_per_stage[stage];
        let window = if c.global_attention_blocks.contains(&index) {
            0
        } else {
            c.window_size_per_stage[if first { stage - 1 } else { stage }]
        };
        let query_stride = (first && stage <= c.num_query_pool_stages)
            .then(|| [c.query_stride.0[0] as i64, c.query_stride.0[1] as i64]);
        let eps = c.layer_norm_eps;
        let hidden = (dim_out as f64 * c.mlp_ratio) as usize;
        MultiScaleBlock {
            layer_norm1: layer_norm(&vs / "layer_norm1", dim, eps),
            attn: MultiScaleAttention {
                qkv: linear(&vs / "attn" / "qkv", dim, 3 * dim_out, true),
                proj: linear(&vs / "attn" / "proj", dim_out, dim_out, true),
                num_heads: c.num_attention_heads_per_stage[stage] as i64,
                query_stride,
            },
            layer_norm2: layer_norm(&vs / "layer_norm2", dim_out, eps),
            mlp: HieraMlp {
                proj_in: linear(&vs / "mlp" / "proj_in", dim_out, hidden, true),
                proj_out: linear(&vs / "mlp" / "proj_out", hidden, dim_out, true),
                act: c.hidden_act,
            },
            proj: (dim != dim_out).then(|| linear(&vs / "proj", dim, dim_out, true)),
            window_size: window as i64,
            query_stride,
        }
    }

    /// `[B, H, W, dim]` → `[B, H', W', dim_out]`.
    fn forward(&self, xs: &Tensor) -> Tensor {
        let normed = self.layer_norm1.forward(xs);
        let residual = match &self.proj {
            Some(proj) => pool(&proj.forward(&normed), self.query_stride),
            None => xs.shallow_clone(),
        };
        let ws = self.window_size;
        let attended = if ws > 0 {
            let (windows, _) = window_partition(&normed, ws);
            let out = self.attn.forward(&windows);
            // After query pooling the windows (and the grid) shrink by the stride.
            let ws_out = ws / self.query_stride.map_or(1, |s| s[0]);
            let rs = residual.size();
            let (h, w) = (rs[1], rs[2]);
            let padded = (
                h + (ws_out - h % ws_out) % ws_out,
                w + (ws_out - w % ws_out) % ws_out,
            );
            window_unpartition(&out, ws_out, padded, (h, w))
        } else {
            self.attn.forward(&normed)
        };
        let xs = residual + attended;
        &xs + self.mlp.forward(&self.layer_norm2.forward(&xs))
    }
}

/// The Hiera trunk (`vision_encoder.backbone`): pixels → each stage's last output
/// `[B, H_s, W_s, C_s]`.
struct HieraBackbone {
    /// `patch_embed.projection`.
    patch_embed: nn::Conv2D,
    /// `[1, C, bh, bw]`, bicubically resized to the grid.
    pos_embed: Tensor,
    /// `[1, C, ws0, ws0]`, tiled over the grid.
    pos_embed_window: Tensor,
    blocks: Vec<MultiScaleBlock>,
    stage_ends: Vec<usize>,
}

impl HieraBackbone {
    fn new(vs: nn::Path, c: &HieraConfig) -> Self {
        let d = c.hidden_size as i64;
        let [bh, bw] = c.window_positional_embedding_background_size.0;
        let ws0 = c.window_size_per_stage[0] as i64;
        let blocks = &vs / "blocks";
        let mut stage_ends = Vec::new();
        let mut end = 0;
        for &n in &c.blocks_per_stage {
            end += n;
            stage_ends.push(end - 1);
        }
        HieraBackbone {
            patch_embed: conv2d(
                &vs / "patch_embed" / "projection",
                c.num_channels,
                c.hidden_size,
                c.patch_kernel_size,
                c.patch_stride,
                c.patch_padding,
            ),
            pos_embed: vs.zeros("pos_embed", &[1, d, bh as i64, bw as i64]),
            pos_embed_window: vs.zeros("pos_embed_window", &[1, d, ws0, ws0]),
            blocks: c
                .blocks()
                .into_iter()
                .enumerate()
                .map(|(i, (stage, block))| MultiScaleBlock::new(&blocks / i, c, stage, block, i))
                .collect(),
            stage_ends,
        }
    }

    fn forward(&self, pixels: &Tensor) -> Result<Vec<Tensor>> {
        let xs = self.patch_embed.forward(pixels).permute([0, 2, 3, 1]);
        let (h, w) = (xs.size()[1], xs.size()[2]);
        let ws0 = self.pos_embed_window.size()[2];
        if h % ws0 != 0 || w % ws0 != 0 {
            return Err(VisionError::shape(
                MODEL,
                "patch grid",
                format!("a multiple of stage 0's window {ws0} (pos_embed_window is tiled)"),
                (h, w),
            ));
        }
        let pos = self.pos_embed.upsample_bicubic2d([h, w], false, None, None)
            + self.pos_embed_window.tile([1, 1, h / ws0, w / ws0]);
        let mut xs = xs + pos.permute([0, 2, 3, 1]);
        let mut stages = Vec::with_capacity(self.stage_ends.len());
        for (i, block) in self.blocks.iter().enumerate() {
            xs = block.forward(&xs);
            if self.stage_ends.contains(&i) {
                stages.push(xs.shallow_clone());
            }
        }
        Ok(stages)
    }
}

/// The FPN neck (`vision_encoder.neck`): 1×1 lateral convs to `fpn_hidden_size`, top-down
/// nearest-neighbour ×2 additions at `fpn_top_down_levels`.
struct Neck {
    /// `convs[j]` reads stage `n − j` (lowest resolution first).
    convs: Vec<nn::Conv2D>,
    top_down_levels: Vec<usize>,
    num_feature_levels: usize,
}

impl Neck {
    fn new(vs: nn::Path, c: &VisionConfig) -> Self {
        let convs = &vs / "convs";
        let (k, s, p) = (
            Pair([c.fpn_kernel_size; 2]),
            Pair([c.fpn_stride; 2]),
            Pair([c.fpn_padding; 2]),
        );
        Neck {
            convs: c
                .backbone_channel_list
                .iter()
                .enumerate()
                .map(|(j, &n_in)| conv2d(&convs / j, n_in, c.fpn_hidden_size, k, s, p))
                .collect(),
            top_down_levels: c.fpn_top_down_levels.clone(),
            num_feature_levels: c.num_feature_levels,
        }
    }

    /// The stages' outputs → the first `num_feature_levels` levels `[B, C, H_i, W_i]`, highest
    /// resolution first.
    fn forward(&self, stages: &[Tensor]) -> Vec<Tensor> {
        let n = stages.len() - 1;
        let mut levels: Vec<Option<Tensor>> = (0..=n).map(|_| None).collect();
        let mut prev: Option<Tensor> = None;
        for i in (0..=n).rev() {
            let lateral = self.convs[n - i].forward(&stages[i].permute([0, 3, 1, 2]));
            let features = match &prev {
                Some(p) if self.top_down_levels.contains(&i) && i != n => {
                    lateral
                        + p.upsample_nearest2d(
                            [2 * p.size()[2], 2 * p.size()[3]],
                            Some(2.0),
                            Some(2.0),
                        )
                }
                _ => lateral,
            };
            levels[i] = Some(features.shallow_clone());
            prev = Some(features);
        }
        levels
            .into_iter()
            .take(self.num_feature_levels)
            .map(|l| l.expect("every level is computed"))
            .collect()
    }
}

/// The image encoder (`vision_encoder`): `[B, 3, S, S]` pixels → the FPN levels the decoder reads,
/// `[B, C, S/4, S/4]`, `[B, C, S/8, S/8]`, `[B, C, S/16, S/16]` (before the decoder's
/// `conv_s0` / `conv_s1` and `no_memory_embedding`; see [`Sam2::image_embeddings`]).
pub struct VisionEncoder {
    backbone: HieraBackbone,
    neck: Neck,
    config: VisionConfig,
}

impl VisionEncoder {
    pub fn new(vs: nn::Path, c: &VisionConfig) -> Result<Self> {
        c.validate()?;
        Ok(VisionEncoder {
            backbone: HieraBackbone::new(&vs / "backbone", &c.backbone_config),
            neck: Neck::new(&vs / "neck", c),
            config: c.clone(),
        })
    }

    /// `pixels` `[B ≥ 1, num_channels, H, W]` float (normalised, see [`preprocess`]); any size
    /// whose FPN levels come out as `backbone_feature_sizes` (1024² for the Hub configs).
    /// Records gradients.
    pub fn forward(&self, pixels: &Tensor) -> Result<Vec<Tensor>> {
        let b = &self.config.backbone_config;
        let size = pixels.size();
        if !is_float(pixels) || size.len() != 4 || size[0] < 1 || size[1] != b.num_channels as i64 {
            return Err(VisionError::shape(
                MODEL,
                "pixels",
                format!("float [B ≥ 1, {}, H, W]", b.num_channels),
                format!("{:?} {size:?}", pixels.kind()),
            ));
        }
        let ws = &self.backbone.patch_embed.ws;
        let pixels = pixels.to_device(ws.device()).to_kind(ws.kind());
        let stages = self.backbone.forward(&pixels)?;
        let levels = self.neck.forward(&stages);
        for (level, expected) in levels.iter().zip(&self.config.backbone_feature_sizes) {
            let s = level.size();
            if [s[2], s[3]] != [expected[0] as i64, expected[1] as i64] {
                return Err(VisionError::shape(
                    MODEL,
                    "pixels",
                    format!(
                        "a size whose FPN levels are backbone_feature_sizes {:?} (1024² for the Hub configs)",
                        self.config.backbone_feature_sizes
                    ),
                    size,
                ));
            }
        }
        Ok(levels)
    }
}

// ------------------------------------------------------------------------------------------
// Prompt encoder.

/// The prompt encoder (`prompt_encoder`), with its own positional table
/// (`prompt_encoder.shared_embedding`, separate from the model's `shared_image_embedding`).
pub struct PromptEncoder {
    shared_embedding: PositionalEmbedding,
    mask_embed: MaskEmbedding,
    no_mask_embed: Tensor,
    /// `[num_point_embeddings, C]`.
    point_embed: Tensor,
    not_a_point_embed: Tensor,
    hidden_size: i64,
    /// `(height, width)` of the prompt coordinates' frame.
    input_size: (i64, i64),
}

impl PromptEncoder {
    pub fn new(vs: nn::Path, c: &PromptEncoderConfig) -> Result<Self> {
        c.validate()?;
        Ok(PromptEncoder {
            shared_embedding: PositionalEmbedding::new(
                &vs / "shared_embedding",
                c.hidden_size / 2,
                c.scale,
            ),
            mask_embed: MaskEmbedding::new(&vs / "mask_embed", &c.as_sam()),
            no_mask_embed: embedding(&vs, "no_mask_embed", 1, c.hidden_size),
            point_embed: embedding(&vs, "point_embed", c.num_point_embeddings, c.hidden_size),
            not_a_point_embed: embedding(&vs, "not_a_point_embed", 1, c.hidden_size),
            hidden_size: c.hidden_size as i64,
            input_size: (c.image_size as i64, c.image_size as i64),
        })
    }

    /// Another frame for prompt coordinates (`(height, width)` pixels) than `image_size`².
    pub fn with_input_size(mut self, height: i64, width: i64) -> Self {
        self.input_size = (height, width);
        self
    }

    pub fn input_size(&self) -> (i64, i64) {
        self.input_size
    }

    pub fn positional_embedding(&self) -> &PositionalEmbedding {
        &self.shared_embedding
    }

    /// Embeds `prompts` (see [`PromptTensors`]; labels may also be 2 and 3, a box's corners
    /// given as points) for an `(h, w)` image-embedding grid (mask inputs must be `4h × 4w`;
    /// [`Sam2::decode_tensors`] resizes others). Sparse: points (one −1 padding point appended
    /// without boxes), then three tokens per box. Records gradients.
    pub fn forward(&self, prompts: &PromptTensors, grid: (i64, i64)) -> Result<PromptEmbeddings> {
        let batch = self.check(prompts, grid)?;
        let device = self.no_mask_embed.device();
        let mut sparse = None;
        if let Some(points) = &prompts.points {
            let labels = prompts.labels.as_ref().ok_or_else(|| {
                VisionError::shape(MODEL, "labels", "labels with the points", "none")
            })?;
            sparse = Some(self.embed_points(
                &points.to_device(device),
                &labels.to_device(device),
                prompts.boxes.is_none(),
            ));
        }
        if let Some(boxes) = &prompts.boxes {
            let corners = self.embed_boxes(&boxes.to_device(device));
            sparse = Some(match sparse {
                None => corners,
                Some(points) => Tensor::cat(&[points, corners], 2),
            });
        }
        let dense = match &prompts.masks {
            Some(masks) => self
                .mask_embed
                .forward(&masks.to_device(device).to_kind(self.no_mask_embed.kind())),
            None => self
                .no_mask_embed
                .reshape([1, -1, 1, 1])
                .expand([batch, self.hidden_size, grid.0, grid.1], false),
        };
        Ok(PromptEmbeddings { sparse, dense })
    }

    /// Shape checks; returns B (1 without any prompt).
    fn check(&self, prompts: &PromptTensors, grid: (i64, i64)) -> Result<i64> {
        if grid.0 <= 0 || grid.1 <= 0 {
            return Err(VisionError::shape(MODEL, "grid", "positive (h, w)", grid));
        }
        let mut bp: Option<(i64, i64)> = None;
        if let Some(points) = &prompts.points {
            let s = points.size();
            if !is_float(points) || s.len() != 4 || s[3] != 2 || s.contains(&0) {
                return Err(VisionError::shape(
                    MODEL,
                    "points",
                    "float [B, P, N, 2]",
                    format!("{:?} {s:?}", points.kind()),
                ));
            }
            let expected = [s[0], s[1], s[2]];
            match &prompts.labels {
                Some(l) if l.size() == expected => {
                    let n = self.point_embed.size()[0];
                    let l = l.to_kind(Kind::Int64);
                    let ok = l.eq(-10).logical_or(&l.ge(-1).logical_and(&l.lt(n)));
                    if ok.all().int64_value(&[]) == 0 {
                        return Err(VisionError::shape(
                            MODEL,
                            "labels",
                            format!("−10, −1 or 0..{n}"),
                            Vec::<i64>::try_from(&l.flatten(0, -1)).unwrap_or_default(),
                        ));
                    }
                }
                other => {
                    return Err(VisionError::shape(
                        MODEL,
                        "labels",
                        format!("{expected:?} (the points' B, P, N)"),
                        other.as_ref().map(Tensor::size),
                    ));
                }
            }
            bp = Some((s[0], s[1]));
        } else if prompts.labels.is_some() {
            return Err(VisionError::shape(
                MODEL,
                "labels",
                "no labels without points",
                prompts.labels.as_ref().map(Tensor::size),
            ));
        }
        if let Some(boxes) = &prompts.boxes {
            let s = boxes.size();
            let fits = bp.is_none_or(|(b, p)| s.len() == 3 && s[0] == b && s[1] == p);
            if !is_float(boxes) || s.len() != 3 || s[2] != 4 || s[0] == 0 || s[1] == 0 || !fits {
                return Err(VisionError::shape(
                    MODEL,
                    "boxes",
                    "float [B, P, 4], B and P those of the points",
                    format!("{:?} {s:?}", boxes.kind()),
                ));
            }
            bp = Some((s[0], s[1]));
        }
        if let Some(masks) = &prompts.masks {
            let s = masks.size();
            let batch_ok = bp.is_none_or(|(b, _)| s.first() == Some(&b));
            if !is_float(masks)
                || s.len() != 4
                || s[0] == 0
                || s[1] != 1
                || s[2] != 4 * grid.0
                || s[3] != 4 * grid.1
                || !batch_ok
            {
                return Err(VisionError::shape(
                    MODEL,
                    "masks",
                    format!("float [B, 1, {}, {}] (4× the grid)", 4 * grid.0, 4 * grid.1),
                    format!("{:?} {s:?}", masks.kind()),
                ));
            }
            if bp.is_none() {
                bp = Some((s[0], 1));
            }
        }
        Ok(bp.map_or(1, |(b, _)| b))
    }

    fn normalise(&self, coords: &Tensor) -> Tensor {
        let (h, w) = self.input_size;
        let frame = Tensor::from_slice(&[w as f32, h as f32])
            .to_kind(coords.kind())
            .to_device(coords.device());
        coords / frame
    }

    fn embed_points(&self, points: &Tensor, labels: &Tensor, pad: bool) -> Tensor {
        let points = points.to_kind(Kind::Float) + 0.5;
        let labels = labels.to_kind(Kind::Int64);
        let (points, labels) = if pad {
            let s = points.size();
            let zeros = Tensor::zeros([s[0], s[1], 1, 2], (points.kind(), points.device()));
            let pad_label = Tensor::full([s[0], s[1], 1], -1, (Kind::Int64, labels.device()));
            (
                Tensor::cat(&[points, zeros], 2),
                Tensor::cat(&[labels, pad_label], 2),
            )
        } else {
            (points, labels)
        };
        let embedded = self.shared_embedding.forward(&self.normalise(&points));
        let is = |value: i64| labels.eq(value).unsqueeze(-1);
        let embedded = self
            .not_a_point_embed
            .expand_as(&embedded)
            .where_self(&is(-1), &embedded);
        let embedded = embedded.zeros_like().where_self(&is(-10), &embedded);
        let kinds = self
            .point_embed
            .index_select(0, &labels.clamp_min(0).flatten(0, -1))
            .view_as(&embedded);
        let valid = labels.ge(0).unsqueeze(-1).to_kind(embedded.kind());
        embedded + kinds * valid
    }

    fn embed_boxes(&self, boxes: &Tensor) -> Tensor {
        let s = boxes.size();
        let corners = (boxes.to_kind(Kind::Float) + 0.5).reshape([s[0], s[1], 2, 2]);
        let embedded = self.shared_embedding.forward(&self.normalise(&corners));
        let embedded = embedded + self.point_embed.narrow(0, 2, 2);
        let pad = self
            .not_a_point_embed
            .reshape([1, 1, 1, -1])
            .expand([s[0], s[1], 1, self.hidden_size], false);
        Tensor::cat(&[embedded, pad.to_kind(Kind::Float)], 2)
    }
}

// ------------------------------------------------------------------------------------------
// Mask decoder.

/// What [`MaskDecoder::forward`] returns.
#[derive(Debug)]
pub struct MaskPrediction {
    /// `[B, P, k, 4h, 4w]` low-resolution mask logits (256² for the Hub configs); k is
    /// `num_multimask_outputs` with multimask output, else 1.
    pub masks: Tensor,
    /// `[B, P, k]` predicted IoUs (after the head's sigmoid).
    pub iou_scores: Tensor,
    /// `[B, P, 1]` object-score logits (> 0: an object is there).
    pub object_score_logits: Tensor,
}

/// The mask decoder (`mask_decoder`): SAM's two-way transformer over the object-score, IoU, mask
/// and prompt tokens and the image embedding, then upscaling ×4 with the high-resolution features
/// added, hypernetwork MLPs per mask token, the IoU head and the object-score head.
pub struct MaskDecoder {
    obj_score_token: Tensor,
    iou_token: Tensor,
    mask_tokens: Tensor,
    transformer: TwoWayTransformer,
    upscale_conv1: nn::ConvTranspose2D,
    upscale_conv2: nn::ConvTranspose2D,
    upscale_layer_norm: nn::LayerNorm,
    output_hypernetworks_mlps: Vec<FeedForward>,
    iou_prediction_head: FeedForward,
    pred_obj_score_head: FeedForward,
    conv_s0: nn::Conv2D,
    conv_s1: nn::Conv2D,
    config: MaskDecoderConfig,
}

impl MaskDecoder {
    pub fn new(vs: nn::Path, c: &MaskDecoderConfig) -> Result<Self> {
        c.validate()?;
        let d = c.hidden_size;
        let tokens = c.num_multimask_outputs + 1;
        let up = |name: &str, n_in: usize, n_out: usize| {
            nn::conv_transpose2d(
                &vs / name,
                n_in as i64,
                n_out as i64,
                2,
                nn::ConvTransposeConfig {
                    stride: 2,
                    ..Default::default()
                },
            )
        };
        let one = Pair([1, 1]);
        let zero = Pair([0, 0]);
        let mlps = &vs / "output_hypernetworks_mlps";
        Ok(MaskDecoder {
            obj_score_token: embedding(&vs, "obj_score_token", 1, d),
            iou_token: embedding(&vs, "iou_token", 1, d),
            mask_tokens: embedding(&vs, "mask_tokens", tokens, d),
            transformer: TwoWayTransformer::new(&vs / "transformer", &c.two_way()),
            upscale_conv1: up("upscale_conv1", d, d / 4),
            upscale_conv2: up("upscale_conv2", d / 4, d / 8),
            upscale_layer_norm: layer_norm(&vs / "upscale_layer_norm", d / 4, 1e-6),
            output_hypernetworks_mlps: (0..tokens)
                .map(|i| FeedForward::new(&mlps / i, d, d, d / 8, 3))
                .collect(),
            iou_prediction_head: FeedForward::new(
                &vs / "iou_prediction_head",
                d,
                c.iou_head_hidden_dim,
                tokens,
                c.iou_head_depth,
            ),
            pred_obj_score_head: FeedForward::new(&vs / "pred_obj_score_head", d, d, 1, 3),
            conv_s0: conv2d(&vs / "conv_s0", d, d / 8, one, one, zero),
            conv_s1: conv2d(&vs / "conv_s1", d, d / 4, one, one, zero),
            config: c.clone(),
        })
    }

    /// The FPN's stride-4 and stride-8 levels `[B, C, 4h, 4w]`, `[B, C, 2h, 2w]` → the
    /// high-resolution features the upscaling adds, `[B, C/8, 4h, 4w]`, `[B, C/4, 2h, 2w]`.
    pub fn project_high_res(&self, s0: &Tensor, s1: &Tensor) -> [Tensor; 2] {
        [self.conv_s0.forward(s0), self.conv_s1.forward(s1)]
    }

    /// `image_embeddings` `[B, C, h, w]`, `image_pe` `[1 or B, C, h, w]`, `sparse` `[B, P, n, C]`
    /// (n ≥ 1: [`Sam2::decode_tensors`] gives a padding point to a prompt without points or
    /// boxes), `dense` `[1 or B, C, h, w]`, `high_res` as [`Self::project_high_res`] returns.
    /// Records gradients.
    pub fn forward(
        &self,
        image_embeddings: &Tensor,
        image_pe: &Tensor,
        sparse: &Tensor,
        dense: &Tensor,
        high_res: &[Tensor; 2],
        multimask_output: bool,
    ) -> Result<MaskPrediction> {
        let c = self.config.hidden_size as i64;
        let s = image_embeddings.size();
        if !is_float(image_embeddings)
            || s.len() != 4
            || s[0] == 0
            || s[1] != c
            || s[2] == 0
            || s[3] == 0
        {
            return Err(VisionError::shape(
                MODEL,
                "image embeddings",
                format!("float [B, {c}, h, w]"),
                format!("{:?} {s:?}", image_embeddings.kind()),
            ));
        }
        let (b, h, w) = (s[0], s[2], s[3]);
        let per_image = |t: &Tensor, ch: i64, scale: i64| {
            let ts = t.size();
            ts.len() == 4 && (ts[0] == 1 || ts[0] == b) && ts[1..] == [ch, scale * h, scale * w]
        };
        for (what, t, ch, scale) in [
            ("image positional embedding", image_pe, c, 1),
            ("dense prompt embeddings", dense, c, 1),
        ] {
            if !per_image(t, ch, scale) {
                return Err(VisionError::shape(
                    MODEL,
                    what,
                    format!("[1 or {b}, {ch}, {}, {}]", scale * h, scale * w),
                    t.size(),
                ));
            }
        }
        for (what, t, ch, scale) in [
            ("high-resolution features s0", &high_res[0], c / 8, 4),
            ("high-resolution features s1", &high_res[1], c / 4, 2),
        ] {
            if t.size() != [b, ch, scale * h, scale * w] {
                return Err(VisionError::shape(
                    MODEL,
                    what,
                    format!("[{b}, {ch}, {}, {}]", scale * h, scale * w),
                    t.size(),
                ));
            }
        }
        let ss = sparse.size();
        if ss.len() != 4 || ss[0] != b || ss[1] == 0 || ss[2] == 0 || ss[3] != c {
            return Err(VisionError::shape(
                MODEL,
                "sparse prompt embeddings",
                format!("[{b}, P, n ≥ 1, {c}]"),
                ss,
            ));
        }
        let p = ss[1];
        let kind = self.iou_token.kind();
        let n_masks = self.mask_tokens.size()[0];
        let output_tokens = Tensor::cat(
            &[&self.obj_score_token, &self.iou_token, &self.mask_tokens],
            0,
        )
        .expand([b, p, n_masks + 2, c], false);
        let tokens = Tensor::cat(&[output_tokens, sparse.to_kind(kind)], 2);
        let t = tokens.size()[2];
        let tokens = tokens.reshape([b * p, t, c]);
        let image = (image_embeddings.to_kind(kind) + dense.to_kind(kind))
            .repeat_interleave_self_int(p, 0, None);
        let image_pe = image_pe
            .to_kind(kind)
            .expand([b, c, h, w], false)
            .repeat_interleave_self_int(p, 0, None);
        let flat = |x: &Tensor| x.flatten(2, 3).transpose(1, 2);
        let (queries, keys) = self
            .transformer
            .forward(&tokens, &flat(&image), &flat(&image_pe));
        let obj_token_out = queries.select(1, 0);
        let iou_token_out = queries.select(1, 1);
        let mask_tokens_out = queries.narrow(1, 2, n_masks);

        let image = keys.transpose(1, 2).reshape([b * p, c, h, w]);
        let s0 = high_res[0]
            .to_kind(kind)
            .repeat_interleave_self_int(p, 0, None);
        let s1 = high_res[1]
            .to_kind(kind)
            .repeat_interleave_self_int(p, 0, None);
        let up = self.upscale_conv1.forward(&image) + s1;
        let up = layer_norm_channels_first(&self.upscale_layer_norm, &up).gelu("none");
        let up = (self.upscale_conv2.forward(&up) + s0).gelu("none");
        let us = up.size();
        let hyper_in = Tensor::stack(
            &self
                .output_hypernetworks_mlps
                .iter()
                .enumerate()
                .map(|(i, mlp)| mlp.forward(&mask_tokens_out.select(1, i as i64)))
                .collect::<Vec<_>>(),
            1,
        );
        let masks = hyper_in
            .matmul(&up.view([b * p, us[1], us[2] * us[3]]))
            .view([b, p, -1, us[2], us[3]]);
        let iou = self
            .iou_prediction_head
            .forward(&iou_token_out)
            .sigmoid()
            .view([b, p, -1]);
        let object_score_logits = self
            .pred_obj_score_head
            .forward(&obj_token_out)
            .view([b, p, 1]);
        let (masks, iou_scores) = if multimask_output {
            let k = self.config.num_multimask_outputs as i64;
            (masks.narrow(2, 1, k), iou.narrow(2, 1, k))
        } else if self.config.dynamic_multimask_via_stability {
            self.dynamic_multimask_via_stability(&masks, &iou)
        } else {
            (masks.narrow(2, 0, 1), iou.narrow(2, 0, 1))
        };
        Ok(MaskPrediction {
            masks,
            iou_scores,
            object_score_logits,
        })
    }

    /// The single-mask output (token 0), unless its stability score (the IoU of its masks
    /// thresholded at ±delta) is below the threshold: then the multimask output with the highest
    /// predicted IoU, with its IoU.
    fn dynamic_multimask_via_stability(&self, masks: &Tensor, iou: &Tensor) -> (Tensor, Tensor) {
        let s = masks.size();
        let (mh, mw) = (s[3], s[4]);
        let k = s[2] - 1;
        let multi = masks.narrow(2, 1, k);
        let multi_iou = iou.narrow(2, 1, k);
        let best = multi_iou.argmax(-1, false); // [B, P]
        let index = best
            .unsqueeze(-1)
            .unsqueeze(-1)
            .unsqueeze(-1)
            .expand([-1, -1, 1, mh, mw], false);
        let best_masks = multi.gather(2, &index, false);
        let best_iou = multi_iou.gather(2, &best.unsqueeze(-1), false);
        let single = masks.narrow(2, 0, 1);
        let single_iou = iou.narrow(2, 0, 1);
        let delta = self.config.dynamic_multimask_stability_delta;
        let flat = single.flatten(-2, -1);
        let area_i = flat.gt(delta).sum_dim_intlist(-1, false, Kind::Float);
        let area_u = flat.gt(-delta).sum_dim_intlist(-1, false, Kind::Float);
        let stability = (&area_i / &area_u).where_self(&area_u.gt(0.0), &area_u.ones_like());
        let stable = stability.ge(self.config.dynamic_multimask_stability_thresh); // [B, P, 1]
        let masks_out = single.where_self(
            &stable.unsqueeze(-1).unsqueeze(-1).expand_as(&single),
            &best_masks,
        );
        let iou_out = single_iou.where_self(&stable.expand_as(&single_iou), &best_iou);
        (masks_out, iou_out)
    }
}

// ------------------------------------------------------------------------------------------
// The model.

/// What [`Sam2::image_embeddings`] returns for a batch of images.
#[derive(Debug)]
pub struct ImageEmbeddings {
    /// `[B, C, h, w]` (64² for the Hub configs), with `no_memory_embedding` added.
    pub embeddings: Tensor,
    /// The decoder's projections of the stride-4 and stride-8 FPN levels: `[B, C/8, 4h, 4w]`
    /// (`conv_s0`), `[B, C/4, 2h, 2w]` (`conv_s1`).
    pub high_res_features: [Tensor; 2],
}

impl ImageEmbeddings {
    /// Image `i` of the batch, as a batch of one.
    pub fn image(&self, i: i64) -> ImageEmbeddings {
        let one = |t: &Tensor| t.narrow(0, i, 1);
        ImageEmbeddings {
            embeddings: one(&self.embeddings),
            high_res_features: [
                one(&self.high_res_features[0]),
                one(&self.high_res_features[1]),
            ],
        }
    }

    pub fn batch_size(&self) -> i64 {
        self.embeddings.size()[0]
    }

    /// `(h, w)` of the image-embedding grid.
    pub fn grid(&self) -> (i64, i64) {
        let s = self.embeddings.size();
        (s[2], s[3])
    }
}

/// What [`Sam2::decode`] returns for one prompt.
#[derive(Debug)]
pub struct Decoded {
    /// `[k, 4h, 4w]` low-resolution mask logits (256² for the Hub configs; see
    /// [`postprocess_masks`]); k is 3 with multimask output, else 1.
    pub masks_logits: Tensor,
    /// `[k]` predicted IoUs.
    pub iou_scores: Tensor,
    /// `[1]`: the object-score logit (> 0: an object is there).
    pub object_score_logit: Tensor,
}

pub struct Sam2 {
    shared_image_embedding: PositionalEmbedding,
    vision_encoder: VisionEncoder,
    prompt_encoder: PromptEncoder,
    mask_decoder: MaskDecoder,
    /// `[1, 1, C]`.
    no_memory_embedding: Tensor,
    config: Config,
    device: Device,
}

impl Sam2 {
    /// Builds the variables under `vs` with the Hub's names, initialised as for training from
    /// scratch (load a checkpoint into the VarStore afterwards).
    pub fn new(vs: nn::Path, config: &Config) -> Result<Self> {
        config.validate()?;
        let p = &config.prompt_encoder_config;
        Ok(Sam2 {
            shared_image_embedding: PositionalEmbedding::new(
                &vs / "shared_image_embedding",
                p.hidden_size / 2,
                p.scale,
            ),
            vision_encoder: VisionEncoder::new(&vs / "vision_encoder", &config.vision_config)?,
            prompt_encoder: PromptEncoder::new(&vs / "prompt_encoder", p)?,
            mask_decoder: MaskDecoder::new(&vs / "mask_decoder", &config.mask_decoder_config)?,
            no_memory_embedding: vs.zeros(
                "no_memory_embedding",
                &[1, 1, config.vision_config.fpn_hidden_size as i64],
            ),
            config: config.clone(),
            device: vs.device(),
        })
    }

    /// Loads a safetensors checkpoint in the Hub's key layout (transformers' `Sam2Model` state
    /// dict; a `Sam2VideoModel` one works too, its video keys are ignored). A missing file is
    /// [`VisionError::WeightsMissing`]; a missing key, a shape that differs, or an image-path key
    /// the config has no place for is [`VisionError::WeightsMismatch`].
    pub fn load(path: &Path, config: &Config, device: Device) -> Result<Self> {
        let checkpoint = Checkpoint::open(MODEL, path, WEIGHTS_HINT)?;
        let mut vs = nn::VarStore::new(device);
        let model = Sam2::new(vs.root(), config)?;
        let unused = checkpoint.load_into(MODEL, &mut vs)?;
        let (ours, other): (Vec<String>, Vec<String>) = unused
            .into_iter()
            .partition(|k| IMAGE_PATH_PREFIXES.iter().any(|p| k.starts_with(p)));
        if !ours.is_empty() {
            return Err(VisionError::WeightsMismatch {
                model: MODEL,
                path: checkpoint.path.clone(),
                detail: format!(
                    "the config has no variable for {ours:?} (check blocks_per_stage, \
                     embed_dim_per_stage, num_hidden_layers, iou_head_depth)"
                ),
            });
        }
        if !other.is_empty() {
            tracing::debug!(path = %checkpoint.path.display(), n = other.len(), "SAM2: checkpoint keys ignored (video path)");
        }
        vs.freeze();
        Ok(model)
    }

    pub fn config(&self) -> &Config {
        &self.config
    }

    pub fn device(&self) -> Device {
        self.device
    }

    /// The image-wide positional table (`shared_image_embedding`).
    pub fn positional_embedding(&self) -> &PositionalEmbedding {
        &self.shared_image_embedding
    }

    pub fn vision_encoder(&self) -> &VisionEncoder {
        &self.vision_encoder
    }

    pub fn prompt_encoder(&self) -> &PromptEncoder {
        &self.prompt_encoder
    }

    pub fn mask_decoder(&self) -> &MaskDecoder {
        &self.mask_decoder
    }

    /// `pixels` `[B, 3, 1024, 1024]` (see [`preprocess`]) → the image embeddings
    /// `[B, 256, 64, 64]` and the high-resolution features (for the Hub configs), as
    /// transformers' `Sam2Model.get_image_embeddings`.
    pub fn image_embeddings(&self, pixels: &Tensor) -> Result<ImageEmbeddings> {
        tch::no_grad(|| {
            let levels = self.vision_encoder.forward(pixels)?;
            let high_res_features = self.mask_decoder.project_high_res(&levels[0], &levels[1]);
            let embeddings = &levels[2] + self.no_memory_embedding.view([1, -1, 1, 1]);
            Ok(ImageEmbeddings {
                embeddings,
                high_res_features,
            })
        })
    }

    /// `[1, C, h, w]`: the image-wide positional embedding of an `h × w` grid.
    pub fn image_positional_embeddings(&self, h: i64, w: i64) -> Tensor {
        tch::no_grad(|| self.shared_image_embedding.image_wide(h, w))
    }

    /// The prompt encoder's sparse and dense embeddings for an `h × w` embedding grid, as
    /// transformers' `Sam2Model.get_prompt_embeddings` (masks must be `4h × 4w`).
    pub fn prompt_embeddings(
        &self,
        prompts: &PromptTensors,
        grid: (i64, i64),
    ) -> Result<PromptEmbeddings> {
        tch::no_grad(|| self.prompt_encoder.forward(prompts, grid))
    }

    /// Batched decoding, as transformers' `Sam2Model(image_embeddings=…)`: prompts with the
    /// embeddings' B. Without points and boxes, each image gets one padding point (label −1);
    /// mask inputs of another size than `4h × 4w` are resized (bilinear, antialiased), as
    /// transformers does.
    pub fn decode_tensors(
        &self,
        embeddings: &ImageEmbeddings,
        prompts: &PromptTensors,
        multimask_output: bool,
    ) -> Result<MaskPrediction> {
        let s = embeddings.embeddings.size();
        if s.len() != 4 {
            return Err(VisionError::shape(
                MODEL,
                "image embeddings",
                "[B, C, h, w]",
                s,
            ));
        }
        let (b, h, w) = (s[0], s[2], s[3]);
        let device = self.device;
        tch::no_grad(|| {
            let padded;
            let prompts = if prompts.points.is_none() && prompts.boxes.is_none() {
                padded = PromptTensors {
                    points: Some(Tensor::zeros([b, 1, 1, 2], (Kind::Float, device))),
                    labels: Some(Tensor::full([b, 1, 1], -1, (Kind::Int64, device))),
                    boxes: None,
                    masks: prompts.masks.as_ref().map(Tensor::shallow_clone),
                };
                &padded
            } else {
                prompts
            };
            let resized;
            let prompts = match &prompts.masks {
                Some(m) if m.dim() == 4 && m.size()[2..] != [4 * h, 4 * w] => {
                    resized = PromptTensors {
                        points: prompts.points.as_ref().map(Tensor::shallow_clone),
                        labels: prompts.labels.as_ref().map(Tensor::shallow_clone),
                        boxes: prompts.boxes.as_ref().map(Tensor::shallow_clone),
                        masks: Some(
                            m.to_kind(Kind::Float)
                                .internal_upsample_bilinear2d_aa([4 * h, 4 * w], false, None, None)
                                .to_kind(m.kind()),
                        ),
                    };
                    &resized
                }
                _ => prompts,
            };
            let prompt = self.prompt_encoder.forward(prompts, (h, w))?;
            let sparse = prompt.sparse.expect("points or boxes are there");
            let pe = self.shared_image_embedding.image_wide(h, w);
            self.mask_decoder.forward(
                &embeddings.embeddings.to_device(device),
                &pe,
                &sparse,
                &prompt.dense,
                &[
                    embeddings.high_res_features[0].to_device(device),
                    embeddings.high_res_features[1].to_device(device),
                ],
                multimask_output,
            )
        })
    }

    /// One image's embeddings (B = 1) and one prompt → its masks, IoU scores and object score.
    pub fn decode(
        &self,
        embeddings: &ImageEmbeddings,
        prompt: &Prompt,
        multimask_output: bool,
    ) -> Result<Decoded> {
        if embeddings.embeddings.size().first() != Some(&1) {
            return Err(VisionError::shape(
                MODEL,
                "image embeddings",
                "[1, C, h, w] (one image; see decode_tensors for batches)",
                embeddings.embeddings.size(),
            ));
        }
        let out = self.decode_tensors(
            embeddings,
            &prompt.to_tensors(self.device)?,
            multimask_output,
        )?;
        Ok(Decoded {
            masks_logits: out.masks.get(0).get(0),
            iou_scores: out.iou_scores.get(0).get(0),
            object_score_logit: out.object_score_logits.get(0).get(0),
        })
    }
}

// ------------------------------------------------------------------------------------------
// Pre- and postprocessing.

/// As `Sam2ImageProcessor`: resize to `input_size`² without keeping the aspect ratio (bilinear,
/// the `image` crate's triangle filter: antialiased when shrinking), normalise with
/// [`PIXEL_MEAN`] / [`PIXEL_STD`]. The returned [`Preprocessed`] has `resized_size` =
/// `input_size`² (no padding), so its [`Preprocessed::to_input_frame`] scales each axis as
/// `Sam2Processor` maps prompts.
pub fn preprocess(image: &RgbImage, input_size: usize, device: Device) -> Preprocessed {
    let (w, h) = image.dimensions();
    let s = input_size as u32;
    let resized = if (w, h) == (s, s) {
        image.clone()
    } else {
        image::imageops::resize(image, s, s, FilterType::Triangle)
    };
    let stat = |v: &[f64; 3]| {
        Tensor::from_slice(v)
            .to_kind(Kind::Float)
            .to_device(device)
            .view([1, 3, 1, 1])
    };
    let pixels = ((crate::image::rgb_to_tensor(&resized, device) - stat(&PIXEL_MEAN))
        / stat(&PIXEL_STD))
    .contiguous();
    Preprocessed {
        pixels,
        original_size: (h as usize, w as usize),
        resized_size: (input_size, input_size),
        input_size,
    }
}

/// `Sam2Processor.post_process_masks` without the threshold: low-resolution logits
/// `[..., h, w]` → bilinear to the original size, `[..., H, W]` logits (a mask is `logits > 0`).
pub fn postprocess_masks(low_res: &Tensor, pre: &Preprocessed) -> Result<Tensor> {
    let s = low_res.size();
    if s.len() < 2 || !is_float(low_res) || s.contains(&0) {
        return Err(VisionError::shape(
            MODEL,
            "mask logits",
            "float [..., h, w]",
            format!("{:?} {s:?}", low_res.kind()),
        ));
    }
    let (h, w) = (s[s.len() - 2], s[s.len() - 1]);
    let (oh, ow) = (pre.original_size.0 as i64, pre.original_size.1 as i64);
    let up = low_res
        .reshape([1, -1, h, w])
        .upsample_bilinear2d([oh, ow], false, None, None);
    let mut out_shape = s[..s.len() - 2].to_vec();
    out_shape.extend([oh, ow]);
    Ok(up.reshape(out_shape.as_slice()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn official_configs() {
        for (c, dim, blocks, global) in [
            (Config::hiera_tiny(), 96, [1, 2, 7, 2], [5, 7, 9]),
            (Config::hiera_small(), 96, [1, 2, 11, 2], [7, 10, 13]),
            (Config::hiera_base_plus(), 112, [2, 3, 16, 3], [12, 16, 20]),
            (Config::hiera_large(), 144, [2, 6, 36, 4], [23, 33, 43]),
        ] {
            let b = &c.vision_config.backbone_config;
            assert_eq!(b.hidden_size, dim);
            assert_eq!(b.blocks_per_stage, blocks);
            assert_eq!(b.global_attention_blocks, global);
            c.validate().expect("valid");
        }
        // A Hub-style config.json: video keys and `model_type`s are ignored, ints for pairs.
        let json = r#"{"model_type": "sam2", "memory_attention_hidden_size": 256,
            "num_maskmem": 7, "vision_config": {"model_type": "sam2_vision_model",
            "backbone_config": {"model_type": "sam2_hiera_det_model", "hidden_size": 112,
            "embed_dim_per_stage": [112, 224, 448, 896], "num_attention_heads_per_stage":
            [2, 4, 8, 16], "blocks_per_stage": [2, 3, 16, 3], "global_attention_blocks":
            [12, 16, 20], "window_positional_embedding_background_size": [14, 14],
            "patch_stride": 4}, "backbone_channel_list": [896, 448, 224, 112]},
            "prompt_encoder_config": {"scale": 1}, "mask_decoder_config":
            {"dynamic_multimask_via_stability": true}}"#;
        let parsed: Config = serde_json::from_str(json).expect("parses");
        assert_eq!(parsed, Config::hiera_base_plus());
    }

    #[test]
    fn preprocessing_ignores_the_aspect_ratio() {
        let pre = preprocess(&RgbImage::new(741, 500), 1024, Device::Cpu);
        assert_eq!(pre.pixels.size(), [1, 3, 1024, 1024]);
        assert_eq!(pre.resized_size, (1024, 1024));
        let [x, y] = pre.to_input_frame([741.0, 500.0]);
        assert!((x - 1024.0).abs() < 1e-9 && (y - 1024.0).abs() < 1e-9);
        let post = postprocess_masks(
            &Tensor::zeros([3, 256, 256], (Kind::Float, Device::Cpu)),
            &pre,
        )
        .expect("postprocess");
        assert_eq!(post.size(), [3, 500, 741]);
    }
}
