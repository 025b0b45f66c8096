//! SAM v1, Segment Anything (Kirillov et al., 2023): a ViT image encoder with windowed and global
//! attention and decomposed relative positions, a prompt encoder (points, boxes, a previous
//! mask), and a two-way-transformer mask decoder with hypernetwork mask heads and an IoU head.
//!
//! Ported from reading transformers' `SamModel` (5.27); the struct tree equals the Hub
//! checkpoints' key tree (`shared_image_embedding.*`, `vision_encoder.*`, `prompt_encoder.*`,
//! `mask_decoder.*`, as facebook/sam-vit-{base,large,huge} have them). The prompt encoder's copy
//! of the positional embedding (`prompt_encoder.shared_embedding.*`) is tied to
//! `shared_image_embedding` in transformers; here there is one [`PositionalEmbedding`], which
//! [`PromptEncoder::forward`] takes as an argument, and [`Sam::load`] checks the copy (when the
//! file has it) equals it.
//!
//! [`PromptEncoder`], [`MaskDecoder`] and [`PositionalEmbedding`] are public and stand alone:
//! built from their own sub-configs with any hidden size, they take the image-embedding grid
//! from their inputs (not only SAM's 64×64), and their forwards record gradients (no `no_grad`
//! inside), so a smaller image encoder can be trained under SAM's prompt encoder and decoder.
//! [`Sam`]'s own methods run without gradients.
//!
//! Inference behaviour only: dropout is ignored, and PerSAM's `attention_similarity` /
//! `target_embedding` decoder inputs are not ported. The image encoder takes exactly
//! `image_size`² pixels (as transformers' does), so its relative positions need no
//! interpolation.

use std::path::Path;

use image::RgbImage;
use image::imageops::FilterType;
use serde::Deserialize;
use tch::nn::{self, Module};
use tch::{Device, Kind, Tensor};

use crate::error::{Result, VisionError};
use crate::weights::Checkpoint;

const MODEL: &str = "SAM";
const WEIGHTS_HINT: &str = "; SAM's weights (Apache-2.0) are not fetched by setup.sh: download a \
    facebook/sam-vit-{base,large,huge} model.safetensors from the Hugging Face Hub and point \
    `weights` at it";

/// The tied copy of `shared_image_embedding.positional_embedding` in transformers' state dict.
const TIED_KEY: &str = "prompt_encoder.shared_embedding.positional_embedding";
const SHARED_KEY: &str = "shared_image_embedding.positional_embedding";

/// ImageNet statistics SamImageProcessor normalises with (RGB, for `[0, 1]` pixels; Meta's
/// `[123.675, 116.28, 103.53]` / `[58.395, 57.12, 57.375]` on 0–255).
pub const PIXEL_MEAN: [f64; 3] = [0.485, 0.456, 0.406];
pub const PIXEL_STD: [f64; 3] = [0.229, 0.224, 0.225];

/// An activation, by transformers' `hidden_act` name.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
pub enum Activation {
    /// Exact (erf) GELU.
    #[serde(rename = "gelu")]
    Gelu,
    #[serde(rename = "gelu_pytorch_tanh", alias = "gelu_new")]
    GeluTanh,
    #[serde(rename = "relu")]
    Relu,
    #[serde(rename = "silu", alias = "swish")]
    Silu,
}

impl Activation {
    pub fn apply(self, xs: &Tensor) -> Tensor {
        match self {
            Activation::Gelu => xs.gelu("none"),
            Activation::GeluTanh => xs.gelu("tanh"),
            Activation::Relu => xs.relu(),
            Activation::Silu => xs.silu(),
        }
    }
}

/// transformers' `SamVisionConfig`; defaults are transformers' (ViT-B).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(default)]
pub struct VisionConfig {
    pub hidden_size: usize,
    /// Channels of the neck's output, the image embeddings.
    pub output_channels: usize,
    pub num_hidden_layers: usize,
    pub num_attention_heads: usize,
    pub num_channels: usize,
    /// The (square) input size the encoder takes, in pixels.
    pub image_size: usize,
    pub patch_size: usize,
    pub hidden_act: Activation,
    pub layer_norm_eps: f64,
    pub qkv_bias: bool,
    pub mlp_ratio: f64,
    /// The MLP's width; `None`: `mlp_ratio · hidden_size`.
    pub mlp_dim: Option<usize>,
    pub use_abs_pos: bool,
    pub use_rel_pos: bool,
    /// Side of the attention windows of the non-global layers (0: all global).
    pub window_size: usize,
    /// Layers with global attention; the others attend within windows.
    pub global_attn_indexes: Vec<usize>,
    /// Random Fourier features of the shared positional embedding (it has twice as many
    /// channels).
    pub num_pos_feats: usize,
    // Training-only (kept so that a config.json round-trips).
    pub attention_dropout: f64,
    pub initializer_range: f64,
}

impl Default for VisionConfig {
    fn default() -> Self {
        VisionConfig {
            hidden_size: 768,
            output_channels: 256,
            num_hidden_layers: 12,
            num_attention_heads: 12,
            num_channels: 3,
            image_size: 1024,
            patch_size: 16,
            hidden_act: Activation::Gelu,
            layer_norm_eps: 1e-6,
            qkv_bias: true,
            mlp_ratio: 4.0,
            mlp_dim: None,
            use_abs_pos: true,
            use_rel_pos: true,
            window_size: 14,
            global_attn_indexes: vec![2, 5, 8, 11],
            num_pos_feats: 128,
            attention_dropout: 0.0,
            initializer_range: 1e-10,
        }
    }
}

impl VisionConfig {
    pub fn mlp_dim(&self) -> usize {
        self.mlp_dim
            .unwrap_or((self.hidden_size as f64 * self.mlp_ratio) as usize)
    }

    pub fn head_dim(&self) -> usize {
        self.hidden_size / self.num_attention_heads.max(1)
    }

    /// Patches per side.
    pub fn grid(&self) -> usize {
        self.image_size / self.patch_size.max(1)
    }

    pub fn validate(&self) -> Result<()> {
        if self.hidden_size == 0
            || self.patch_size == 0
            || self.num_channels == 0
            || self.output_channels == 0
        {
            return bad("vision_config: hidden_size, patch_size, num_channels and output_channels must be positive".into());
        }
        if self.num_attention_heads == 0
            || !self.hidden_size.is_multiple_of(self.num_attention_heads)
        {
            return bad(format!(
                "vision_config: hidden_size {} is not a multiple of num_attention_heads {}",
                self.hidden_size, self.num_attention_heads
            ));
        }
        if self.image_size == 0 || !self.image_size.is_multiple_of(self.patch_size) {
            return bad(format!(
                "vision_config: image_size {} is not a positive multiple of patch_size {}",
                self.image_size, self.patch_size
            ));
        }
        if let Some(i) = self
            .global_attn_indexes
            .iter()
            .find(|&&i| i >= self.num_hidden_layers)
        {
            return bad(format!(
                "vision_config: global_attn_indexes has {i}, beyond the {} layers",
                self.num_hidden_layers
            ));
        }
        Ok(())
    }
}

/// transformers' `SamPromptEncoderConfig`; defaults are transformers'.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(default)]
pub struct PromptEncoderConfig {
    pub hidden_size: usize,
    /// The input frame of prompt coordinates (pixels, square): points and boxes are divided by
    /// it.
    pub image_size: usize,
    /// `image_size / patch_size` is the default image-embedding grid.
    pub patch_size: usize,
    /// Channels of the mask-input downscaling (a quarter of them after its first conv).
    pub mask_input_channels: usize,
    /// Point-type embeddings: 0 negative, 1 positive, 2 and 3 a box's corners.
    pub num_point_embeddings: usize,
    pub hidden_act: Activation,
    pub layer_norm_eps: f64,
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
        }
    }
}

impl PromptEncoderConfig {
    /// transformers' `image_embedding_size`.
    pub fn image_embedding_size(&self) -> usize {
        self.image_size / self.patch_size.max(1)
    }

    pub fn validate(&self) -> Result<()> {
        if self.hidden_size == 0 || self.image_size == 0 {
            return bad(
                "prompt_encoder_config: hidden_size and image_size must be positive".into(),
            );
        }
        if self.mask_input_channels < 4 || !self.mask_input_channels.is_multiple_of(4) {
            return bad(format!(
                "prompt_encoder_config: mask_input_channels {} must be a positive multiple of 4",
                self.mask_input_channels
            ));
        }
        if self.num_point_embeddings < 4 {
            return bad(format!(
                "prompt_encoder_config: num_point_embeddings {} < 4 (negative, positive, two box corners)",
                self.num_point_embeddings
            ));
        }
        Ok(())
    }
}

/// transformers' `SamMaskDecoderConfig`; defaults are transformers'.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(default)]
pub struct MaskDecoderConfig {
    pub hidden_size: usize,
    /// The two-way blocks' MLP activation.
    pub hidden_act: Activation,
    pub mlp_dim: usize,
    /// Two-way attention blocks.
    pub num_hidden_layers: usize,
    pub num_attention_heads: usize,
    /// Of the final token-to-image attention (the blocks' cross attentions always use 2, as
    /// transformers and Meta's SAM do).
    pub attention_downsample_rate: usize,
    pub num_multimask_outputs: usize,
    pub iou_head_depth: usize,
    pub iou_head_hidden_dim: usize,
    pub layer_norm_eps: f64,
}

impl Default for MaskDecoderConfig {
    fn default() -> Self {
        MaskDecoderConfig {
            hidden_size: 256,
            hidden_act: Activation::Relu,
            mlp_dim: 2048,
            num_hidden_layers: 2,
            num_attention_heads: 8,
            attention_downsample_rate: 2,
            num_multimask_outputs: 3,
            iou_head_depth: 3,
            iou_head_hidden_dim: 256,
            layer_norm_eps: 1e-6,
        }
    }
}

/// The blocks' cross attentions' downsampling (transformers' `SamTwoWayAttentionBlock` default,
/// which `SamTwoWayTransformer` does not override).
const BLOCK_DOWNSAMPLE: usize = 2;

impl MaskDecoderConfig {
    pub(crate) fn two_way(&self) -> TwoWayLayout {
        TwoWayLayout {
            hidden_size: self.hidden_size,
            mlp_dim: self.mlp_dim,
            num_hidden_layers: self.num_hidden_layers,
            num_attention_heads: self.num_attention_heads,
            block_downsample: BLOCK_DOWNSAMPLE,
            final_downsample: self.attention_downsample_rate,
            out_proj: "out_proj",
            mlp: TwoWayMlp::Sam(self.hidden_act),
            layer_norm_eps: self.layer_norm_eps,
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
        for rate in [1, BLOCK_DOWNSAMPLE, self.attention_downsample_rate] {
            if rate == 0 || heads == 0 || !(c / rate).is_multiple_of(heads) || c / rate == 0 {
                return bad(format!(
                    "mask_decoder_config: hidden_size {c} / downsample {rate} is not a multiple of num_attention_heads {heads}"
                ));
            }
        }
        if self.iou_head_depth < 2 || self.num_multimask_outputs == 0 {
            return bad(format!(
                "mask_decoder_config: iou_head_depth {} must be ≥ 2 and num_multimask_outputs {} ≥ 1",
                self.iou_head_depth, self.num_multimask_outputs
            ));
        }
        Ok(())
    }
}

/// transformers' `SamConfig` (a Hub `config.json` deserialises into it; unknown fields such as
/// `model_type` or the vision config's `scale` are ignored).
#[derive(Debug, Clone, PartialEq, Default, Deserialize)]
#[serde(default)]
pub struct Config {
    pub vision_config: VisionConfig,
    pub prompt_encoder_config: PromptEncoderConfig,
    pub mask_decoder_config: MaskDecoderConfig,
    pub initializer_range: f64,
}

impl Config {
    /// facebook/sam-vit-base: 768-d, 12 layers, 12 heads, global attention in 2, 5, 8, 11.
    pub fn vit_b() -> Self {
        Config {
            initializer_range: 0.02,
            ..Config::default()
        }
    }

    /// facebook/sam-vit-large: 1024-d, 24 layers, 16 heads, global attention in 5, 11, 17, 23.
    pub fn vit_l() -> Self {
        let mut c = Config::vit_b();
        c.vision_config = VisionConfig {
            hidden_size: 1024,
            num_hidden_layers: 24,
            num_attention_heads: 16,
            global_attn_indexes: vec![5, 11, 17, 23],
            ..VisionConfig::default()
        };
        c
    }

    /// facebook/sam-vit-huge: 1280-d, 32 layers, 16 heads, global attention in 7, 15, 23, 31.
    pub fn vit_h() -> Self {
        let mut c = Config::vit_b();
        c.vision_config = VisionConfig {
            hidden_size: 1280,
            num_hidden_layers: 32,
            num_attention_heads: 16,
            global_attn_indexes: vec![7, 15, 23, 31],
            ..VisionConfig::default()
        };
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
        let widths = [
            v.output_channels,
            2 * v.num_pos_feats,
            p.hidden_size,
            d.hidden_size,
        ];
        if widths.iter().any(|&w| w != widths[0]) {
            return bad(format!(
                "the image embeddings (vision output_channels {}), the positional embedding \
                 (2 · num_pos_feats = {}), the prompt encoder ({}) and the decoder ({}) must \
                 have one width",
                widths[0], widths[1], widths[2], widths[3]
            ));
        }
        if v.grid() != p.image_embedding_size() || v.image_size != p.image_size {
            return bad(format!(
                "the vision encoder's {}² input / {}² grid differ from the prompt encoder's {}² / {}²",
                v.image_size,
                v.grid(),
                p.image_size,
                p.image_embedding_size()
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

pub(crate) fn linear(vs: nn::Path, n_in: usize, n_out: usize, bias: bool) -> nn::Linear {
    nn::linear(
        vs,
        n_in as i64,
        n_out as i64,
        nn::LinearConfig {
            bias,
            ..Default::default()
        },
    )
}

pub(crate) fn layer_norm(vs: nn::Path, dim: usize, eps: f64) -> nn::LayerNorm {
    nn::layer_norm(
        vs,
        vec![dim as i64],
        nn::LayerNormConfig {
            eps,
            ..Default::default()
        },
    )
}

fn conv2d(
    vs: nn::Path,
    n_in: usize,
    n_out: usize,
    k: usize,
    stride: usize,
    bias: bool,
) -> nn::Conv2D {
    nn::conv2d(
        vs,
        n_in as i64,
        n_out as i64,
        k as i64,
        nn::ConvConfig {
            stride: stride as i64,
            padding: (k as i64 - 1) / 2 * i64::from(stride == 1),
            bias,
            ..Default::default()
        },
    )
}

/// An `nn.Embedding(n, dim)`'s weight, `[n, dim]`, initialised N(0, 1) as PyTorch does.
pub(crate) fn embedding(vs: &nn::Path, name: &str, n: usize, dim: usize) -> Tensor {
    (vs / name).randn_standard("weight", &[n as i64, dim as i64])
}

/// transformers' `SamLayerNorm(data_format="channels_first")`: over the channels of
/// `[B, C, H, W]`.
pub(crate) fn layer_norm_channels_first(norm: &nn::LayerNorm, xs: &Tensor) -> Tensor {
    norm.forward(&xs.permute([0, 2, 3, 1]))
        .permute([0, 3, 1, 2])
}

pub(crate) fn is_float(t: &Tensor) -> bool {
    matches!(
        t.kind(),
        Kind::Float | Kind::Double | Kind::Half | Kind::BFloat16
    )
}

// ------------------------------------------------------------------------------------------
// Positional embedding.

/// SAM's random-Fourier-feature positional embedding (`shared_image_embedding`): a point in
/// `[0, 1]²` maps to `[sin(2π (2p − 1) G), cos(2π (2p − 1) G)]`, `G` the learnt `[2, F]`
/// `positional_embedding`; `2F` channels.
pub struct PositionalEmbedding {
    positional_embedding: Tensor,
}

impl PositionalEmbedding {
    /// `positional_embedding` `[2, num_pos_feats]`, initialised N(0, `init_std`²) (Meta's SAM
    /// uses 1; transformers' init uses the vision hidden size / 2). Load a checkpoint afterwards
    /// to use pretrained values.
    pub fn new(vs: nn::Path, num_pos_feats: usize, init_std: f64) -> Self {
        PositionalEmbedding {
            positional_embedding: vs.randn(
                "positional_embedding",
                &[2, num_pos_feats as i64],
                0.0,
                init_std,
            ),
        }
    }

    /// Output channels, `2 · num_pos_feats`.
    pub fn channels(&self) -> i64 {
        2 * self.positional_embedding.size()[1]
    }

    /// `coords` `[..., 2]` (x, y) normalised to `[0, 1]` → `[..., 2F]`.
    pub fn forward(&self, coords: &Tensor) -> Tensor {
        let kind = self.positional_embedding.kind();
        let coords = (coords * 2.0 - 1.0).to_kind(kind);
        let angles = coords.matmul(&self.positional_embedding) * (2.0 * std::f64::consts::PI);
        Tensor::cat(&[angles.sin(), angles.cos()], -1)
    }

    /// The embedding of every cell centre of an `h × w` grid, `[1, 2F, h, w]` (transformers'
    /// `get_image_wide_positional_embeddings`, which is the square case).
    pub fn image_wide(&self, h: i64, w: i64) -> Tensor {
        let opts = (
            self.positional_embedding.kind(),
            self.positional_embedding.device(),
        );
        let ys = (Tensor::arange(h, opts) + 0.5) / h as f64;
        let xs = (Tensor::arange(w, opts) + 0.5) / w as f64;
        let grid = Tensor::meshgrid_indexing(&[ys, xs], "ij");
        let coords = Tensor::stack(&[&grid[1], &grid[0]], -1);
        self.forward(&coords).permute([2, 0, 1]).unsqueeze(0)
    }
}

// ------------------------------------------------------------------------------------------
// Vision encoder.

struct MlpBlock {
    lin1: nn::Linear,
    lin2: nn::Linear,
    act: Activation,
}

impl MlpBlock {
    fn new(vs: nn::Path, dim: usize, hidden: usize, act: Activation) -> Self {
        MlpBlock {
            lin1: linear(&vs / "lin1", dim, hidden, true),
            lin2: linear(&vs / "lin2", hidden, dim, true),
            act,
        }
    }

    fn forward(&self, xs: &Tensor) -> Tensor {
        self.lin2.forward(&self.act.apply(&self.lin1.forward(xs)))
    }
}

struct VisionAttention {
    qkv: nn::Linear,
    proj: nn::Linear,
    /// `rel_pos_h`, `rel_pos_w`: `[2S − 1, head_dim]`, S the window (or the grid, global).
    rel_pos: Option<(Tensor, Tensor)>,
    num_heads: i64,
    head_dim: i64,
}

impl VisionAttention {
    fn new(vs: nn::Path, c: &VisionConfig, window_size: usize) -> Self {
        let size = if window_size == 0 {
            c.grid()
        } else {
            window_size
        } as i64;
        let head_dim = c.head_dim() as i64;
        let rel_pos = c.use_rel_pos.then(|| {
            (
                vs.zeros("rel_pos_h", &[2 * size - 1, head_dim]),
                vs.zeros("rel_pos_w", &[2 * size - 1, head_dim]),
            )
        });
        VisionAttention {
            qkv: linear(&vs / "qkv", c.hidden_size, 3 * c.hidden_size, c.qkv_bias),
            proj: linear(&vs / "proj", c.hidden_size, c.hidden_size, true),
            rel_pos,
            num_heads: c.num_attention_heads as i64,
            head_dim,
        }
    }

    /// `xs` `[B, h, w, C]` (a window or the whole grid; h and w equal the rel_pos size).
    fn forward(&self, xs: &Tensor) -> Tensor {
        let size = xs.size();
        let (b, h, w) = (size[0], size[1], size[2]);
        let (nh, d) = (self.num_heads, self.head_dim);
        let qkv = self
            .qkv
            .forward(xs)
            .reshape([b, h * w, 3, nh, d])
            .permute([2, 0, 3, 1, 4]);
        let (q, k, v) = (qkv.get(0), qkv.get(1), qkv.get(2));
        let bias = self.rel_pos.as_ref().map(|(rel_h, rel_w)| {
            // Decomposed relative positions (MViTv2): q · R_h[qy − ky] + q · R_w[qx − kx].
            let rh = rel_pos_table(rel_h, h);
            let rw = rel_pos_table(rel_w, w);
            let rq = q.reshape([b * nh, h, w, d]);
            let bias_h = Tensor::einsum("bhwc,hkc->bhwk", &[&rq, &rh], None::<&[i64]>);
            let bias_w = Tensor::einsum("bhwc,wkc->bhwk", &[&rq, &rw], None::<&[i64]>);
            (bias_h.unsqueeze(-1) + bias_w.unsqueeze(-2)).reshape([b, nh, h * w, h * w])
        });
        let out = Tensor::scaled_dot_product_attention(
            &q,
            &k,
            &v,
            bias,
            0.0,
            false,
            (d as f64).powf(-0.5),
            false,
        );
        let out = out
            .view([b, nh, h, w, d])
            .permute([0, 2, 3, 1, 4])
            .reshape([b, h, w, nh * d]);
        self.proj.forward(&out)
    }
}

/// `R[q − k + (n − 1)]`, `[n, n, C]`, from a `[2n − 1, C]` table (query and key sizes equal, so
/// transformers' interpolation of the table is the identity).
fn rel_pos_table(rel_pos: &Tensor, n: i64) -> Tensor {
    let opts = (Kind::Int64, rel_pos.device());
    let q = Tensor::arange(n, opts).unsqueeze(1);
    let k = Tensor::arange(n, opts).unsqueeze(0);
    let index = (q - k + (n - 1)).flatten(0, 1);
    rel_pos
        .index_select(0, &index)
        .view([n, n, rel_pos.size()[1]])
}

struct VisionLayer {
    layer_norm1: nn::LayerNorm,
    attn: VisionAttention,
    layer_norm2: nn::LayerNorm,
    mlp: MlpBlock,
    window_size: i64,
}

impl VisionLayer {
    fn new(vs: nn::Path, c: &VisionConfig, window_size: usize) -> Self {
        VisionLayer {
            layer_norm1: layer_norm(&vs / "layer_norm1", c.hidden_size, c.layer_norm_eps),
            attn: VisionAttention::new(&vs / "attn", c, window_size),
            layer_norm2: layer_norm(&vs / "layer_norm2", c.hidden_size, c.layer_norm_eps),
            mlp: MlpBlock::new(&vs / "mlp", c.hidden_size, c.mlp_dim(), c.hidden_act),
            window_size: window_size as i64,
        }
    }

    /// `xs` `[B, H, W, C]`.
    fn forward(&self, xs: &Tensor) -> Tensor {
        let normed = self.layer_norm1.forward(xs);
        let attended = if self.window_size > 0 {
            let size = normed.size();
            let (b, h, w, c) = (size[0], size[1], size[2], size[3]);
            let ws = self.window_size;
            // Zero-pad bottom-right to whole windows (after the norm, as transformers does: the
            // padding tokens take part in their windows' attention).
            let (ph, pw) = ((ws - h % ws) % ws, (ws - w % ws) % ws);
            let (hp, wp) = (h + ph, w + pw);
            let windows = normed
                .constant_pad_nd([0, 0, 0, pw, 0, ph])
                .reshape([b, hp / ws, ws, wp / ws, ws, c])
                .permute([0, 1, 3, 2, 4, 5])
                .reshape([-1, ws, ws, c]);
            self.attn
                .forward(&windows)
                .reshape([b, hp / ws, wp / ws, ws, ws, c])
                .permute([0, 1, 3, 2, 4, 5])
                .reshape([b, hp, wp, c])
                .narrow(1, 0, h)
                .narrow(2, 0, w)
        } else {
            self.attn.forward(&normed)
        };
        let xs = xs + attended;
        &xs + self.mlp.forward(&self.layer_norm2.forward(&xs))
    }
}

struct Neck {
    conv1: nn::Conv2D,
    layer_norm1: nn::LayerNorm,
    conv2: nn::Conv2D,
    layer_norm2: nn::LayerNorm,
}

impl Neck {
    fn new(vs: nn::Path, c: &VisionConfig) -> Self {
        let out = c.output_channels;
        Neck {
            conv1: conv2d(&vs / "conv1", c.hidden_size, out, 1, 1, false),
            layer_norm1: layer_norm(&vs / "layer_norm1", out, 1e-6),
            conv2: conv2d(&vs / "conv2", out, out, 3, 1, false),
            layer_norm2: layer_norm(&vs / "layer_norm2", out, 1e-6),
        }
    }

    /// `[B, H, W, C]` → `[B, out, H, W]`.
    fn forward(&self, xs: &Tensor) -> Tensor {
        let xs = self.conv1.forward(&xs.permute([0, 3, 1, 2]));
        let xs = layer_norm_channels_first(&self.layer_norm1, &xs);
        let xs = self.conv2.forward(&xs);
        layer_norm_channels_first(&self.layer_norm2, &xs)
    }
}

/// The image encoder (`vision_encoder`): `[B, 3, S, S]` pixels → `[B, output_channels, S/16,
/// S/16]` image embeddings.
pub struct VisionEncoder {
    /// `patch_embed.projection`.
    patch_embed: nn::Conv2D,
    pos_embed: Option<Tensor>,
    layers: Vec<VisionLayer>,
    neck: Neck,
    config: VisionConfig,
}

impl VisionEncoder {
    pub fn new(vs: nn::Path, c: &VisionConfig) -> Result<Self> {
        c.validate()?;
        let grid = c.grid() as i64;
        let layers = &vs / "layers";
        Ok(VisionEncoder {
            patch_embed: conv2d(
                &vs / "patch_embed" / "projection",
                c.num_channels,
                c.hidden_size,
                c.patch_size,
                c.patch_size,
                true,
            ),
            pos_embed: c
                .use_abs_pos
                .then(|| vs.zeros("pos_embed", &[1, grid, grid, c.hidden_size as i64])),
            layers: (0..c.num_hidden_layers)
                .map(|i| {
                    let window = if c.global_attn_indexes.contains(&i) {
                        0
                    } else {
                        c.window_size
                    };
                    VisionLayer::new(&layers / i, c, window)
                })
                .collect(),
            neck: Neck::new(&vs / "neck", c),
            config: c.clone(),
        })
    }

    /// `pixels` `[B ≥ 1, num_channels, image_size, image_size]` float (normalised, see
    /// [`preprocess`]). Records gradients (wrap it in `tch::no_grad` for inference).
    pub fn forward(&self, pixels: &Tensor) -> Result<Tensor> {
        let c = &self.config;
        let size = pixels.size();
        let s = c.image_size as i64;
        let ok = is_float(pixels)
            && size.len() == 4
            && size[0] >= 1
            && size[1] == c.num_channels as i64
            && size[2] == s
            && size[3] == s;
        if !ok {
            return Err(VisionError::shape(
                MODEL,
                "pixels",
                format!("float [B ≥ 1, {}, {s}, {s}]", c.num_channels),
                format!("{:?} {size:?}", pixels.kind()),
            ));
        }
        let kind = self.patch_embed.ws.kind();
        let device = self.patch_embed.ws.device();
        let pixels = pixels.to_device(device).to_kind(kind);
        let mut xs = self.patch_embed.forward(&pixels).permute([0, 2, 3, 1]);
        if let Some(pos) = &self.pos_embed {
            xs += pos;
        }
        for layer in &self.layers {
            xs = layer.forward(&xs);
        }
        Ok(self.neck.forward(&xs))
    }
}

// ------------------------------------------------------------------------------------------
// Prompt encoder.

pub(crate) struct MaskEmbedding {
    conv1: nn::Conv2D,
    layer_norm1: nn::LayerNorm,
    conv2: nn::Conv2D,
    layer_norm2: nn::LayerNorm,
    conv3: nn::Conv2D,
    act: Activation,
}

impl MaskEmbedding {
    pub(crate) fn new(vs: nn::Path, c: &PromptEncoderConfig) -> Self {
        let (quarter, full) = (c.mask_input_channels / 4, c.mask_input_channels);
        MaskEmbedding {
            conv1: conv2d(&vs / "conv1", 1, quarter, 2, 2, true),
            layer_norm1: layer_norm(&vs / "layer_norm1", quarter, c.layer_norm_eps),
            conv2: conv2d(&vs / "conv2", quarter, full, 2, 2, true),
            layer_norm2: layer_norm(&vs / "layer_norm2", full, c.layer_norm_eps),
            conv3: conv2d(&vs / "conv3", full, c.hidden_size, 1, 1, true),
            act: c.hidden_act,
        }
    }

    /// `[B, 1, 4h, 4w]` → `[B, C, h, w]`.
    pub(crate) fn forward(&self, masks: &Tensor) -> Tensor {
        let xs = self.conv1.forward(masks);
        let xs = self
            .act
            .apply(&layer_norm_channels_first(&self.layer_norm1, &xs));
        let xs = self.conv2.forward(&xs);
        let xs = self
            .act
            .apply(&layer_norm_channels_first(&self.layer_norm2, &xs));
        self.conv3.forward(&xs)
    }
}

/// Prompts as transformers' `SamModel` takes them (each optional):
/// - `points` `[B, P, N, 2]` float (x, y) in the prompt encoder's input frame (pixels of the
///   `image_size`² model input), P prompts (masks to predict) per image of N points;
/// - `labels` `[B, P, N]` (any numeric kind): 1 positive, 0 negative, −1 not a point (padding,
///   embedded as `not_a_point_embed`), −10 ignored (a zero embedding);
/// - `boxes` `[B, P, 4]` float (x1, y1, x2, y2), one per prompt;
/// - `masks` `[B, 1, 4h, 4w]` float, previous low-resolution mask logits (256² for SAM).
///
/// Without boxes, one −1 point is appended to each prompt's points (as transformers and Meta's
/// SAM do).
#[derive(Debug, Default)]
pub struct PromptTensors {
    pub points: Option<Tensor>,
    pub labels: Option<Tensor>,
    pub boxes: Option<Tensor>,
    pub masks: Option<Tensor>,
}

/// What [`PromptEncoder::forward`] returns.
#[derive(Debug)]
pub struct PromptEmbeddings {
    /// `[B, P, n, C]`, `None` without points and boxes.
    pub sparse: Option<Tensor>,
    /// `[B, C, h, w]` (B is 1 without points, boxes or masks).
    pub dense: Tensor,
}

/// The prompt encoder (`prompt_encoder`), without its positional embedding, which is SAM's
/// shared one (given to [`PromptEncoder::forward`]).
pub struct PromptEncoder {
    mask_embed: MaskEmbedding,
    no_mask_embed: Tensor,
    point_embed: Vec<Tensor>,
    not_a_point_embed: Tensor,
    hidden_size: i64,
    /// `(height, width)` of the prompt coordinates' frame.
    input_size: (i64, i64),
}

impl PromptEncoder {
    pub fn new(vs: nn::Path, c: &PromptEncoderConfig) -> Result<Self> {
        c.validate()?;
        let points = &vs / "point_embed";
        Ok(PromptEncoder {
            mask_embed: MaskEmbedding::new(&vs / "mask_embed", c),
            no_mask_embed: embedding(&vs, "no_mask_embed", 1, c.hidden_size),
            point_embed: (0..c.num_point_embeddings)
                .map(|i| (&points / i).randn_standard("weight", &[1, c.hidden_size as i64]))
                .collect(),
            not_a_point_embed: embedding(&vs, "not_a_point_embed", 1, c.hidden_size),
            hidden_size: c.hidden_size as i64,
            input_size: (c.image_size as i64, c.image_size as i64),
        })
    }

    /// Another frame for prompt coordinates (`(height, width)` pixels) than the config's
    /// `image_size`².
    pub fn with_input_size(mut self, height: i64, width: i64) -> Self {
        self.input_size = (height, width);
        self
    }

    pub fn input_size(&self) -> (i64, i64) {
        self.input_size
    }

    /// Embeds `prompts`; `shared` is the positional embedding (SAM's `shared_image_embedding`;
    /// its width must be the encoder's `hidden_size`), `grid` `(h, w)` the image-embedding grid
    /// (the dense embedding's size; mask inputs must be `4h × 4w`). Records gradients.
    pub fn forward(
        &self,
        shared: &PositionalEmbedding,
        prompts: &PromptTensors,
        grid: (i64, i64),
    ) -> Result<PromptEmbeddings> {
        let (batch, _) = self.check(shared, prompts, grid)?;
        let device = self.no_mask_embed.device();
        let mut sparse = None;
        if let Some(points) = &prompts.points {
            let labels = prompts.labels.as_ref().ok_or_else(|| {
                VisionError::shape(MODEL, "labels", "labels with the points", "none")
            })?;
            sparse = Some(self.embed_points(
                shared,
                &points.to_device(device),
                &labels.to_device(device),
                prompts.boxes.is_none(),
            ));
        }
        if let Some(boxes) = &prompts.boxes {
            let corners = self.embed_boxes(shared, &boxes.to_device(device));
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

    /// Shape checks; returns `(B, P)` (1, 1 without points and boxes; B from the masks then).
    fn check(
        &self,
        shared: &PositionalEmbedding,
        prompts: &PromptTensors,
        grid: (i64, i64),
    ) -> Result<(i64, i64)> {
        if shared.channels() != self.hidden_size {
            return Err(VisionError::shape(
                MODEL,
                "positional embedding",
                format!(
                    "{} channels (the prompt encoder's hidden size)",
                    self.hidden_size
                ),
                shared.channels(),
            ));
        }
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
                Some(l) if l.size() == expected => {}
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
                let expected = match bp {
                    Some((b, p)) => format!("float [{b}, {p}, 4] (one box per prompt)"),
                    None => "float [B, P, 4]".into(),
                };
                return Err(VisionError::shape(
                    MODEL,
                    "boxes",
                    expected,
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
                let b = bp.map_or("B".to_string(), |(b, _)| b.to_string());
                return Err(VisionError::shape(
                    MODEL,
                    "masks",
                    format!(
                        "float [{b}, 1, {}, {}] (4× the grid)",
                        4 * grid.0,
                        4 * grid.1
                    ),
                    format!("{:?} {s:?}", masks.kind()),
                ));
            }
            if bp.is_none() {
                bp = Some((s[0], 1));
            }
        }
        Ok(bp.unwrap_or((1, 1)))
    }

    /// Pixel → `[0, 1]` of the input frame, after the half-pixel shift to pixel centres.
    fn normalise(&self, coords: &Tensor) -> Tensor {
        let (h, w) = self.input_size;
        let frame = Tensor::from_slice(&[w as f32, h as f32])
            .to_kind(coords.kind())
            .to_device(coords.device());
        coords / frame
    }

    fn embed_points(
        &self,
        shared: &PositionalEmbedding,
        points: &Tensor,
        labels: &Tensor,
        pad: bool,
    ) -> Tensor {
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
        let embedded = shared.forward(&self.normalise(&points));
        let is = |value: i64| labels.eq(value).unsqueeze(-1);
        let embedded = self
            .not_a_point_embed
            .expand_as(&embedded)
            .where_self(&is(-1), &embedded);
        let embedded = embedded.zeros_like().where_self(&is(-10), &embedded);
        let embedded = (&embedded + &self.point_embed[0]).where_self(&is(0), &embedded);
        (&embedded + &self.point_embed[1]).where_self(&is(1), &embedded)
    }

    fn embed_boxes(&self, shared: &PositionalEmbedding, boxes: &Tensor) -> Tensor {
        let s = boxes.size();
        let corners = (boxes.to_kind(Kind::Float) + 0.5).reshape([s[0], s[1], 2, 2]);
        let embedded = shared.forward(&self.normalise(&corners));
        let kinds = Tensor::cat(&[&self.point_embed[2], &self.point_embed[3]], 0);
        embedded + kinds
    }
}

// ------------------------------------------------------------------------------------------
// Mask decoder.

/// What SAM's and SAM 2's two-way transformers differ in; the rest is one module tree.
#[derive(Debug, Clone, Copy)]
pub(crate) struct TwoWayLayout {
    pub hidden_size: usize,
    pub mlp_dim: usize,
    pub num_hidden_layers: usize,
    pub num_attention_heads: usize,
    /// Of the blocks' cross attentions (SAM: always 2) and of the final token-to-image one.
    pub block_downsample: usize,
    pub final_downsample: usize,
    /// The attentions' output projection: `out_proj` (SAM) or `o_proj` (SAM 2).
    pub out_proj: &'static str,
    pub mlp: TwoWayMlp,
    /// The blocks' layer norms (the final one is nn.LayerNorm's default in both).
    pub layer_norm_eps: f64,
}

/// A two-way block's MLP.
#[derive(Debug, Clone, Copy)]
pub(crate) enum TwoWayMlp {
    /// SAM's `lin1`, activation, `lin2`.
    Sam(Activation),
    /// SAM 2's `SamFeedForward` (ReLU) of the transformer's depth, as transformers builds it.
    FeedForward,
}

enum BlockMlp {
    Sam(MlpBlock),
    FeedForward(FeedForward),
}

impl BlockMlp {
    fn new(vs: nn::Path, l: &TwoWayLayout) -> Self {
        let d = l.hidden_size;
        match l.mlp {
            TwoWayMlp::Sam(act) => BlockMlp::Sam(MlpBlock::new(vs, d, l.mlp_dim, act)),
            TwoWayMlp::FeedForward => {
                BlockMlp::FeedForward(FeedForward::new(vs, d, l.mlp_dim, d, l.num_hidden_layers))
            }
        }
    }

    fn forward(&self, xs: &Tensor) -> Tensor {
        match self {
            BlockMlp::Sam(m) => m.forward(xs),
            BlockMlp::FeedForward(m) => m.forward(xs),
        }
    }
}

struct Attention {
    q_proj: nn::Linear,
    k_proj: nn::Linear,
    v_proj: nn::Linear,
    out_proj: nn::Linear,
    num_heads: i64,
}

impl Attention {
    fn new(vs: nn::Path, l: &TwoWayLayout, downsample: usize) -> Self {
        let (d, inner) = (l.hidden_size, l.hidden_size / downsample);
        Attention {
            q_proj: linear(&vs / "q_proj", d, inner, true),
            k_proj: linear(&vs / "k_proj", d, inner, true),
            v_proj: linear(&vs / "v_proj", d, inner, true),
            out_proj: linear(&vs / l.out_proj, inner, d, true),
            num_heads: l.num_attention_heads as i64,
        }
    }

    /// `[N, Tq, C]`, `[N, Tk, C]`, `[N, Tk, C]` → `[N, Tq, C]`.
    fn forward(&self, q: &Tensor, k: &Tensor, v: &Tensor) -> Tensor {
        let heads = |proj: &nn::Linear, xs: &Tensor| {
            let s = xs.size();
            proj.forward(xs)
                .view([s[0], s[1], self.num_heads, -1])
                .transpose(1, 2)
        };
        let (q, k, v) = (
            heads(&self.q_proj, q),
            heads(&self.k_proj, k),
            heads(&self.v_proj, v),
        );
        let head_dim = q.size()[3];
        let out = Tensor::scaled_dot_product_attention(
            &q,
            &k,
            &v,
            None::<Tensor>,
            0.0,
            false,
            (head_dim as f64).powf(-0.5),
            false,
        );
        let s = out.size();
        self.out_proj
            .forward(&out.transpose(1, 2).reshape([s[0], s[2], -1]))
    }
}

struct TwoWayBlock {
    self_attn: Attention,
    layer_norm1: nn::LayerNorm,
    cross_attn_token_to_image: Attention,
    layer_norm2: nn::LayerNorm,
    mlp: BlockMlp,
    layer_norm3: nn::LayerNorm,
    layer_norm4: nn::LayerNorm,
    cross_attn_image_to_token: Attention,
    skip_first_layer_pe: bool,
}

impl TwoWayBlock {
    fn new(vs: nn::Path, l: &TwoWayLayout, skip_first_layer_pe: bool) -> Self {
        let norm = |name: &str| layer_norm(&vs / name, l.hidden_size, l.layer_norm_eps);
        let rate = l.block_downsample;
        TwoWayBlock {
            self_attn: Attention::new(&vs / "self_attn", l, 1),
            layer_norm1: norm("layer_norm1"),
            cross_attn_token_to_image: Attention::new(&vs / "cross_attn_token_to_image", l, rate),
            layer_norm2: norm("layer_norm2"),
            mlp: BlockMlp::new(&vs / "mlp", l),
            layer_norm3: norm("layer_norm3"),
            layer_norm4: norm("layer_norm4"),
            cross_attn_image_to_token: Attention::new(&vs / "cross_attn_image_to_token", l, rate),
            skip_first_layer_pe,
        }
    }

    fn forward(
        &self,
        queries: &Tensor,
        keys: &Tensor,
        query_pe: &Tensor,
        key_pe: &Tensor,
    ) -> (Tensor, Tensor) {
        let queries = if self.skip_first_layer_pe {
            self.self_attn.forward(queries, queries, queries)
        } else {
            let q = queries + query_pe;
            queries + self.self_attn.forward(&q, &q, queries)
        };
        let queries = self.layer_norm1.forward(&queries);
        let q = &queries + query_pe;
        let k = keys + key_pe;
        let queries = &queries + self.cross_attn_token_to_image.forward(&q, &k, keys);
        let queries = self.layer_norm2.forward(&queries);
        let queries = self
            .layer_norm3
            .forward(&(&queries + self.mlp.forward(&queries)));
        let q = &queries + query_pe;
        let keys = keys + self.cross_attn_image_to_token.forward(&k, &q, &queries);
        (queries, self.layer_norm4.forward(&keys))
    }
}

/// The mask decoders' two-way transformer (`transformer`), SAM's and SAM 2's.
pub(crate) struct TwoWayTransformer {
    layers: Vec<TwoWayBlock>,
    final_attn_token_to_image: Attention,
    layer_norm_final_attn: nn::LayerNorm,
}

impl TwoWayTransformer {
    pub(crate) fn new(vs: nn::Path, l: &TwoWayLayout) -> Self {
        let layers = &vs / "layers";
        TwoWayTransformer {
            layers: (0..l.num_hidden_layers)
                .map(|i| TwoWayBlock::new(&layers / i, l, i == 0))
                .collect(),
            final_attn_token_to_image: Attention::new(
                &vs / "final_attn_token_to_image",
                l,
                l.final_downsample,
            ),
            // transformers builds this one with nn.LayerNorm's default eps.
            layer_norm_final_attn: layer_norm(&vs / "layer_norm_final_attn", l.hidden_size, 1e-5),
        }
    }

    /// `tokens` `[N, T, C]`, `image` and `image_pe` `[N, hw, C]`.
    pub(crate) fn forward(
        &self,
        tokens: &Tensor,
        image: &Tensor,
        image_pe: &Tensor,
    ) -> (Tensor, Tensor) {
        let mut queries = tokens.shallow_clone();
        let mut keys = image.shallow_clone();
        for layer in &self.layers {
            (queries, keys) = layer.forward(&queries, &keys, tokens, image_pe);
        }
        let q = &queries + tokens;
        let k = &keys + image_pe;
        let queries = &queries + self.final_attn_token_to_image.forward(&q, &k, &keys);
        (self.layer_norm_final_attn.forward(&queries), keys)
    }
}

/// transformers' `SamFeedForward`: Linear, (ReLU, Linear) × (depth − 1).
pub(crate) struct FeedForward {
    proj_in: nn::Linear,
    layers: Vec<nn::Linear>,
    proj_out: nn::Linear,
}

impl FeedForward {
    pub(crate) fn new(
        vs: nn::Path,
        n_in: usize,
        hidden: usize,
        n_out: usize,
        depth: usize,
    ) -> Self {
        let layers = &vs / "layers";
        FeedForward {
            proj_in: linear(&vs / "proj_in", n_in, hidden, true),
            layers: (0..depth.saturating_sub(2))
                .map(|i| linear(&layers / i, hidden, hidden, true))
                .collect(),
            proj_out: linear(&vs / "proj_out", hidden, n_out, true),
        }
    }

    pub(crate) fn forward(&self, xs: &Tensor) -> Tensor {
        let mut xs = self.proj_in.forward(xs).relu();
        for layer in &self.layers {
            xs = layer.forward(&xs).relu();
        }
        self.proj_out.forward(&xs)
    }
}

/// What [`MaskDecoder::forward`] returns.
#[derive(Debug)]
pub struct MaskPrediction {
    /// `[B, P, k, 4h, 4w]` mask logits (k = `num_multimask_outputs` with multimask output, else
    /// 1), at 4× the image-embedding grid (256² for SAM).
    pub masks: Tensor,
    /// `[B, P, k]` predicted IoUs.
    pub iou_scores: Tensor,
}

/// The mask decoder (`mask_decoder`): a two-way transformer between the output and prompt
/// tokens and the image embedding, then upscaling ×4 and hypernetwork MLPs per mask token, and
/// the IoU head.
pub struct MaskDecoder {
    iou_token: Tensor,
    mask_tokens: Tensor,
    transformer: TwoWayTransformer,
    upscale_conv1: nn::ConvTranspose2D,
    upscale_conv2: nn::ConvTranspose2D,
    upscale_layer_norm: nn::LayerNorm,
    output_hypernetworks_mlps: Vec<FeedForward>,
    iou_prediction_head: FeedForward,
    hidden_size: i64,
    num_multimask_outputs: i64,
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
        let mlps = &vs / "output_hypernetworks_mlps";
        Ok(MaskDecoder {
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
            hidden_size: d as i64,
            num_multimask_outputs: c.num_multimask_outputs as i64,
        })
    }

    /// `image_embeddings` `[B, C, h, w]` (any grid), `image_pe` `[1 or B, C, h, w]` (e.g.
    /// [`PositionalEmbedding::image_wide`]), `sparse` `[B, P, n, C]` (or `None`: no point or box),
    /// `dense` `[1 or B, C, h, w]`, both from [`PromptEncoder::forward`]. Records gradients.
    pub fn forward(
        &self,
        image_embeddings: &Tensor,
        image_pe: &Tensor,
        sparse: Option<&Tensor>,
        dense: &Tensor,
        multimask_output: bool,
    ) -> Result<MaskPrediction> {
        let c = self.hidden_size;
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
        let per_image = |t: &Tensor| {
            let ts = t.size();
            ts.len() == 4 && (ts[0] == 1 || ts[0] == b) && ts[1..] == [c, h, w]
        };
        if !per_image(image_pe) {
            return Err(VisionError::shape(
                MODEL,
                "image positional embedding",
                format!("[1 or {b}, {c}, {h}, {w}]"),
                image_pe.size(),
            ));
        }
        if !per_image(dense) {
            return Err(VisionError::shape(
                MODEL,
                "dense prompt embeddings",
                format!("[1 or {b}, {c}, {h}, {w}]"),
                dense.size(),
            ));
        }
        if let Some(sp) = sparse {
            let ss = sp.size();
            if ss.len() != 4 || ss[0] != b || ss[1] == 0 || ss[3] != c {
                return Err(VisionError::shape(
                    MODEL,
                    "sparse prompt embeddings",
                    format!("[{b}, P, n, {c}]"),
                    ss,
                ));
            }
        }
        let p = sparse.map_or(1, |sp| sp.size()[1]);
        let kind = self.iou_token.kind();
        let tokens_per_prompt = self.mask_tokens.size()[0] + 1;
        let output_tokens = Tensor::cat(&[&self.iou_token, &self.mask_tokens], 0)
            .expand([b, p, tokens_per_prompt, c], false);
        let tokens = match sparse {
            Some(sp) => Tensor::cat(&[output_tokens, sp.to_kind(kind)], 2),
            None => output_tokens.contiguous(),
        };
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
        let iou_token_out = queries.select(1, 0);
        let mask_tokens_out = queries.narrow(1, 1, tokens_per_prompt - 1);

        let image = keys.transpose(1, 2).reshape([b * p, c, h, w]);
        let up = self.upscale_conv1.forward(&image);
        let up = layer_norm_channels_first(&self.upscale_layer_norm, &up).gelu("none");
        let up = self.upscale_conv2.forward(&up).gelu("none");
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
            .view([b, p, -1]);
        let (start, len) = if multimask_output {
            (1, self.num_multimask_outputs)
        } else {
            (0, 1)
        };
        Ok(MaskPrediction {
            masks: masks.narrow(2, start, len),
            iou_scores: iou.narrow(2, start, len),
        })
    }
}

// ------------------------------------------------------------------------------------------
// The model.

/// One image's prompt in the model's input frame (pixels of the `image_size`² input; map points
/// of the original image with [`Preprocessed::to_input_frame`]).
#[derive(Debug, Default)]
pub struct Prompt {
    /// (x, y) points.
    pub points: Vec<[f64; 2]>,
    /// One per point: 1 positive, 0 negative, −1 padding (not a point).
    pub labels: Vec<i64>,
    /// (x1, y1, x2, y2).
    pub bbox: Option<[f64; 4]>,
    /// A previous prediction's low-resolution mask logits, `[256, 256]`, `[1, 256, 256]` or
    /// `[1, 1, 256, 256]` (4× the image-embedding grid).
    pub mask_logits: Option<Tensor>,
}

impl Prompt {
    /// As [`PromptTensors`] with B = P = 1.
    pub fn to_tensors(&self, device: Device) -> Result<PromptTensors> {
        if self.points.len() != self.labels.len() {
            return Err(VisionError::shape(
                MODEL,
                "prompt labels",
                format!("one per point ({})", self.points.len()),
                self.labels.len(),
            ));
        }
        let n = self.points.len() as i64;
        let (points, labels) = if n == 0 {
            (None, None)
        } else {
            let flat: Vec<f32> = self
                .points
                .iter()
                .flat_map(|p| [p[0] as f32, p[1] as f32])
                .collect();
            (
                Some(
                    Tensor::from_slice(&flat)
                        .view([1, 1, n, 2])
                        .to_device(device),
                ),
                Some(
                    Tensor::from_slice(&self.labels)
                        .view([1, 1, n])
                        .to_device(device),
                ),
            )
        };
        let boxes = self.bbox.map(|b| {
            let b: Vec<f32> = b.iter().map(|&v| v as f32).collect();
            Tensor::from_slice(&b).view([1, 1, 4]).to_device(device)
        });
        let masks = match &self.mask_logits {
            None => None,
            Some(m) => {
                let s = m.size();
                let (mh, mw) = match s.as_slice() {
                    [h, w] | [1, h, w] | [1, 1, h, w] => (*h, *w),
                    _ => {
                        return Err(VisionError::shape(
                            MODEL,
                            "prompt mask_logits",
                            "[H, W], [1, H, W] or [1, 1, H, W]",
                            s,
                        ));
                    }
                };
                Some(m.reshape([1, 1, mh, mw]).to_device(device))
            }
        };
        Ok(PromptTensors {
            points,
            labels,
            boxes,
            masks,
        })
    }
}

/// What [`Sam::decode`] returns for one prompt.
#[derive(Debug)]
pub struct Decoded {
    /// `[k, 4h, 4w]` low-resolution mask logits (256² for SAM; see [`postprocess_masks`]); k is
    /// 3 with multimask output, else 1.
    pub masks_logits: Tensor,
    /// `[k]` predicted IoUs.
    pub iou_scores: Tensor,
}

pub struct Sam {
    shared_image_embedding: PositionalEmbedding,
    vision_encoder: VisionEncoder,
    prompt_encoder: PromptEncoder,
    mask_decoder: MaskDecoder,
    config: Config,
    device: Device,
}

impl Sam {
    /// Builds the variables under `vs` with the Hub's names, initialised as for training from
    /// scratch (load a checkpoint into the VarStore afterwards).
    pub fn new(vs: nn::Path, config: &Config) -> Result<Self> {
        config.validate()?;
        let v = &config.vision_config;
        Ok(Sam {
            shared_image_embedding: PositionalEmbedding::new(
                &vs / "shared_image_embedding",
                v.num_pos_feats,
                (v.hidden_size / 2) as f64,
            ),
            vision_encoder: VisionEncoder::new(&vs / "vision_encoder", v)?,
            prompt_encoder: PromptEncoder::new(
                &vs / "prompt_encoder",
                &config.prompt_encoder_config,
            )?,
            mask_decoder: MaskDecoder::new(&vs / "mask_decoder", &config.mask_decoder_config)?,
            config: config.clone(),
            device: vs.device(),
        })
    }

    /// Loads a safetensors checkpoint in the Hub's key layout (transformers' `SamModel` state
    /// dict, with or without the tied `prompt_encoder.shared_embedding.positional_embedding`,
    /// which must then equal `shared_image_embedding`'s). A missing file is
    /// [`VisionError::WeightsMissing`]; a missing key, a shape that differs, or a key of SAM's
    /// tree that the config has no place for is [`VisionError::WeightsMismatch`].
    pub fn load(path: &Path, config: &Config, device: Device) -> Result<Self> {
        let mut checkpoint = Checkpoint::open(MODEL, path, WEIGHTS_HINT)?;
        let mismatch = |detail: String, path: &Path| VisionError::WeightsMismatch {
            model: MODEL,
            path: path.to_path_buf(),
            detail,
        };
        if let Some(tied) = checkpoint.tensors.remove(TIED_KEY)
            && let Some(shared) = checkpoint.tensors.get(SHARED_KEY)
            && (tied.size() != shared.size()
                || !tied
                    .to_kind(Kind::Float)
                    .equal(&shared.to_kind(Kind::Float)))
        {
            return Err(mismatch(
                format!("{TIED_KEY} differs from {SHARED_KEY} (transformers ties them)"),
                &checkpoint.path,
            ));
        }
        let mut vs = nn::VarStore::new(device);
        let model = Sam::new(vs.root(), config)?;
        let unused = checkpoint.load_into(MODEL, &mut vs)?;
        let (ours, other): (Vec<String>, Vec<String>) = unused.into_iter().partition(|k| {
            [
                "shared_image_embedding.",
                "vision_encoder.",
                "prompt_encoder.",
                "mask_decoder.",
            ]
            .iter()
            .any(|p| k.starts_with(p))
        });
        if !ours.is_empty() {
            return Err(mismatch(
                format!(
                    "the config has no variable for {ours:?} (check qkv_bias, use_abs_pos, \
                     use_rel_pos, num_hidden_layers, iou_head_depth)"
                ),
                &checkpoint.path,
            ));
        }
        if !other.is_empty() {
            tracing::debug!(path = %checkpoint.path.display(), ?other, "SAM: checkpoint keys ignored");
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

    /// `pixels` `[B, 3, 1024, 1024]` (see [`preprocess`]) → image embeddings `[B, 256, 64, 64]`
    /// (for the Hub configs).
    pub fn image_embeddings(&self, pixels: &Tensor) -> Result<Tensor> {
        tch::no_grad(|| self.vision_encoder.forward(pixels))
    }

    /// `[1, C, h, w]`: the shared positional embedding of an `h × w` image-embedding grid.
    pub fn image_positional_embeddings(&self, h: i64, w: i64) -> Tensor {
        tch::no_grad(|| self.shared_image_embedding.image_wide(h, w))
    }

    /// The prompt encoder's sparse and dense embeddings for an `h × w` embedding grid.
    pub fn prompt_embeddings(
        &self,
        prompts: &PromptTensors,
        grid: (i64, i64),
    ) -> Result<PromptEmbeddings> {
        tch::no_grad(|| {
            self.prompt_encoder
                .forward(&self.shared_image_embedding, prompts, grid)
        })
    }

    /// Batched decoding, as transformers' `SamModel(image_embeddings=…)`: `embeddings`
    /// `[B, C, h, w]`, prompts with the same B.
    pub fn decode_tensors(
        &self,
        embeddings: &Tensor,
        prompts: &PromptTensors,
        multimask_output: bool,
    ) -> Result<MaskPrediction> {
        let s = embeddings.size();
        if s.len() != 4 {
            return Err(VisionError::shape(
                MODEL,
                "image embeddings",
                "[B, C, h, w]",
                s,
            ));
        }
        let embeddings = embeddings.to_device(self.device);
        tch::no_grad(|| {
            let prompt = self.prompt_embeddings(prompts, (s[2], s[3]))?;
            let pe = self.shared_image_embedding.image_wide(s[2], s[3]);
            self.mask_decoder.forward(
                &embeddings,
                &pe,
                prompt.sparse.as_ref(),
                &prompt.dense,
                multimask_output,
            )
        })
    }

    /// One image's embeddings `[1, C, h, w]` and one prompt → its masks and IoU scores.
    pub fn decode(
        &self,
        embeddings: &Tensor,
        prompt: &Prompt,
        multimask_output: bool,
    ) -> Result<Decoded> {
        if embeddings.size().first() != Some(&1) {
            return Err(VisionError::shape(
                MODEL,
                "image embeddings",
                "[1, C, h, w] (one image; see decode_tensors for batches)",
                embeddings.size(),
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
        })
    }
}

// ------------------------------------------------------------------------------------------
// Pre- and postprocessing.

/// An image prepared as `SamProcessor` does, and the geometry to map prompts and masks.
#[derive(Debug)]
pub struct Preprocessed {
    /// `[1, 3, S, S]`: resized so that the longer side is S, ImageNet-normalised, zero-padded
    /// bottom-right.
    pub pixels: Tensor,
    /// `(height, width)` of the original image.
    pub original_size: (usize, usize),
    /// `(height, width)` after resizing (the unpadded part of `pixels`).
    pub resized_size: (usize, usize),
    /// S.
    pub input_size: usize,
}

impl Preprocessed {
    /// `pixels` with the padding cut back to the resized image, rounded up to a multiple of
    /// `multiple` on each side: for a fully convolutional encoder (SimSam's), which need not
    /// spend a quarter of its time on the padding of a 4:3 frame.
    pub fn unpadded_pixels(&self, multiple: usize) -> Tensor {
        let m = multiple.max(1);
        let (rh, rw) = self.resized_size;
        let side = |len: usize| (len.div_ceil(m) * m).min(self.input_size) as i64;
        self.pixels
            .narrow(2, 0, side(rh))
            .narrow(3, 0, side(rw))
            .contiguous()
    }

    /// A point (x, y) of the original image → the model's input frame (each axis scaled by
    /// resized / original, as `SamProcessor` maps `input_points`).
    pub fn to_input_frame(&self, point: [f64; 2]) -> [f64; 2] {
        let (oh, ow) = self.original_size;
        let (rh, rw) = self.resized_size;
        [
            point[0] * rw as f64 / ow as f64,
            point[1] * rh as f64 / oh as f64,
        ]
    }

    /// A box (x1, y1, x2, y2) of the original image → the model's input frame.
    pub fn box_to_input_frame(&self, bbox: [f64; 4]) -> [f64; 4] {
        let [x1, y1] = self.to_input_frame([bbox[0], bbox[1]]);
        let [x2, y2] = self.to_input_frame([bbox[2], bbox[3]]);
        [x1, y1, x2, y2]
    }
}

/// `SamImageProcessor`'s size rule: longer side `input_size`, each side rounded half up.
pub fn resized_size(height: usize, width: usize, input_size: usize) -> (usize, usize) {
    let scale = input_size as f64 / height.max(width).max(1) as f64;
    let round = |side: usize| ((side as f64 * scale + 0.5) as usize).max(1);
    (round(height), round(width))
}

/// Resize (bilinear, the `image` crate's triangle filter: antialiased when shrinking) so that
/// the longer side is `input_size` (1024 for SAM), normalise with [`PIXEL_MEAN`]/[`PIXEL_STD`],
/// pad with zeros bottom-right to `input_size`².
pub fn preprocess(image: &RgbImage, input_size: usize, device: Device) -> Preprocessed {
    let (w, h) = image.dimensions();
    let (rh, rw) = resized_size(h as usize, w as usize, input_size);
    let resized = if (rw as u32, rh as u32) == (w, h) {
        image.clone()
    } else {
        image::imageops::resize(image, rw as u32, rh as u32, FilterType::Triangle)
    };
    let stat = |v: &[f64; 3]| {
        Tensor::from_slice(v)
            .to_kind(Kind::Float)
            .to_device(device)
            .view([1, 3, 1, 1])
    };
    let normalised =
        (crate::image::rgb_to_tensor(&resized, device) - stat(&PIXEL_MEAN)) / stat(&PIXEL_STD);
    let s = input_size as i64;
    let pixels = normalised
        .constant_pad_nd([0, s - rw as i64, 0, s - rh as i64])
        .contiguous();
    Preprocessed {
        pixels,
        original_size: (h as usize, w as usize),
        resized_size: (rh, rw),
        input_size,
    }
}

/// `SamProcessor.post_process_masks` without the threshold: low-resolution logits `[..., h, w]`
/// → bilinear to `input_size`², the padding cropped, bilinear to the original size:
/// `[..., H, W]` logits (a mask is `logits > 0`).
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
    let lead = &s[..s.len() - 2];
    let input = pre.input_size as i64;
    let (rh, rw) = (pre.resized_size.0 as i64, pre.resized_size.1 as i64);
    let (oh, ow) = (pre.original_size.0 as i64, pre.original_size.1 as i64);
    let flat = low_res.reshape([1, -1, h, w]);
    let up = flat
        .upsample_bilinear2d([input, input], false, None, None)
        .narrow(2, 0, rh)
        .narrow(3, 0, rw)
        .upsample_bilinear2d([oh, ow], false, None, None);
    let mut out_shape = lead.to_vec();
    out_shape.extend([oh, ow]);
    Ok(up.reshape(out_shape.as_slice()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn official_configs() {
        for (c, dim, depth, heads, global) in [
            (Config::vit_b(), 768, 12, 12, [2, 5, 8, 11]),
            (Config::vit_l(), 1024, 24, 16, [5, 11, 17, 23]),
            (Config::vit_h(), 1280, 32, 16, [7, 15, 23, 31]),
        ] {
            let v = &c.vision_config;
            assert_eq!(
                (v.hidden_size, v.num_hidden_layers, v.num_attention_heads),
                (dim, depth, heads)
            );
            assert_eq!(v.global_attn_indexes, global);
            assert_eq!(v.mlp_dim(), 4 * dim);
            assert_eq!((v.grid(), v.window_size, v.output_channels), (64, 14, 256));
            c.validate().expect("valid");
        }
        let json = r#"{"model_type": "sam", "vision_config": {"hidden_size": 1280,
            "num_hidden_layers": 32, "num_attention_heads": 16, "mlp_dim": 5120, "scale": 640,
            "global_attn_indexes": [7, 15, 23, 31]}, "prompt_encoder_config":
            {"image_embedding_size": 64}, "mask_decoder_config": {"hidden_act": "relu"},
            "initializer_range": 0.02}"#;
        let mut parsed: Config = serde_json::from_str(json).expect("parses");
        assert_eq!(parsed.vision_config.mlp_dim, Some(5120));
        parsed.vision_config.mlp_dim = None;
        assert_eq!(parsed, Config::vit_h());
    }

    #[test]
    fn resize_rule_and_frames() {
        assert_eq!(resized_size(500, 741, 1024), (691, 1024));
        assert_eq!(resized_size(1408, 1408, 1024), (1024, 1024));
        let pre = preprocess(&RgbImage::new(741, 500), 1024, Device::Cpu);
        assert_eq!(pre.pixels.size(), [1, 3, 1024, 1024]);
        assert_eq!(pre.resized_size, (691, 1024));
        let [x, y] = pre.to_input_frame([741.0, 500.0]);
        assert!((x - 1024.0).abs() < 1e-9 && (y - 691.0).abs() < 1e-9);
        // The padding is zero, the image part black normalised.
        let pad = pre.pixels.narrow(2, 691, 1024 - 691);
        assert_eq!(pad.abs().max().double_value(&[]), 0.0);
        // Unpadded: the image part rounded up to the multiple, the same values.
        let cut = pre.unpadded_pixels(16);
        assert_eq!(cut.size(), [1, 3, 704, 1024]);
        assert!(cut.equal(&pre.pixels.narrow(2, 0, 704)));
        // A 640×480 frame at SimSam's automatic 576: 432 rows, already a multiple of 16.
        let pre = preprocess(&RgbImage::new(640, 480), 576, Device::Cpu);
        assert_eq!(pre.unpadded_pixels(16).size(), [1, 3, 432, 576]);
    }
}
