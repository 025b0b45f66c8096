//! DINOv3 ViT (Siméoni et al., 2025): a plain ViT with 16×16 patches, a CLS token, register
//! ("storage") tokens, 2-D RoPE on the patch tokens, layer scale and a plain or SwiGLU MLP.
//!
//! Ported from reading transformers' `DINOv3ViTModel` (5.27) and facebookresearch/dinov3; the
//! struct tree equals the Hugging Face Hub checkpoints' key tree (`embeddings.*`, `layer.{i}.*`,
//! `norm.*`). [`DinoV3::load`] also takes Meta's original layout and transformers 5's in-memory
//! one ([`hf_key`], [`to_hf_layout`]).
//!
//! Inference behaviour only: the RoPE coordinate augmentations (`pos_embed_shift`, `_jitter`,
//! `_rescale`), drop path and dropout are training-time and are ignored.
//!
//! Layer indices ([`DinoV3::forward_with_layers`], [`DinoV3::dense_features`]) follow
//! transformers' `output_hidden_states`: 0 is the embeddings (tokens before block 0), `i` in
//! `1..=num_hidden_layers` the output of block `i` (1-based), before the final norm.

use std::collections::HashMap;
use std::path::Path;

use image::RgbImage;
use image::imageops::FilterType;
use serde::Deserialize;
use tch::nn::{self, Module};
use tch::{Device, Kind, Tensor};

use crate::error::{Result, VisionError};
use crate::weights::Checkpoint;

const MODEL: &str = "DINOv3";
const WEIGHTS_HINT: &str = "; DINOv3's weights are under Meta's licence, so setup.sh does not \
    fetch them: download a checkpoint (a facebook/dinov3-* model.safetensors from the Hugging \
    Face Hub, or Meta's .pth saved as safetensors) and point `weights` at it";

/// ImageNet statistics the DINOv3 checkpoints were trained with (RGB, for `[0, 1]` pixels).
pub const IMAGENET_MEAN: [f64; 3] = [0.485, 0.456, 0.406];
pub const IMAGENET_STD: [f64; 3] = [0.229, 0.224, 0.225];

/// The MLP's activation, by transformers' `hidden_act` name.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
pub enum Activation {
    /// Exact (erf) GELU.
    #[default]
    #[serde(rename = "gelu")]
    Gelu,
    #[serde(rename = "gelu_pytorch_tanh", alias = "gelu_new")]
    GeluTanh,
    #[serde(rename = "silu", alias = "swish")]
    Silu,
}

impl Activation {
    fn apply(self, xs: &Tensor) -> Tensor {
        match self {
            Activation::Gelu => xs.gelu("none"),
            Activation::GeluTanh => xs.gelu("tanh"),
            Activation::Silu => xs.silu(),
        }
    }
}

/// transformers' `DINOv3ViTConfig` (a Hub `config.json` deserialises into it; unknown fields such
/// as `model_type` or `out_indices` are ignored). Defaults are transformers' defaults.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(default)]
pub struct Config {
    pub patch_size: usize,
    pub hidden_size: usize,
    pub intermediate_size: usize,
    pub num_hidden_layers: usize,
    pub num_attention_heads: usize,
    pub hidden_act: Activation,
    pub layer_norm_eps: f64,
    /// Base period of the RoPE frequencies.
    pub rope_theta: f64,
    /// The training resolution; inference takes any multiple of `patch_size`.
    pub image_size: usize,
    pub num_channels: usize,
    pub query_bias: bool,
    pub key_bias: bool,
    pub value_bias: bool,
    pub proj_bias: bool,
    pub mlp_bias: bool,
    /// Initial layer-scale value (training only: the checkpoint holds the learnt scales).
    pub layerscale_value: f64,
    /// SwiGLU (`gate_proj`, `up_proj`, `down_proj`) rather than a two-layer MLP.
    pub use_gated_mlp: bool,
    pub num_register_tokens: usize,
    // Training-only (kept so that a config.json round-trips): RoPE coordinate augmentations,
    // dropout, drop path, init.
    pub pos_embed_shift: Option<f64>,
    pub pos_embed_jitter: Option<f64>,
    pub pos_embed_rescale: Option<f64>,
    pub attention_dropout: f64,
    pub drop_path_rate: f64,
    pub initializer_range: f64,
}

impl Default for Config {
    fn default() -> Self {
        Config {
            patch_size: 16,
            hidden_size: 384,
            intermediate_size: 1536,
            num_hidden_layers: 12,
            num_attention_heads: 6,
            hidden_act: Activation::Gelu,
            layer_norm_eps: 1e-5,
            rope_theta: 100.0,
            image_size: 224,
            num_channels: 3,
            query_bias: true,
            key_bias: false,
            value_bias: true,
            proj_bias: true,
            mlp_bias: true,
            layerscale_value: 1.0,
            use_gated_mlp: false,
            num_register_tokens: 0,
            pos_embed_shift: None,
            pos_embed_jitter: None,
            pos_embed_rescale: Some(2.0),
            attention_dropout: 0.0,
            drop_path_rate: 0.0,
            initializer_range: 0.02,
        }
    }
}

impl Config {
    /// ViT-S/16 (facebook/dinov3-vits16-pretrain-lvd1689m): 384-d, 12 layers, 6 heads, GELU MLP
    /// 1536, 4 registers.
    pub fn vits16() -> Self {
        Config {
            num_register_tokens: 4,
            ..Config::default()
        }
    }

    /// ViT-S+/16 (…-vits16plus-…): as S/16 with a SwiGLU MLP of 1536 (SiLU).
    pub fn vitsplus16() -> Self {
        Config {
            use_gated_mlp: true,
            hidden_act: Activation::Silu,
            ..Config::vits16()
        }
    }

    /// ViT-B/16: 768-d, 12 layers, 12 heads, GELU MLP 3072, 4 registers.
    pub fn vitb16() -> Self {
        Config {
            hidden_size: 768,
            intermediate_size: 3072,
            num_attention_heads: 12,
            ..Config::vits16()
        }
    }

    /// ViT-L/16: 1024-d, 24 layers, 16 heads, GELU MLP 4096, 4 registers.
    pub fn vitl16() -> Self {
        Config {
            hidden_size: 1024,
            intermediate_size: 4096,
            num_hidden_layers: 24,
            num_attention_heads: 16,
            ..Config::vits16()
        }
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

    pub fn head_dim(&self) -> usize {
        self.hidden_size / self.num_attention_heads.max(1)
    }

    /// CLS plus register tokens, ahead of the patch tokens.
    pub fn num_prefix_tokens(&self) -> usize {
        1 + self.num_register_tokens
    }

    fn validate(&self) -> Result<()> {
        let bad = |detail: String| {
            Err(VisionError::Config {
                model: MODEL,
                detail,
            })
        };
        if self.patch_size == 0 || self.hidden_size == 0 || self.num_channels == 0 {
            return bad(format!(
                "patch_size ({}), hidden_size ({}) and num_channels ({}) must be positive",
                self.patch_size, self.hidden_size, self.num_channels
            ));
        }
        if self.num_attention_heads == 0
            || !self.hidden_size.is_multiple_of(self.num_attention_heads)
        {
            return bad(format!(
                "hidden_size {} is not a multiple of num_attention_heads {}",
                self.hidden_size, self.num_attention_heads
            ));
        }
        // RoPE gives each axis head_dim / 4 frequencies, each a (cos, sin) pair.
        if !self.head_dim().is_multiple_of(4) {
            return bad(format!(
                "head dim {} must be a multiple of 4 (RoPE)",
                self.head_dim()
            ));
        }
        Ok(())
    }
}

/// Source layouts → the Hub's: `(pattern, replacement)`, where a pattern matches a key's prefix
/// (the rest of the key is kept) and `{i}` stands for a block index. Keys no pattern matches are
/// taken as Hub names already. Tensor surgery the names alone cannot express is in
/// [`to_hf_layout`].
const KEY_MAP: &[(&str, &str)] = &[
    // transformers ≥ 5 keeps the blocks under an encoder named `model` in memory.
    ("model.layer.{i}.", "layer.{i}."),
    // facebookresearch/dinov3.
    ("cls_token", "embeddings.cls_token"),
    ("storage_tokens", "embeddings.register_tokens"),
    ("mask_token", "embeddings.mask_token"),
    ("patch_embed.proj.", "embeddings.patch_embeddings."),
    ("rope_embed.periods", ROPE_PERIODS),
    ("blocks.{i}.norm1.", "layer.{i}.norm1."),
    ("blocks.{i}.norm2.", "layer.{i}.norm2."),
    ("blocks.{i}.attn.qkv.", "layer.{i}.attention.qkv."),
    ("blocks.{i}.attn.proj.", "layer.{i}.attention.o_proj."),
    ("blocks.{i}.ls1.gamma", "layer.{i}.layer_scale1.lambda1"),
    ("blocks.{i}.ls2.gamma", "layer.{i}.layer_scale2.lambda1"),
    ("blocks.{i}.mlp.fc1.", "layer.{i}.mlp.up_proj."),
    ("blocks.{i}.mlp.fc2.", "layer.{i}.mlp.down_proj."),
    // Meta's SwiGLU: w3(silu(w1 x) * w2 x).
    ("blocks.{i}.mlp.w1.", "layer.{i}.mlp.gate_proj."),
    ("blocks.{i}.mlp.w2.", "layer.{i}.mlp.up_proj."),
    ("blocks.{i}.mlp.w3.", "layer.{i}.mlp.down_proj."),
];

/// Meta's RoPE periods buffer: no variable (they follow from `rope_theta`), checked then dropped.
const ROPE_PERIODS: &str = "rope_embed.periods";

/// The Hub name of a checkpoint key, by [`KEY_MAP`]; `None` when no pattern matches (a Hub key,
/// or one this model does not know).
pub fn hf_key(key: &str) -> Option<String> {
    KEY_MAP.iter().find_map(|(pattern, replacement)| {
        let (rest, index) = match pattern.split_once("{i}") {
            None => (key.strip_prefix(pattern)?, None),
            Some((head, tail)) => {
                let after = key.strip_prefix(head)?;
                let digits =
                    after.len() - after.trim_start_matches(|c: char| c.is_ascii_digit()).len();
                if digits == 0 {
                    return None;
                }
                (after[digits..].strip_prefix(tail)?, Some(&after[..digits]))
            }
        };
        let out = match index {
            None => (*replacement).to_string(),
            Some(i) => replacement.replace("{i}", i),
        };
        Some(out + rest)
    })
}

/// Renames a checkpoint's tensors into the Hub layout ([`hf_key`]) and does what Meta's layout
/// needs beyond names: the fused `qkv` is split into `q_proj`/`k_proj`/`v_proj` (its bias times
/// its `bias_mask`, which zeroes the key bias; a key bias that is all zero is dropped when the
/// config has none), `mask_token` `[1, C]` becomes `[1, 1, C]`, and `rope_embed.periods` is
/// checked against `rope_theta` and dropped. The error is a description for `WeightsMismatch`.
pub fn to_hf_layout(
    tensors: HashMap<String, Tensor>,
    config: &Config,
) -> std::result::Result<HashMap<String, Tensor>, String> {
    let mut out = HashMap::with_capacity(tensors.len());
    for (key, tensor) in tensors {
        out.insert(hf_key(&key).unwrap_or(key), tensor);
    }
    if let Some(periods) = out.remove(ROPE_PERIODS) {
        let expected = rope_inv_freq(config, Device::Cpu).reciprocal();
        let periods = periods.to_kind(Kind::Float).to_device(Device::Cpu);
        let agree = periods.size() == expected.size()
            && expected.numel() > 0
            && ((&periods - &expected).abs() / &expected)
                .max()
                .double_value(&[])
                < 1e-4;
        if !agree {
            return Err(format!(
                "its rope_embed.periods ({:?}) are not those of rope_theta {} with head dim {}",
                periods.size(),
                config.rope_theta,
                config.head_dim()
            ));
        }
    }
    if let Some(mask) = out.get("embeddings.mask_token")
        && mask.dim() == 2
    {
        let mask = mask.unsqueeze(0);
        out.insert("embeddings.mask_token".into(), mask);
    }
    for i in 0..config.num_hidden_layers {
        let prefix = format!("layer.{i}.attention.");
        let masked = out.remove(&format!("{prefix}qkv.bias_mask"));
        if let Some(weight) = out.remove(&format!("{prefix}qkv.weight")) {
            for (name, part) in ["q_proj", "k_proj", "v_proj"]
                .iter()
                .zip(split3(&weight, "qkv.weight")?)
            {
                out.insert(format!("{prefix}{name}.weight"), part);
            }
        }
        if let Some(bias) = out.remove(&format!("{prefix}qkv.bias")) {
            let bias = match &masked {
                Some(mask) if mask.size() == bias.size() => &bias * mask.to_kind(bias.kind()),
                Some(mask) => {
                    return Err(format!(
                        "{prefix}qkv.bias_mask is {:?}, its bias {:?}",
                        mask.size(),
                        bias.size()
                    ));
                }
                None => bias,
            };
            let [q, k, v] = split3(&bias, "qkv.bias")?;
            out.insert(format!("{prefix}q_proj.bias"), q);
            // Meta masks the key bias to zero; the Hub drops it (key_bias false). A non-zero one
            // without a variable for it is reported as a mismatch by `DinoV3::load`.
            let zero = k.abs().max().double_value(&[]) == 0.0;
            if config.key_bias || !zero {
                out.insert(format!("{prefix}k_proj.bias"), k);
            }
            out.insert(format!("{prefix}v_proj.bias"), v);
        }
    }
    Ok(out)
}

fn split3(fused: &Tensor, what: &str) -> std::result::Result<[Tensor; 3], String> {
    let rows = fused.size().first().copied().unwrap_or(0);
    if rows % 3 != 0 || rows == 0 {
        return Err(format!(
            "fused {what} has shape {:?}, not 3·C rows",
            fused.size()
        ));
    }
    let n = rows / 3;
    Ok([0, 1, 2].map(|j| fused.narrow(0, j * n, n).contiguous()))
}

/// `1 / theta^(4j / head_dim)` for `j < head_dim / 4`, as transformers computes its `inv_freq`.
fn rope_inv_freq(config: &Config, device: Device) -> Tensor {
    let head_dim = config.head_dim() as f64;
    let step = 4.0 / head_dim;
    let exponents: Vec<f32> = (0..config.head_dim() / 4)
        .map(|j| (j as f64 * step) as f32)
        .collect();
    Tensor::pow_scalar(config.rope_theta, &Tensor::from_slice(&exponents))
        .reciprocal()
        .to_device(device)
}

struct Embeddings {
    cls_token: Tensor,
    /// Only used in masked-image pre-training; kept so that the key tree matches the checkpoint.
    #[allow(dead_code)]
    mask_token: Tensor,
    register_tokens: Tensor,
    patch_embeddings: nn::Conv2D,
}

impl Embeddings {
    fn new(vs: nn::Path, c: &Config) -> Self {
        let dim = c.hidden_size as i64;
        let patch = c.patch_size as i64;
        Embeddings {
            cls_token: vs.zeros("cls_token", &[1, 1, dim]),
            mask_token: vs.zeros("mask_token", &[1, 1, dim]),
            register_tokens: vs.zeros("register_tokens", &[1, c.num_register_tokens as i64, dim]),
            patch_embeddings: nn::conv2d(
                &vs / "patch_embeddings",
                c.num_channels as i64,
                dim,
                patch,
                nn::ConvConfig {
                    stride: patch,
                    ..Default::default()
                },
            ),
        }
    }

    /// `[B, 1 + R + N, C]`: CLS, registers, patches in row-major order.
    fn forward(&self, pixels: &Tensor) -> Tensor {
        let batch = pixels.size()[0];
        let patches = self
            .patch_embeddings
            .forward(pixels)
            .flatten(2, 3)
            .transpose(1, 2);
        let cls = self.cls_token.expand([batch, -1, -1], false);
        let registers = self.register_tokens.expand([batch, -1, -1], false);
        Tensor::cat(&[cls, registers, patches], 1)
    }
}

struct Attention {
    q_proj: nn::Linear,
    k_proj: nn::Linear,
    v_proj: nn::Linear,
    o_proj: nn::Linear,
    num_heads: i64,
    head_dim: i64,
}

fn linear(vs: nn::Path, n_in: usize, n_out: usize, bias: bool) -> nn::Linear {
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

/// `(x1, x2) -> (-x2, x1)` over the last dim's halves, RoPE's rotation partner.
fn rotate_half(xs: &Tensor) -> Tensor {
    let half = xs.size()[xs.dim() - 1] / 2;
    Tensor::cat(&[-xs.narrow(-1, half, half), xs.narrow(-1, 0, half)], -1)
}

/// RoPE on the patch tokens only (the last `cos.size()[0]` of dim 2); CLS and registers keep no
/// position.
fn apply_rope(xs: &Tensor, cos: &Tensor, sin: &Tensor) -> Tensor {
    let tokens = xs.size()[2];
    let patches = cos.size()[0];
    let prefix = xs.narrow(2, 0, tokens - patches);
    let rest = xs.narrow(2, tokens - patches, patches);
    let rotated = &rest * cos + rotate_half(&rest) * sin;
    Tensor::cat(&[prefix, rotated], 2)
}

impl Attention {
    fn new(vs: nn::Path, c: &Config) -> Self {
        let d = c.hidden_size;
        Attention {
            q_proj: linear(&vs / "q_proj", d, d, c.query_bias),
            k_proj: linear(&vs / "k_proj", d, d, c.key_bias),
            v_proj: linear(&vs / "v_proj", d, d, c.value_bias),
            o_proj: linear(&vs / "o_proj", d, d, c.proj_bias),
            num_heads: c.num_attention_heads as i64,
            head_dim: c.head_dim() as i64,
        }
    }

    fn forward(&self, xs: &Tensor, cos: &Tensor, sin: &Tensor) -> Tensor {
        let (b, t) = (xs.size()[0], xs.size()[1]);
        let heads = |proj: &nn::Linear| {
            proj.forward(xs)
                .view([b, t, self.num_heads, self.head_dim])
                .transpose(1, 2)
        };
        let q = apply_rope(&heads(&self.q_proj), cos, sin);
        let k = apply_rope(&heads(&self.k_proj), cos, sin);
        let v = heads(&self.v_proj);
        let scale = (self.head_dim as f64).powf(-0.5);
        let attn = Tensor::scaled_dot_product_attention(
            &q,
            &k,
            &v,
            None::<Tensor>,
            0.0,
            false,
            scale,
            false,
        );
        self.o_proj
            .forward(&attn.transpose(1, 2).reshape([b, t, -1]))
    }
}

enum Mlp {
    Plain {
        up_proj: nn::Linear,
        down_proj: nn::Linear,
    },
    Gated {
        gate_proj: nn::Linear,
        up_proj: nn::Linear,
        down_proj: nn::Linear,
    },
}

impl Mlp {
    fn new(vs: nn::Path, c: &Config) -> Self {
        let (d, h, bias) = (c.hidden_size, c.intermediate_size, c.mlp_bias);
        if c.use_gated_mlp {
            Mlp::Gated {
                gate_proj: linear(&vs / "gate_proj", d, h, bias),
                up_proj: linear(&vs / "up_proj", d, h, bias),
                down_proj: linear(&vs / "down_proj", h, d, bias),
            }
        } else {
            Mlp::Plain {
                up_proj: linear(&vs / "up_proj", d, h, bias),
                down_proj: linear(&vs / "down_proj", h, d, bias),
            }
        }
    }

    fn forward(&self, xs: &Tensor, act: Activation) -> Tensor {
        match self {
            Mlp::Plain { up_proj, down_proj } => {
                down_proj.forward(&act.apply(&up_proj.forward(xs)))
            }
            Mlp::Gated {
                gate_proj,
                up_proj,
                down_proj,
            } => down_proj.forward(&(act.apply(&gate_proj.forward(xs)) * up_proj.forward(xs))),
        }
    }
}

struct Layer {
    norm1: nn::LayerNorm,
    attention: Attention,
    /// `layer_scale1.lambda1`.
    layer_scale1: Tensor,
    norm2: nn::LayerNorm,
    mlp: Mlp,
    layer_scale2: Tensor,
}

fn layer_norm(vs: nn::Path, c: &Config) -> nn::LayerNorm {
    nn::layer_norm(
        vs,
        vec![c.hidden_size as i64],
        nn::LayerNormConfig {
            eps: c.layer_norm_eps,
            ..Default::default()
        },
    )
}

impl Layer {
    fn new(vs: nn::Path, c: &Config) -> Self {
        let dim = c.hidden_size as i64;
        Layer {
            norm1: layer_norm(&vs / "norm1", c),
            attention: Attention::new(&vs / "attention", c),
            layer_scale1: (&vs / "layer_scale1").ones("lambda1", &[dim]),
            norm2: layer_norm(&vs / "norm2", c),
            mlp: Mlp::new(&vs / "mlp", c),
            layer_scale2: (&vs / "layer_scale2").ones("lambda1", &[dim]),
        }
    }

    fn forward(&self, xs: &Tensor, cos: &Tensor, sin: &Tensor, act: Activation) -> Tensor {
        let xs =
            xs + self.attention.forward(&self.norm1.forward(xs), cos, sin) * &self.layer_scale1;
        &xs + self.mlp.forward(&self.norm2.forward(&xs), act) * &self.layer_scale2
    }
}

/// What [`DinoV3::forward_with_layers`] returns.
#[derive(Debug)]
pub struct DinoOutput {
    /// `[B, 1 + R + N, C]` after the final norm: CLS, `R` registers, `N = H/16 · W/16` patches
    /// in row-major order.
    pub last_hidden_state: Tensor,
    /// One `[B, 1 + R + N, C]` per requested layer, in the order asked, before the final norm
    /// (0: the embeddings; `i`: the output of block `i`).
    pub hidden_states: Vec<Tensor>,
}

pub struct DinoV3 {
    embeddings: Embeddings,
    layer: Vec<Layer>,
    norm: nn::LayerNorm,
    /// transformers' non-persistent `inv_freq`, `[head_dim / 4]`.
    inv_freq: Tensor,
    config: Config,
    device: Device,
}

impl DinoV3 {
    /// Builds the variables under `vs` with the Hub's names (`embeddings.*`, `layer.{i}.*`,
    /// `norm.*`), initialised trivially; load a checkpoint into the VarStore afterwards.
    pub fn new(vs: nn::Path, config: &Config) -> Result<Self> {
        config.validate()?;
        let layers = &vs / "layer";
        Ok(DinoV3 {
            embeddings: Embeddings::new(&vs / "embeddings", config),
            layer: (0..config.num_hidden_layers)
                .map(|i| Layer::new(&layers / i, config))
                .collect(),
            norm: layer_norm(&vs / "norm", config),
            inv_freq: rope_inv_freq(config, vs.device()),
            config: config.clone(),
            device: vs.device(),
        })
    }

    /// Loads a safetensors checkpoint in the Hub's, transformers 5's or Meta's key layout.
    /// A missing file is [`VisionError::WeightsMissing`]; a missing key, a shape that differs,
    /// or a weight of this model's tree that the config has no place for (e.g. a key bias with
    /// `key_bias: false`) is [`VisionError::WeightsMismatch`].
    pub fn load(path: &Path, config: &Config, device: Device) -> Result<Self> {
        let mut checkpoint = Checkpoint::open(MODEL, path, WEIGHTS_HINT)?;
        let mismatch = |detail: String, path: &Path| VisionError::WeightsMismatch {
            model: MODEL,
            path: path.to_path_buf(),
            detail,
        };
        checkpoint.tensors = to_hf_layout(std::mem::take(&mut checkpoint.tensors), config)
            .map_err(|d| mismatch(d, &checkpoint.path))?;
        let mut vs = nn::VarStore::new(device);
        let model = DinoV3::new(vs.root(), config)?;
        let unused = checkpoint.load_into(MODEL, &mut vs)?;
        // Unknown heads or Meta's 7B-only `local_cls_norm` may be ignored; a weight inside the
        // backbone's own tree means the config disagrees with the checkpoint.
        let (ours, other): (Vec<String>, Vec<String>) = unused.into_iter().partition(|k| {
            k.starts_with("layer.") || k.starts_with("embeddings.") || k.starts_with("norm.")
        });
        if !ours.is_empty() {
            return Err(mismatch(
                format!(
                    "the config has no variable for {ours:?} (check its *_bias, use_gated_mlp)"
                ),
                &checkpoint.path,
            ));
        }
        if !other.is_empty() {
            tracing::debug!(
                path = %checkpoint.path.display(),
                ?other,
                "DINOv3: checkpoint keys ignored"
            );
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

    /// Last hidden state only; see [`DinoV3::forward_with_layers`].
    pub fn forward(&self, pixels: &Tensor) -> Result<DinoOutput> {
        self.forward_with_layers(pixels, &[])
    }

    /// `pixels`: `[B, 3, H, W]` float, ImageNet-normalised ([`preprocess`]), H and W multiples
    /// of the patch size. `layers`: hidden states to return, 0 (embeddings) to
    /// `num_hidden_layers` (the last block's output, before the final norm).
    pub fn forward_with_layers(&self, pixels: &Tensor, layers: &[usize]) -> Result<DinoOutput> {
        let (h, w) = self.check_pixels(pixels)?;
        self.check_layers(layers)?;
        let p = self.config.patch_size as i64;
        let (cos, sin) = self.rope(h / p, w / p);
        let act = self.config.hidden_act;
        tch::no_grad(|| {
            let kind = self.embeddings.cls_token.kind();
            let pixels = pixels.to_device(self.device).to_kind(kind);
            let mut xs = self.embeddings.forward(&pixels);
            let mut kept: Vec<Option<Tensor>> = layers.iter().map(|_| None).collect();
            let mut keep = |index: usize, xs: &Tensor| {
                for (slot, _) in kept.iter_mut().zip(layers).filter(|(_, l)| **l == index) {
                    *slot = Some(xs.shallow_clone());
                }
            };
            keep(0, &xs);
            for (i, layer) in self.layer.iter().enumerate() {
                xs = layer.forward(&xs, &cos, &sin, act);
                keep(i + 1, &xs);
            }
            Ok(DinoOutput {
                last_hidden_state: self.norm.forward(&xs),
                hidden_states: kept.into_iter().flatten().collect(),
            })
        })
    }

    /// The dense descriptor φ: each requested layer's patch tokens (before the final norm),
    /// L2-normalised per token over channels, averaged over the layers: `[B, C, H/16, W/16]`.
    /// The average is not renormalised.
    pub fn dense_features(&self, pixels: &Tensor, layers: &[usize]) -> Result<Tensor> {
        if layers.is_empty() {
            return Err(VisionError::shape(
                MODEL,
                "dense_features layers",
                "at least one layer index",
                layers,
            ));
        }
        let out = self.forward_with_layers(pixels, layers)?;
        let size = pixels.size();
        let p = self.config.patch_size as i64;
        let (b, gh, gw) = (size[0], size[2] / p, size[3] / p);
        let prefix = self.config.num_prefix_tokens() as i64;
        let mut sum: Option<Tensor> = None;
        for hs in &out.hidden_states {
            let t = tch::no_grad(|| l2_normalise(&hs.narrow(1, prefix, gh * gw)));
            sum = Some(match sum {
                None => t,
                Some(s) => s + t,
            });
        }
        // Not reachable (`layers` is not empty), but an error is cheaper than a panic path.
        let sum =
            sum.ok_or_else(|| VisionError::shape(MODEL, "dense_features layers", "≥ 1", layers))?;
        let mean = sum / layers.len() as f64;
        Ok(mean
            .view([b, gh, gw, self.config.hidden_size as i64])
            .permute([0, 3, 1, 2])
            .contiguous())
    }

    /// `(cos, sin)`, each `[gh · gw, head_dim]`: patch centres normalised to `[-1, 1]` per axis
    /// (so the image's aspect ratio is not kept: each axis spans [-1, 1]); angle `2π · coord ·
    /// inv_freq`, the y frequencies then the x ones, the whole repeated twice to pair with
    /// [`rotate_half`].
    fn rope(&self, gh: i64, gw: i64) -> (Tensor, Tensor) {
        let opts = (Kind::Float, self.device);
        let axis = |n: i64| (Tensor::arange_start(0.5, n as f64, opts) / n as f64) * 2.0 - 1.0;
        let grid = Tensor::meshgrid_indexing(&[axis(gh), axis(gw)], "ij");
        let coords = Tensor::stack(&grid, -1).view([gh * gw, 2, 1]);
        let angles = (coords * (2.0 * std::f64::consts::PI)) * self.inv_freq.view([1, 1, -1]);
        let angles = angles.flatten(1, 2).tile([1, 2]);
        let kind = self.embeddings.cls_token.kind();
        (angles.cos().to_kind(kind), angles.sin().to_kind(kind))
    }

    fn check_pixels(&self, pixels: &Tensor) -> Result<(i64, i64)> {
        let c = &self.config;
        let expected = || {
            format!(
                "float [B ≥ 1, {}, H, W] with H, W positive multiples of {}",
                c.num_channels, c.patch_size
            )
        };
        let size = pixels.size();
        let float = matches!(
            pixels.kind(),
            Kind::Float | Kind::Double | Kind::Half | Kind::BFloat16
        );
        let p = c.patch_size as i64;
        let ok = float
            && size.len() == 4
            && size[0] >= 1
            && size[1] == c.num_channels as i64
            && size[2] > 0
            && size[3] > 0
            && size[2] % p == 0
            && size[3] % p == 0;
        if !ok {
            return Err(VisionError::shape(
                MODEL,
                "pixels",
                expected(),
                format!("{:?} {:?}", pixels.kind(), size),
            ));
        }
        Ok((size[2], size[3]))
    }

    fn check_layers(&self, layers: &[usize]) -> Result<()> {
        let n = self.config.num_hidden_layers;
        match layers.iter().find(|&&l| l > n) {
            Some(l) => Err(VisionError::shape(
                MODEL,
                "layer index",
                format!("0..={n} (0: embeddings, i: output of block i)"),
                l,
            )),
            None => Ok(()),
        }
    }
}

/// Per-token L2 normalisation over the last dim (as `F.normalize`, eps 1e-12).
fn l2_normalise(xs: &Tensor) -> Tensor {
    let norm = xs
        .norm_scalaropt_dim(2.0, [-1i64].as_slice(), true)
        .clamp_min(1e-12);
    xs / norm
}

/// `[1, 3, H, W]` float on `device`, ImageNet-normalised, at the image's own size (crop or
/// resize beforehand, e.g. with [`resize_to_patch_multiple`]).
pub fn preprocess(image: &RgbImage, device: Device) -> Tensor {
    let stat = |v: &[f64; 3]| {
        Tensor::from_slice(v)
            .to_kind(Kind::Float)
            .to_device(device)
            .view([1, 3, 1, 1])
    };
    // Contiguous: the HWC → CHW permutation would otherwise carry through.
    ((crate::image::rgb_to_tensor(image, device) - stat(&IMAGENET_MEAN)) / stat(&IMAGENET_STD))
        .contiguous()
}

/// Resizes (bilinear) so that both sides are multiples of `patch` (at least one patch), each
/// rounded to the nearest multiple; with `long_side`, first scaled so that the longer side is
/// about `long_side`. Returns a copy when nothing changes.
pub fn resize_to_patch_multiple(image: &RgbImage, patch: u32, long_side: Option<u32>) -> RgbImage {
    let (w, h) = image.dimensions();
    let patch = patch.max(1);
    let scale = long_side.map_or(1.0, |l| f64::from(l) / f64::from(w.max(h).max(1)));
    let round = |side: u32| {
        let patches = (f64::from(side) * scale / f64::from(patch))
            .round()
            .max(1.0);
        patches as u32 * patch
    };
    let (nw, nh) = (round(w), round(h));
    if (nw, nh) == (w, h) {
        image.clone()
    } else {
        image::imageops::resize(image, nw, nh, FilterType::Triangle)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn key_map_covers_meta_and_transformers5() {
        let cases = [
            ("cls_token", Some("embeddings.cls_token")),
            ("storage_tokens", Some("embeddings.register_tokens")),
            ("mask_token", Some("embeddings.mask_token")),
            (
                "patch_embed.proj.weight",
                Some("embeddings.patch_embeddings.weight"),
            ),
            (
                "patch_embed.proj.bias",
                Some("embeddings.patch_embeddings.bias"),
            ),
            ("rope_embed.periods", Some(ROPE_PERIODS)),
            ("blocks.0.norm1.weight", Some("layer.0.norm1.weight")),
            ("blocks.11.norm2.bias", Some("layer.11.norm2.bias")),
            (
                "blocks.3.attn.qkv.weight",
                Some("layer.3.attention.qkv.weight"),
            ),
            (
                "blocks.3.attn.qkv.bias_mask",
                Some("layer.3.attention.qkv.bias_mask"),
            ),
            (
                "blocks.3.attn.proj.bias",
                Some("layer.3.attention.o_proj.bias"),
            ),
            ("blocks.23.ls1.gamma", Some("layer.23.layer_scale1.lambda1")),
            ("blocks.23.ls2.gamma", Some("layer.23.layer_scale2.lambda1")),
            (
                "blocks.1.mlp.fc1.weight",
                Some("layer.1.mlp.up_proj.weight"),
            ),
            ("blocks.1.mlp.fc2.bias", Some("layer.1.mlp.down_proj.bias")),
            (
                "blocks.1.mlp.w1.weight",
                Some("layer.1.mlp.gate_proj.weight"),
            ),
            ("blocks.1.mlp.w2.weight", Some("layer.1.mlp.up_proj.weight")),
            ("blocks.1.mlp.w3.bias", Some("layer.1.mlp.down_proj.bias")),
            (
                "model.layer.7.attention.k_proj.weight",
                Some("layer.7.attention.k_proj.weight"),
            ),
            // Hub names, and what no pattern should touch.
            ("layer.0.norm1.weight", None),
            ("embeddings.cls_token", None),
            ("norm.weight", None),
            ("blocks.x.norm1.weight", None),
            ("local_cls_norm.weight", None),
        ];
        for (from, to) in cases {
            assert_eq!(hf_key(from).as_deref(), to, "{from}");
        }
    }

    #[test]
    fn meta_qkv_is_split_and_masked() {
        let c = Config {
            hidden_size: 8,
            num_attention_heads: 2,
            num_hidden_layers: 1,
            ..Config::default()
        };
        let qkv = Tensor::arange(24 * 8, (Kind::Float, Device::Cpu)).view([24, 8]);
        let bias = Tensor::ones([24], (Kind::Float, Device::Cpu));
        let mask = Tensor::cat(
            &[
                Tensor::ones([8], (Kind::Float, Device::Cpu)),
                Tensor::zeros([8], (Kind::Float, Device::Cpu)),
                Tensor::ones([8], (Kind::Float, Device::Cpu)),
            ],
            0,
        );
        let tensors: HashMap<String, Tensor> = [
            ("blocks.0.attn.qkv.weight", qkv.shallow_clone()),
            ("blocks.0.attn.qkv.bias", bias),
            ("blocks.0.attn.qkv.bias_mask", mask),
            (
                "mask_token",
                Tensor::zeros([1, 8], (Kind::Float, Device::Cpu)),
            ),
            (
                "rope_embed.periods",
                rope_inv_freq(&c, Device::Cpu).reciprocal(),
            ),
        ]
        .into_iter()
        .map(|(k, v)| (k.to_string(), v))
        .collect();
        let out = to_hf_layout(tensors, &c).expect("converts");
        let mut keys: Vec<&str> = out.keys().map(String::as_str).collect();
        keys.sort();
        assert_eq!(
            keys,
            [
                "embeddings.mask_token",
                "layer.0.attention.k_proj.weight",
                "layer.0.attention.q_proj.bias",
                "layer.0.attention.q_proj.weight",
                "layer.0.attention.v_proj.bias",
                "layer.0.attention.v_proj.weight",
            ]
        );
        assert_eq!(out["embeddings.mask_token"].size(), [1, 1, 8]);
        assert!(out["layer.0.attention.k_proj.weight"].equal(&qkv.narrow(0, 8, 8)));
    }

    #[test]
    fn wrong_rope_periods_are_refused() {
        let c = Config::vits16();
        let other = Config {
            rope_theta: 10_000.0,
            ..Config::vits16()
        };
        let tensors = HashMap::from([(
            "rope_embed.periods".to_string(),
            rope_inv_freq(&other, Device::Cpu).reciprocal(),
        )]);
        assert!(to_hf_layout(tensors, &c).is_err());
    }

    #[test]
    fn official_configs() {
        for (c, dim, depth, heads, mlp, gated) in [
            (Config::vits16(), 384, 12, 6, 1536, false),
            (Config::vitsplus16(), 384, 12, 6, 1536, true),
            (Config::vitb16(), 768, 12, 12, 3072, false),
            (Config::vitl16(), 1024, 24, 16, 4096, false),
        ] {
            assert_eq!(
                (
                    c.hidden_size,
                    c.num_hidden_layers,
                    c.num_attention_heads,
                    c.intermediate_size
                ),
                (dim, depth, heads, mlp)
            );
            assert_eq!(c.use_gated_mlp, gated);
            assert_eq!(
                (c.patch_size, c.num_register_tokens, c.head_dim()),
                (16, 4, 64)
            );
            assert_eq!(
                (c.rope_theta, c.layer_norm_eps, c.key_bias),
                (100.0, 1e-5, false)
            );
            c.validate().expect("valid");
        }
        let json = r#"{"model_type": "dinov3_vit", "hidden_act": "silu", "use_gated_mlp": true,
            "num_register_tokens": 4, "pos_embed_rescale": null, "out_indices": [12]}"#;
        let parsed: Config = serde_json::from_str(json).expect("parses");
        assert_eq!(
            parsed,
            Config {
                pos_embed_rescale: None,
                ..Config::vitsplus16()
            }
        );
    }

    #[test]
    fn resize_rounds_to_patches() {
        let image = RgbImage::new(741, 500);
        assert_eq!(
            resize_to_patch_multiple(&image, 16, None).dimensions(),
            (736, 496)
        );
        assert_eq!(
            resize_to_patch_multiple(&image, 16, Some(256)).dimensions(),
            (256, 176)
        );
        assert_eq!(
            resize_to_patch_multiple(&RgbImage::new(3, 3), 16, None).dimensions(),
            (16, 16)
        );
    }
}
