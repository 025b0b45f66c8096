//! SimSam: gaze2act's own promptable segmenter, trained on the simulator
//! (`gaze2act train segmenter`). SAM's design at a size a CPU runs: a small convolutional image
//! encoder with a transformer for context, and SAM's own prompt encoder and mask decoder
//! ([`crate::sam`]) with multi-mask output and a predicted IoU.
//!
//! - `image_encoder`: a stride-2 stem, inverted-residual stages at strides 4, 8 and 16, a few
//!   transformer blocks at stride 16 (a depthwise-convolution position encoding before each),
//!   and a neck that adds the upsampled stride-16 context to the stride-8 features:
//!   `[B, 3, S, S]` → `[B, hidden_size, S/8, S/8]`.
//! - `shared_image_embedding`, `prompt_encoder`, `mask_decoder`: SAM's modules and key names;
//!   the masks come out at stride 2.
//!
//! With `tiny_vit` in the config the image encoder is MobileSAM's instead ([`crate::tiny_vit`],
//! stride 16), and the folder holds MobileSAM's released weights ([`Config::mobile_sam`],
//! converted by scripts/convert_weights.py): the same model otherwise, masks at stride 4.
//!
//! The input is `image_size`² (the image resized so its longer side fits, padded bottom-right,
//! as SAM does), so the positional embedding's grid never changes between training and use.
//! The one exception is [`SimSam::decode_windows`]: an input of another size, each prompt
//! decoded in a window of it placed in the trained frame (the automatic mode zooms in; the
//! tracker's mask prompt embeds a smaller window whole).

use std::path::Path;

use image::RgbImage;
use serde::{Deserialize, Serialize};
use tch::nn::{self, Module};
use tch::{Device, Kind, Tensor};

use crate::error::{Result, VisionError};
use crate::sam::{
    self, Activation, MaskDecoder, MaskDecoderConfig, MaskPrediction, PositionalEmbedding,
    Preprocessed, PromptEncoder, PromptEncoderConfig, PromptTensors,
};
use crate::tiny_vit::{TinyVit, TinyVitConfig};
use crate::weights::{Checkpoint, WarmStart};

const MODEL: &str = "SimSam";
const WEIGHTS_HINT: &str = "; SimSam is gaze2act's own segmenter: use the committed \
    models/sim-sam/ or train one with `gaze2act train segmenter --config \
    configs/train-segmenter.yml --out DIR`";

/// The image encoder's layout.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EncoderConfig {
    /// Channels of the stride-2 stem.
    pub stem_channels: usize,
    /// Channels of the stages at strides 4, 8 and 16.
    pub stage_channels: [usize; 3],
    /// Blocks per stage after its downsampling block.
    pub stage_depths: [usize; 3],
    /// Hidden-channel multiple of the inverted-residual blocks.
    pub expansion: usize,
    /// Transformer blocks at stride 16 and their heads.
    pub context_layers: usize,
    pub context_heads: usize,
    /// Groups of the group norms (every channel count must be a multiple of it).
    pub norm_groups: usize,
}

impl Default for EncoderConfig {
    fn default() -> Self {
        EncoderConfig {
            stem_channels: 24,
            stage_channels: [32, 64, 128],
            stage_depths: [1, 2, 2],
            expansion: 3,
            context_layers: 2,
            context_heads: 4,
            norm_groups: 8,
        }
    }
}

/// The whole model's config (`config.json` beside the weights).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Config {
    /// Side of the square input, pixels (a multiple of 16).
    pub image_size: usize,
    /// SimSam's own convolutional encoder (stride 8); unused where `tiny_vit` is set.
    pub encoder: EncoderConfig,
    /// MobileSAM's TinyViT encoder (stride 16) instead: the same folder layout then holds
    /// MobileSAM's released weights, which scripts/convert_weights.py writes.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tiny_vit: Option<TinyVitConfig>,
    /// Whether the model was trained with its clicks and box drawn into the mask prompt
    /// ([`click_maps`], SimSam's training). SAM's models take clicks as sparse points only,
    /// and a mask prompt only as a previous answer's logits. Default true.
    pub click_maps: bool,
    /// Width of the image embedding, the prompt embeddings and the decoder.
    pub hidden_size: usize,
    /// Channels of the mask-prompt downscaling.
    pub mask_input_channels: usize,
    pub decoder_layers: usize,
    pub decoder_heads: usize,
    pub decoder_mlp_dim: usize,
    pub num_multimask_outputs: usize,
    pub iou_head_hidden_dim: usize,
    /// The two-way transformer's layer norms: transformers' SAM default 1e-6, which SimSam is
    /// trained with; SAM's own code (and so MobileSAM) uses PyTorch's 1e-5.
    pub decoder_layer_norm_eps: f64,
}

impl Default for Config {
    fn default() -> Self {
        Config {
            image_size: 384,
            encoder: EncoderConfig::default(),
            tiny_vit: None,
            click_maps: true,
            hidden_size: 128,
            mask_input_channels: 16,
            decoder_layers: 2,
            decoder_heads: 4,
            decoder_mlp_dim: 512,
            num_multimask_outputs: 3,
            iou_head_hidden_dim: 128,
            decoder_layer_norm_eps: 1e-6,
        }
    }
}

impl Config {
    /// Input pixels per image-embedding token: 8 for SimSam's encoder, TinyViT's stride (16)
    /// for MobileSAM's.
    pub fn embedding_stride(&self) -> usize {
        self.tiny_vit.as_ref().map_or(8, TinyVitConfig::stride)
    }

    /// MobileSAM's layout (`build_sam_vit_t`), the config its converted weights come with.
    pub fn mobile_sam() -> Self {
        Config {
            image_size: 1024,
            tiny_vit: Some(TinyVitConfig::default()),
            click_maps: false,
            hidden_size: 256,
            mask_input_channels: 16,
            decoder_layers: 2,
            decoder_heads: 8,
            decoder_mlp_dim: 2048,
            num_multimask_outputs: 3,
            iou_head_hidden_dim: 256,
            decoder_layer_norm_eps: 1e-5,
            ..Config::default()
        }
    }

    /// Side of the image-embedding grid.
    pub fn grid(&self) -> usize {
        self.image_size / self.embedding_stride()
    }

    /// Side of the low-resolution masks (4× the grid).
    pub fn mask_side(&self) -> usize {
        4 * self.grid()
    }

    /// Input pixels per low-resolution mask pixel: 4 mask pixels per token, so 2 for SimSam's
    /// encoder and 4 for MobileSAM's.
    pub fn mask_stride(&self) -> f32 {
        self.embedding_stride() as f32 / 4.0
    }

    pub fn prompt_encoder_config(&self) -> PromptEncoderConfig {
        PromptEncoderConfig {
            hidden_size: self.hidden_size,
            image_size: self.image_size,
            patch_size: self.embedding_stride(),
            mask_input_channels: self.mask_input_channels,
            num_point_embeddings: 4,
            hidden_act: Activation::Gelu,
            layer_norm_eps: 1e-6,
        }
    }

    pub fn mask_decoder_config(&self) -> MaskDecoderConfig {
        MaskDecoderConfig {
            hidden_size: self.hidden_size,
            hidden_act: Activation::Relu,
            mlp_dim: self.decoder_mlp_dim,
            num_hidden_layers: self.decoder_layers,
            num_attention_heads: self.decoder_heads,
            attention_downsample_rate: 2,
            num_multimask_outputs: self.num_multimask_outputs,
            iou_head_depth: 3,
            iou_head_hidden_dim: self.iou_head_hidden_dim,
            layer_norm_eps: self.decoder_layer_norm_eps,
        }
    }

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
        let bad = |detail: String| {
            Err(VisionError::Config {
                model: MODEL,
                detail,
            })
        };
        let e = &self.encoder;
        if self.image_size == 0 || !self.image_size.is_multiple_of(16) {
            return bad(format!(
                "image_size {} must be a positive multiple of 16",
                self.image_size
            ));
        }
        let g = e.norm_groups.max(1);
        let mut channels = vec![e.stem_channels];
        channels.extend(e.stage_channels);
        channels.extend(e.stage_channels.map(|c| c * e.expansion.max(1)));
        channels.push(self.hidden_size);
        if let Some(c) = channels.iter().find(|&&c| c == 0 || !c.is_multiple_of(g)) {
            return bad(format!(
                "every channel count must be a positive multiple of norm_groups {g}; {c} is not"
            ));
        }
        let context = e.stage_channels[2];
        if e.context_heads == 0 || !context.is_multiple_of(e.context_heads) {
            return bad(format!(
                "stage_channels[2] {context} must be a multiple of context_heads {}",
                e.context_heads
            ));
        }
        if let Some(t) = &self.tiny_vit {
            t.validate()?;
            if t.out_channels != self.hidden_size {
                return bad(format!(
                    "tiny_vit.out_channels {} must equal hidden_size {}",
                    t.out_channels, self.hidden_size
                ));
            }
            if !self.image_size.is_multiple_of(t.stride()) {
                return bad(format!(
                    "image_size {} must be a multiple of TinyViT's stride {}",
                    self.image_size,
                    t.stride()
                ));
            }
        }
        self.prompt_encoder_config().validate()?;
        self.mask_decoder_config().validate()
    }
}

fn group_norm(vs: nn::Path, groups: usize, channels: usize) -> nn::GroupNorm {
    nn::group_norm(vs, groups as i64, channels as i64, Default::default())
}

fn conv(vs: nn::Path, c_in: usize, c_out: usize, k: i64, stride: i64, groups: usize) -> nn::Conv2D {
    nn::conv2d(
        vs,
        c_in as i64,
        c_out as i64,
        k,
        nn::ConvConfig {
            stride,
            padding: k / 2,
            groups: groups as i64,
            bias: false,
            ..Default::default()
        },
    )
}

/// A convolution, a group norm and (optionally) GELU.
struct ConvNorm {
    conv: nn::Conv2D,
    norm: nn::GroupNorm,
    act: bool,
}

impl ConvNorm {
    #[allow(clippy::too_many_arguments)]
    fn new(
        vs: nn::Path,
        c_in: usize,
        c_out: usize,
        k: i64,
        stride: i64,
        depthwise: bool,
        act: bool,
        groups: usize,
    ) -> Self {
        let conv_groups = if depthwise { c_in } else { 1 };
        ConvNorm {
            conv: conv(&vs / "conv", c_in, c_out, k, stride, conv_groups),
            norm: group_norm(&vs / "norm", groups, c_out),
            act,
        }
    }

    fn forward(&self, xs: &Tensor) -> Tensor {
        let ys = self.norm.forward(&self.conv.forward(xs));
        if self.act { ys.gelu("none") } else { ys }
    }
}

/// MobileNetV2's inverted residual: 1×1 expand, 3×3 depthwise (strided to downsample),
/// 1×1 project; a skip when the shape stays.
struct InvertedResidual {
    expand: ConvNorm,
    depthwise: ConvNorm,
    project: ConvNorm,
    skip: bool,
}

impl InvertedResidual {
    fn new(vs: nn::Path, c_in: usize, c_out: usize, stride: i64, e: &EncoderConfig) -> Self {
        let hidden = c_in * e.expansion.max(1);
        let g = e.norm_groups;
        InvertedResidual {
            expand: ConvNorm::new(&vs / "expand", c_in, hidden, 1, 1, false, true, g),
            depthwise: ConvNorm::new(&vs / "depthwise", hidden, hidden, 3, stride, true, true, g),
            project: ConvNorm::new(&vs / "project", hidden, c_out, 1, 1, false, false, g),
            skip: stride == 1 && c_in == c_out,
        }
    }

    fn forward(&self, xs: &Tensor) -> Tensor {
        let ys = self
            .project
            .forward(&self.depthwise.forward(&self.expand.forward(xs)));
        if self.skip { ys + xs } else { ys }
    }
}

struct Stage {
    blocks: Vec<InvertedResidual>,
}

/// A pre-norm transformer block over the stride-16 grid, with a depthwise 3×3 convolution as
/// its position encoding (so any grid works).
struct ContextBlock {
    position: nn::Conv2D,
    norm1: nn::LayerNorm,
    qkv: nn::Linear,
    proj: nn::Linear,
    norm2: nn::LayerNorm,
    fc1: nn::Linear,
    fc2: nn::Linear,
    heads: i64,
}

impl ContextBlock {
    fn new(vs: nn::Path, c: usize, heads: usize) -> Self {
        let ci = c as i64;
        let position = nn::conv2d(
            &vs / "position",
            ci,
            ci,
            3,
            nn::ConvConfig {
                padding: 1,
                groups: ci,
                ..Default::default()
            },
        );
        ContextBlock {
            position,
            norm1: nn::layer_norm(&vs / "norm1", vec![ci], Default::default()),
            qkv: nn::linear(&vs / "qkv", ci, 3 * ci, Default::default()),
            proj: nn::linear(&vs / "proj", ci, ci, Default::default()),
            norm2: nn::layer_norm(&vs / "norm2", vec![ci], Default::default()),
            fc1: nn::linear(&vs / "fc1", ci, 4 * ci, Default::default()),
            fc2: nn::linear(&vs / "fc2", 4 * ci, ci, Default::default()),
            heads: heads as i64,
        }
    }

    /// `[B, C, h, w]` → same.
    fn forward(&self, xs: &Tensor) -> Tensor {
        let (b, c, h, w) = xs.size4().expect("4-d, checked by the encoder");
        let xs = xs + self.position.forward(xs);
        let tokens = xs.flatten(2, 3).transpose(1, 2); // [B, N, C]
        let n = h * w;
        let d = c / self.heads;
        let qkv = self
            .qkv
            .forward(&self.norm1.forward(&tokens))
            .view([b, n, 3, self.heads, d])
            .permute([2, 0, 3, 1, 4]);
        let (q, k, v) = (qkv.get(0), qkv.get(1), qkv.get(2));
        let attn = Tensor::scaled_dot_product_attention(
            &q,
            &k,
            &v,
            None::<Tensor>,
            0.0,
            false,
            None,
            false,
        );
        let attn = attn.transpose(1, 2).reshape([b, n, c]);
        let tokens = &tokens + self.proj.forward(&attn);
        let mlp = self
            .fc2
            .forward(&self.fc1.forward(&self.norm2.forward(&tokens)).gelu("none"));
        let tokens = tokens + mlp;
        tokens.transpose(1, 2).reshape([b, c, h, w])
    }
}

/// Adds the upsampled stride-16 context to the stride-8 features.
struct Neck {
    lateral: nn::Conv2D,
    top: nn::Conv2D,
    fuse: ConvNorm,
}

/// The image encoder (`image_encoder`).
pub struct ImageEncoder {
    stem: ConvNorm,
    stages: Vec<Stage>,
    context: Vec<ContextBlock>,
    neck: Neck,
    image_size: i64,
}

impl ImageEncoder {
    pub fn new(vs: nn::Path, config: &Config) -> Self {
        let e = &config.encoder;
        let g = e.norm_groups;
        let stem = ConvNorm::new(&vs / "stem", 3, e.stem_channels, 3, 2, false, true, g);
        let mut c_in = e.stem_channels;
        let stages_vs = &vs / "stages";
        let mut stages = Vec::new();
        for (i, (&c, &depth)) in e.stage_channels.iter().zip(&e.stage_depths).enumerate() {
            let blocks_vs = &stages_vs / i / "blocks";
            let mut blocks = vec![InvertedResidual::new(&blocks_vs / 0, c_in, c, 2, e)];
            for j in 1..=depth {
                blocks.push(InvertedResidual::new(&blocks_vs / j, c, c, 1, e));
            }
            stages.push(Stage { blocks });
            c_in = c;
        }
        let context = (0..e.context_layers)
            .map(|i| ContextBlock::new(&vs / "context" / i, c_in, e.context_heads))
            .collect();
        let d = config.hidden_size;
        let neck_vs = &vs / "neck";
        let neck = Neck {
            lateral: conv(&neck_vs / "lateral", e.stage_channels[1], d, 1, 1, 1),
            top: conv(&neck_vs / "top", e.stage_channels[2], d, 1, 1, 1),
            fuse: ConvNorm::new(&neck_vs / "fuse", d, d, 3, 1, false, false, g),
        };
        ImageEncoder {
            stem,
            stages,
            context,
            neck,
            image_size: config.image_size as i64,
        }
    }

    /// `[B, 3, H, W]` normalised pixels → `[B, hidden_size, H/8, W/8]`. Records gradients.
    pub fn forward(&self, pixels: &Tensor) -> Result<Tensor> {
        let s = pixels.size();
        // Trained at `image_size`², but fully convolutional (the context blocks' position
        // encoding is a convolution too), so any sides that are multiples of 16 work: a larger
        // input is a zoom for windowed decoding, an unpadded one skips the padding.
        let fits = |side: i64| side > 0 && side % INPUT_MULTIPLE as i64 == 0;
        if s.len() != 4 || s[0] == 0 || s[1] != 3 || !fits(s[2]) || !fits(s[3]) {
            return Err(VisionError::shape(
                MODEL,
                "pixels",
                format!(
                    "[B, 3, H, W], H and W multiples of {INPUT_MULTIPLE} (trained at {0}×{0})",
                    self.image_size
                ),
                s,
            ));
        }
        let mut xs = self.stem.forward(pixels);
        let mut stride8 = None;
        for (i, stage) in self.stages.iter().enumerate() {
            for block in &stage.blocks {
                xs = block.forward(&xs);
            }
            if i == 1 {
                stride8 = Some(xs.shallow_clone());
            }
        }
        for block in &self.context {
            xs = block.forward(&xs);
        }
        let stride8 = stride8.expect("three stages");
        let (_, _, h8, w8) = stride8.size4().expect("4-d");
        let top = self
            .neck
            .top
            .forward(&xs)
            .upsample_bilinear2d([h8, w8], false, None, None);
        Ok(self
            .neck
            .fuse
            .forward(&(self.neck.lateral.forward(&stride8) + top)))
    }
}

/// `image_encoder`: SimSam's own, or MobileSAM's TinyViT ([`Config::tiny_vit`]).
enum Encoder {
    SimSam(Box<ImageEncoder>),
    TinyVit(Box<TinyVit>),
}

impl Encoder {
    fn forward(&self, pixels: &Tensor) -> Result<Tensor> {
        match self {
            Encoder::SimSam(e) => e.forward(pixels),
            Encoder::TinyVit(e) => e.forward(pixels),
        }
    }
}

/// The model. Build with [`SimSam::new`] for training, or [`SimSam::load`] to use.
pub struct SimSam {
    shared_image_embedding: PositionalEmbedding,
    image_encoder: Encoder,
    prompt_encoder: PromptEncoder,
    mask_decoder: MaskDecoder,
    config: Config,
}

/// The image encoder's input sides must be multiples of this (its deepest stride).
pub const INPUT_MULTIPLE: usize = 16;

/// The file names of a trained model's folder.
pub const CONFIG_FILE: &str = "config.json";
pub const WEIGHTS_FILE: &str = "model.safetensors";

impl SimSam {
    /// The variables under `vs`, freshly initialised (for training).
    pub fn new(vs: nn::Path, config: &Config) -> Result<Self> {
        config.validate()?;
        Ok(SimSam {
            shared_image_embedding: PositionalEmbedding::new(
                &vs / "shared_image_embedding",
                config.hidden_size / 2,
                1.0,
            ),
            image_encoder: match &config.tiny_vit {
                None => Encoder::SimSam(Box::new(ImageEncoder::new(&vs / "image_encoder", config))),
                Some(t) => Encoder::TinyVit(Box::new(TinyVit::new(&vs / "image_encoder", t)?)),
            },
            prompt_encoder: PromptEncoder::new(
                &vs / "prompt_encoder",
                &config.prompt_encoder_config(),
            )?,
            mask_decoder: MaskDecoder::new(&vs / "mask_decoder", &config.mask_decoder_config())?,
            config: config.clone(),
        })
    }

    /// A trained model's folder (`config.json` + `model.safetensors`), strictly: every variable
    /// must be in the file with its shape, and the file must hold nothing else.
    pub fn load(dir: &Path, device: Device) -> Result<Self> {
        let config = read_config(dir)?;
        let mut vs = nn::VarStore::new(device);
        let model = SimSam::new(vs.root(), &config)?;
        load_weights(dir, &mut vs)?;
        vs.freeze();
        Ok(model)
    }

    pub fn config(&self) -> &Config {
        &self.config
    }

    /// `[B, 3, H, W]` (see [`preprocess`]: H = W = `image_size`; for
    /// [`SimSam::decode_windows`], any multiples of [`INPUT_MULTIPLE`], e.g.
    /// [`Preprocessed::unpadded_pixels`]) → `[B, C, H/8, W/8]`. Records gradients.
    pub fn embed(&self, pixels: &Tensor) -> Result<Tensor> {
        self.image_encoder.forward(pixels)
    }

    /// Masks for prompts on embedded images; prompt coordinates in the `S × S` input frame,
    /// masks `[4·S/8]²` logits (stride 2). Records gradients.
    pub fn decode(
        &self,
        embeddings: &Tensor,
        prompts: &PromptTensors,
        multimask_output: bool,
    ) -> Result<MaskPrediction> {
        let (_, _, h, w) = embeddings.size4().map_err(|_| {
            VisionError::shape(MODEL, "image embeddings", "[B, C, h, w]", embeddings.size())
        })?;
        let pe = self.shared_image_embedding.image_wide(h, w);
        self.decode_with(embeddings, &pe, prompts, multimask_output)
    }

    /// [`SimSam::decode`] with each prompt row attending only to its own window of one image's
    /// embedding `[1, C, H, W]` ([`SimSam::embed`] at any input size): the decoder's cost falls
    /// with the window's area, and a small object is answered from the tokens around it.
    ///
    /// The decoder sees each window as a crop centred in the `image_size` frame it was trained
    /// on (positions are translated, never rescaled), so a larger input is a zoom: objects
    /// cover more tokens. Prompt points and boxes are in the whole input frame; mask prompts
    /// (`prompts.masks`, e.g. [`click_maps_in`]) cover the window, `[N, 1, 4h, 4w]`. Masks come
    /// back `[N, 1, k, 4h, 4w]`, covering the window. All windows have one size, at most the
    /// trained grid ([`Config::grid`]). `embedding` may also be `[N, C, H, W]`, one per prompt
    /// row (training decodes a batch of images in windows so).
    pub fn decode_windows(
        &self,
        embedding: &Tensor,
        windows: &[TokenWindow],
        prompts: &PromptTensors,
        multimask_output: bool,
    ) -> Result<MaskPrediction> {
        let (b, _, h, w) = embedding.size4().map_err(|_| {
            VisionError::shape(MODEL, "image embedding", "[1, C, H, W]", embedding.size())
        })?;
        let Some(first) = windows.first() else {
            return Err(VisionError::shape(MODEL, "windows", "at least one", 0));
        };
        let grid = self.config.grid() as i64;
        let fits = |t: &TokenWindow| {
            t.h == first.h
                && t.w == first.w
                && t.h > 0
                && t.w > 0
                && t.h <= grid
                && t.w <= grid
                && t.y0 >= 0
                && t.x0 >= 0
                && t.y0 + t.h <= h
                && t.x0 + t.w <= w
        };
        let n = windows.len() as i64;
        if (b != 1 && b != n) || !windows.iter().all(fits) {
            return Err(VisionError::shape(
                MODEL,
                "token windows",
                format!(
                    "windows of one size, at most {grid}², inside one {h}×{w} embedding or \
                     one per window"
                ),
                format!("{b} embeddings, windows {windows:?}"),
            ));
        }
        let cut = |t: &Tensor, y0: i64, x0: i64| t.narrow(2, y0, first.h).narrow(3, x0, first.w);
        // Where each window sits in the trained frame: centred.
        let (vy0, vx0) = ((grid - first.h) / 2, (grid - first.w) / 2);
        let pe = cut(
            &self.shared_image_embedding.image_wide(grid, grid),
            vy0,
            vx0,
        );
        let rows: Vec<Tensor> = windows
            .iter()
            .enumerate()
            .map(|(i, t)| {
                let source = if b == 1 {
                    embedding.shallow_clone()
                } else {
                    embedding.narrow(0, i as i64, 1)
                };
                cut(&source, t.y0, t.x0)
            })
            .collect();
        // Prompt coordinates move with their window, input pixels.
        let stride = self.config.embedding_stride() as f32;
        let shifts: Vec<[f32; 2]> = windows
            .iter()
            .map(|t| [(t.x0 - vx0) as f32 * stride, (t.y0 - vy0) as f32 * stride])
            .collect();
        let device = embedding.device();
        let shift_xy = Tensor::from_slice(&shifts.concat())
            .view([n, 1, 1, 2])
            .to_device(device);
        let moved = PromptTensors {
            points: prompts.points.as_ref().map(|p| p - &shift_xy),
            labels: prompts.labels.as_ref().map(Tensor::shallow_clone),
            boxes: prompts
                .boxes
                .as_ref()
                .map(|bx| bx - shift_xy.view([n, 1, 2]).repeat([1, 1, 2])),
            masks: prompts.masks.as_ref().map(Tensor::shallow_clone),
        };
        self.decode_with(&Tensor::cat(&rows, 0), &pe, &moved, multimask_output)
    }

    fn decode_with(
        &self,
        embeddings: &Tensor,
        pe: &Tensor,
        prompts: &PromptTensors,
        multimask_output: bool,
    ) -> Result<MaskPrediction> {
        let (_, _, h, w) = embeddings.size4().map_err(|_| {
            VisionError::shape(MODEL, "image embeddings", "[B, C, h, w]", embeddings.size())
        })?;
        let prompt = self
            .prompt_encoder
            .forward(&self.shared_image_embedding, prompts, (h, w))?;
        self.mask_decoder.forward(
            embeddings,
            pe,
            prompt.sparse.as_ref(),
            &prompt.dense,
            multimask_output,
        )
    }
}

/// A rectangle of the image-embedding grid, in tokens ([`SimSam::decode_windows`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TokenWindow {
    pub y0: i64,
    pub x0: i64,
    pub h: i64,
    pub w: i64,
}

impl TokenWindow {
    /// The window of `side × side` tokens (at most the grid) centred on the input-frame point
    /// `(x, y)`, moved inside the first `valid` `(rows, cols)` of the grid (the unpadded image);
    /// `stride` input pixels per token ([`Config::embedding_stride`]).
    pub fn around(x: f32, y: f32, side: i64, valid: (i64, i64), stride: usize) -> Self {
        let stride = stride as f32;
        let place = |c: f32, len: i64| {
            let side = side.min(len).max(1);
            let start = (c / stride - side as f32 / 2.0).round() as i64;
            (start.clamp(0, len - side), side)
        };
        let (y0, h) = place(y, valid.0.max(1));
        let (x0, w) = place(x, valid.1.max(1));
        Self { y0, x0, h, w }
    }
}

/// The config of the trained model in `dir`.
pub fn read_config(dir: &Path) -> Result<Config> {
    let config_path = dir.join(CONFIG_FILE);
    if !config_path.is_file() {
        return Err(VisionError::Config {
            model: MODEL,
            detail: format!(
                "no trained model in {} ({CONFIG_FILE} is missing){WEIGHTS_HINT}",
                dir.display()
            ),
        });
    }
    Config::from_json_file(&config_path)
}

/// Copies the trained weights in `dir` into `vs`, which holds a [`SimSam`] built with the same
/// config (to use it, or to train on from it): every variable must be in the file with its
/// shape, and the file must hold nothing else.
pub fn load_weights(dir: &Path, vs: &mut nn::VarStore) -> Result<()> {
    let checkpoint = open_weights(dir)?;
    let unused = checkpoint.load_into(MODEL, vs)?;
    if !unused.is_empty() {
        return Err(VisionError::WeightsMismatch {
            model: MODEL,
            path: checkpoint.path.clone(),
            detail: format!("keys the config has no variable for: {unused:?}"),
        });
    }
    Ok(())
}

/// Copies the weights in `dir` that `vs` has a variable of the same shape for, and leaves the
/// rest fresh: training a changed layout on from a trained model (e.g. fewer decoder layers: the
/// layers kept start trained). A shape that differs is still an error (`hidden_size` changed:
/// nothing of the decoder would fit).
pub fn warm_start(dir: &Path, vs: &mut nn::VarStore) -> Result<WarmStart> {
    open_weights(dir)?.warm_start_into(MODEL, vs)
}

/// The weights file of the model folder `dir`, relative to the working directory, not to the
/// pretrained-weights folder that `Checkpoint::open` resolves bare names against.
fn open_weights(dir: &Path) -> Result<Checkpoint> {
    let file = std::path::absolute(dir.join(WEIGHTS_FILE)).unwrap_or(dir.join(WEIGHTS_FILE));
    Checkpoint::open(MODEL, &file, WEIGHTS_HINT)
}

/// An image as the model takes it: longer side `image_size`, normalised, padded (SAM's
/// preprocessing at this model's size).
pub fn preprocess(image: &RgbImage, config: &Config, device: Device) -> Preprocessed {
    sam::preprocess(image, config.image_size, device)
}

/// Saves `vs` and `config` as a model folder [`SimSam::load`] reads.
pub fn save(dir: &Path, vs: &nn::VarStore, config: &Config) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|source| VisionError::Io {
        path: dir.to_path_buf(),
        source,
    })?;
    let io = |path: &Path| {
        let path = path.to_path_buf();
        move |source| VisionError::Io { path, source }
    };
    let json = serde_json::to_string_pretty(config).map_err(|e| VisionError::Config {
        model: MODEL,
        detail: e.to_string(),
    })?;
    let config_path = dir.join(CONFIG_FILE);
    std::fs::write(&config_path, json).map_err(io(&config_path))?;
    let weights = dir.join(WEIGHTS_FILE);
    let vars = vs.variables();
    let mut named: Vec<(String, Tensor)> = vars
        .into_iter()
        .map(|(k, v)| (k, v.detach().to_kind(Kind::Float).to_device(Device::Cpu)))
        .collect();
    named.sort_by(|a, b| a.0.cmp(&b.0));
    Tensor::write_safetensors(&named, &weights).map_err(|e| VisionError::Config {
        model: MODEL,
        detail: format!("writing {}: {e}", weights.display()),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tiny() -> Config {
        Config {
            image_size: 64,
            encoder: EncoderConfig {
                stem_channels: 8,
                stage_channels: [8, 16, 16],
                stage_depths: [0, 1, 1],
                expansion: 2,
                context_layers: 1,
                context_heads: 2,
                norm_groups: 4,
            },
            hidden_size: 16,
            mask_input_channels: 8,
            decoder_layers: 1,
            decoder_heads: 2,
            decoder_mlp_dim: 32,
            num_multimask_outputs: 3,
            iou_head_hidden_dim: 16,
            ..Config::default()
        }
    }

    #[test]
    fn shapes_flow_and_a_saved_model_loads_back_identical() {
        tch::manual_seed(0);
        let config = tiny();
        let vs = nn::VarStore::new(Device::Cpu);
        let model = SimSam::new(vs.root(), &config).expect("builds");
        let pixels = Tensor::randn([2, 3, 64, 64], (Kind::Float, Device::Cpu));
        let emb = model.embed(&pixels).expect("embeds");
        assert_eq!(emb.size(), [2, 16, 8, 8]);
        let prompts = PromptTensors {
            points: Some(
                Tensor::from_slice(&[10f32, 20., 30., 40.])
                    .view([1, 1, 2, 2])
                    .repeat([2, 1, 1, 1]),
            ),
            labels: Some(
                Tensor::from_slice(&[1i64, 0])
                    .view([1, 1, 2])
                    .repeat([2, 1, 1]),
            ),
            boxes: None,
            masks: None,
        };
        let out = model.decode(&emb, &prompts, true).expect("decodes");
        assert_eq!(out.masks.size(), [2, 1, 3, 32, 32]);
        assert_eq!(out.iou_scores.size(), [2, 1, 3]);
        let dir = tempfile::tempdir().expect("temp dir");
        save(dir.path(), &vs, &config).expect("saves");
        let loaded = SimSam::load(dir.path(), Device::Cpu).expect("loads");
        let again = loaded
            .decode(&loaded.embed(&pixels).expect("embeds"), &prompts, true)
            .expect("decodes");
        assert!(again.masks.allclose(&out.masks, 1e-5, 1e-5, false));
        // A side that is not a multiple of 16 is an error naming the rule, not a panic; a
        // larger input is a zoom, an oblong one (an unpadded 4:3 frame) embeds as it is.
        let wrong = Tensor::zeros([1, 3, 40, 64], (Kind::Float, Device::Cpu));
        let e = model.embed(&wrong).expect_err("40 rows").to_string();
        assert!(e.contains("multiples of 16"), "{e}");
        let zoomed = Tensor::zeros([1, 3, 96, 96], (Kind::Float, Device::Cpu));
        assert_eq!(
            model.embed(&zoomed).expect("embeds").size(),
            [1, 16, 12, 12]
        );
        let oblong = Tensor::zeros([1, 3, 48, 64], (Kind::Float, Device::Cpu));
        assert_eq!(model.embed(&oblong).expect("embeds").size(), [1, 16, 6, 8]);
    }

    #[test]
    fn a_warm_start_keeps_the_layers_that_match_and_refuses_another_width() {
        tch::manual_seed(0);
        let two = Config {
            decoder_layers: 2,
            ..tiny()
        };
        let vs = nn::VarStore::new(Device::Cpu);
        SimSam::new(vs.root(), &two).expect("builds");
        let dir = tempfile::tempdir().expect("temp dir");
        save(dir.path(), &vs, &two).expect("saves");

        // One decoder layer: everything it has comes from the file, the second layer is dropped.
        let mut one = nn::VarStore::new(Device::Cpu);
        SimSam::new(one.root(), &tiny()).expect("builds");
        let started = warm_start(dir.path(), &mut one).expect("warm start");
        assert!(started.fresh.is_empty(), "{:?}", started.fresh);
        assert!(!started.unused.is_empty());
        assert!(
            started
                .unused
                .iter()
                .all(|k| k.starts_with("mask_decoder.transformer.layers.1.")),
            "{:?}",
            started.unused
        );
        let (ours, theirs) = (one.variables(), vs.variables());
        for (name, value) in &ours {
            assert!(
                value.equal(&theirs[name]),
                "{name} differs after the warm start"
            );
        }
        // Three layers: the third starts fresh and is listed.
        let mut three = nn::VarStore::new(Device::Cpu);
        let config = Config {
            decoder_layers: 3,
            ..tiny()
        };
        SimSam::new(three.root(), &config).expect("builds");
        let started = warm_start(dir.path(), &mut three).expect("warm start");
        assert!(!started.fresh.is_empty() && started.unused.is_empty());
        assert!(
            started
                .fresh
                .iter()
                .all(|k| k.starts_with("mask_decoder.transformer.layers.2."))
        );
        // Another width fits nothing of the decoder: an error naming the shapes.
        let mut wide = nn::VarStore::new(Device::Cpu);
        let config = Config {
            hidden_size: 32,
            iou_head_hidden_dim: 32,
            ..tiny()
        };
        SimSam::new(wide.root(), &config).expect("builds");
        let e = warm_start(dir.path(), &mut wide)
            .expect_err("another width")
            .to_string();
        assert!(e.contains("shapes differ"), "{e}");
    }

    /// One positive click at `(x, y)` (input pixels) for `decode`/`decode_windows`.
    fn click(x: f32, y: f32) -> PromptTensors {
        PromptTensors {
            points: Some(Tensor::from_slice(&[x, y]).view([1, 1, 1, 2])),
            labels: Some(Tensor::from_slice(&[1i64]).view([1, 1, 1])),
            boxes: None,
            masks: None,
        }
    }

    #[test]
    fn a_window_of_the_whole_trained_grid_decodes_as_the_whole_image() {
        tch::manual_seed(1);
        let config = tiny();
        let vs = nn::VarStore::new(Device::Cpu);
        let model = SimSam::new(vs.root(), &config).expect("builds");
        let emb = model
            .embed(&Tensor::randn([1, 3, 64, 64], (Kind::Float, Device::Cpu)))
            .expect("embeds");
        let prompt = [ClickPrompt {
            points: &[(21.0, 37.0, 1)],
            bbox: Some([10.0, 20.0, 40.0, 50.0]),
        }];
        let whole = TokenWindow::around(32.0, 32.0, 8, (8, 8), 8);
        assert_eq!(
            whole,
            TokenWindow {
                y0: 0,
                x0: 0,
                h: 8,
                w: 8
            }
        );
        let mut prompts = click(21.0, 37.0);
        prompts.masks = Some(click_maps(&prompt, &config, None, Device::Cpu));
        let a = model.decode(&emb, &prompts, true).expect("decodes");
        let b = model
            .decode_windows(&emb, &[whole], &prompts, true)
            .expect("decodes");
        assert!(a.masks.allclose(&b.masks, 1e-5, 1e-5, false));
        assert!(a.iou_scores.allclose(&b.iou_scores, 1e-5, 1e-5, false));
    }

    #[test]
    fn windowed_prompts_and_masks_are_the_whole_frame_s_cut_to_the_window() {
        let config = tiny();
        let prompt = [ClickPrompt {
            points: &[(21.0, 37.0, 1), (50.0, 10.0, 0)],
            bbox: Some([10.0, 20.0, 40.0, 50.0]),
        }];
        let whole = click_maps(&prompt, &config, None, Device::Cpu);
        let window = TokenWindow {
            y0: 2,
            x0: 3,
            h: 4,
            w: 5,
        };
        let cut = click_maps_in(&prompt, &config, None, &window, Device::Cpu);
        assert_eq!(cut.size(), [1, 1, 16, 20]);
        assert!(cut.equal(&whole.narrow(2, 8, 16).narrow(3, 12, 20)));

        // A window in a larger (zoomed) embedding decodes as a crop of the trained frame: a
        // click on the same features at the same place in the window gives the same masks.
        tch::manual_seed(2);
        let vs = nn::VarStore::new(Device::Cpu);
        let model = SimSam::new(vs.root(), &config).expect("builds");
        let big = Tensor::randn([1, 16, 12, 12], (Kind::Float, Device::Cpu));
        let win = TokenWindow {
            y0: 0,
            x0: 0,
            h: 4,
            w: 4,
        };
        let moved = TokenWindow {
            y0: 5,
            x0: 7,
            h: 4,
            w: 4,
        };
        let shifted = big.roll([5, 7], [2, 3]);
        let at = |t: &Tensor, w: TokenWindow, x: f32, y: f32| {
            let mut p = click(x, y);
            let c = [ClickPrompt {
                points: &[(x, y, 1)],
                bbox: None,
            }];
            p.masks = Some(click_maps_in(&c, &config, None, &w, Device::Cpu));
            model.decode_windows(t, &[w], &p, true).expect("decodes")
        };
        let a = at(&big, win, 12.0, 20.0);
        let b = at(&shifted, moved, 12.0 + 56.0, 20.0 + 40.0);
        assert!(a.masks.allclose(&b.masks, 1e-4, 1e-4, false));
        // One embedding per row (a training batch of images) decodes each row as that
        // image alone would; a count that is neither 1 nor the rows' is an error.
        let pair = Tensor::cat(&[&big, &shifted], 0);
        let mut both = click(12.0, 20.0);
        both.points = Some(Tensor::from_slice(&[12f32, 20., 68., 60.]).view([2, 1, 1, 2]));
        both.labels = Some(Tensor::from_slice(&[1i64, 1]).view([2, 1, 1]));
        let map = |x: f32, y: f32, w: &TokenWindow| {
            let points = [(x, y, 1)];
            let c = [ClickPrompt {
                points: &points,
                bbox: None,
            }];
            click_maps_in(&c, &config, None, w, Device::Cpu)
        };
        both.masks = Some(Tensor::cat(
            &[map(12.0, 20.0, &win), map(68.0, 60.0, &moved)],
            0,
        ));
        let rows = model
            .decode_windows(&pair, &[win, moved], &both, true)
            .expect("decodes per row");
        assert!(
            rows.masks
                .get(0)
                .allclose(&a.masks.get(0), 1e-4, 1e-4, false)
        );
        assert!(
            rows.masks
                .get(1)
                .allclose(&b.masks.get(0), 1e-4, 1e-4, false)
        );
        let three = Tensor::cat(&[&big, &big, &big], 0);
        assert!(
            model
                .decode_windows(&three, &[win, moved], &both, true)
                .is_err()
        );
        // Windows that leave the embedding or exceed the trained grid are errors.
        for (y0, side) in [(10, 4), (0, 9)] {
            let bad = TokenWindow {
                y0,
                x0: 0,
                h: side,
                w: side,
            };
            let answer = model.decode_windows(&big, &[bad], &click(1.0, 1.0), true);
            assert!(answer.is_err(), "{bad:?}");
        }
    }

    #[test]
    fn a_missing_model_folder_says_how_to_get_one() {
        let dir = tempfile::tempdir().expect("temp dir");
        let err = SimSam::load(&dir.path().join("nowhere"), Device::Cpu)
            .err()
            .expect("fails");
        assert!(err.to_string().contains("train segmenter"), "{err}");
    }
}

#[cfg(test)]
mod learning {
    use super::*;
    use tch::nn::OptimizerConfig;

    /// The model can learn at all: one synthetic image (a square on a plain background), one
    /// click inside it, a few steps of Adam on BCE + dice — the mask must come out.
    #[test]
    fn it_learns_a_square_from_a_click() {
        tch::manual_seed(1);
        let config = Config {
            image_size: 64,
            encoder: EncoderConfig {
                stem_channels: 8,
                stage_channels: [16, 16, 32],
                stage_depths: [0, 1, 1],
                expansion: 2,
                context_layers: 1,
                context_heads: 2,
                norm_groups: 4,
            },
            hidden_size: 32,
            mask_input_channels: 8,
            decoder_layers: 1,
            decoder_heads: 2,
            decoder_mlp_dim: 64,
            num_multimask_outputs: 3,
            iou_head_hidden_dim: 32,
            ..Config::default()
        };
        let vs = nn::VarStore::new(Device::Cpu);
        let model = SimSam::new(vs.root(), &config).expect("builds");
        let mut opt = nn::Adam::default().build(&vs, 1e-3).expect("optimiser");
        let inside = |x: i64, y: i64| (20..44).contains(&x) && (12..40).contains(&y);
        let mut px = vec![0f32; 3 * 64 * 64];
        let mut target = vec![0f32; 32 * 32];
        for y in 0..64 {
            for x in 0..64 {
                let v = if inside(x, y) {
                    [0.9, 0.2, 0.1]
                } else {
                    [0.4, 0.4, 0.45]
                };
                for c in 0..3 {
                    px[(c * 64 * 64 + y * 64 + x) as usize] = v[c as usize];
                }
            }
        }
        for y in 0..32 {
            for x in 0..32 {
                target[(y * 32 + x) as usize] = f32::from(u8::from(inside(2 * x, 2 * y)));
            }
        }
        let pixels = Tensor::from_slice(&px).view([1, 3, 64, 64]);
        let target = Tensor::from_slice(&target).view([1, 1, 32, 32]);
        let prompts = PromptTensors {
            points: Some(Tensor::from_slice(&[30f32, 25.]).view([1, 1, 1, 2])),
            labels: Some(Tensor::from_slice(&[1i64]).view([1, 1, 1])),
            boxes: None,
            masks: None,
        };
        let mut iou = 0.0;
        for step in 0..150 {
            let out = model
                .decode(&model.embed(&pixels).expect("embeds"), &prompts, false)
                .expect("decodes");
            let logits = out.masks.view([1, 1, 32, 32]);
            let bce = logits.binary_cross_entropy_with_logits::<Tensor>(
                &target,
                None,
                None,
                tch::Reduction::Mean,
            );
            let p = logits.sigmoid();
            let dice = ((&p * &target).sum(Kind::Float) * 2.0 + 1.0)
                / (p.sum(Kind::Float) + target.sum(Kind::Float) + 1.0);
            let loss = bce + (dice.neg() + 1.0);
            opt.zero_grad();
            loss.backward();
            opt.step();
            let hard = logits.gt(0.0).to_kind(Kind::Float);
            let inter = (&hard * &target).sum(Kind::Float).double_value(&[]);
            let union = (&hard + &target)
                .clamp(0.0, 1.0)
                .sum(Kind::Float)
                .double_value(&[]);
            iou = inter / union.max(1.0);
            if step % 25 == 0 {
                println!(
                    "step {step}: loss {:.4} IoU {iou:.3}",
                    loss.double_value(&[])
                );
            }
        }
        assert!(iou > 0.8, "IoU {iou} after 150 steps");
    }
}

/// One prompt as SimSam's mask-prompt map sees it: clicks `(x, y, label)` (1 positive,
/// 0 negative) and an optional box `(x0, y0, x1, y1)`, in input-frame pixels.
#[derive(Debug, Clone, Copy)]
pub struct ClickPrompt<'a> {
    pub points: &'a [(f32, f32, i64)],
    pub bbox: Option<[f32; 4]>,
}

/// Logit written into the map for a click's disk (positive +, negative −).
pub const CLICK_LOGIT: f64 = 8.0;
/// ± logit inside / outside a box prompt.
pub const BOX_LOGIT: f64 = 2.0;
/// Radius of a click's disk, mask-map pixels (stride 2: 6 input pixels).
pub const CLICK_RADIUS: f64 = 3.0;

/// SimSam's mask prompt `[N, 1, m, m]` (m = [`Config::mask_side`]): the clicks drawn as disks
/// and the box as a weak rectangle over `prior` (a previous answer's logits, clamped) or a
/// neutral 0 — the click maps of interactive segmentation, fed through SAM's mask-prompt path,
/// so that where the user clicked is in every image token from the first layer on (a model
/// trained from scratch otherwise spends thousands of steps finding the click by its position
/// encoding).
pub fn click_maps(
    prompts: &[ClickPrompt],
    config: &Config,
    prior: Option<&Tensor>,
    device: Device,
) -> Tensor {
    let m = config.mask_side() as i64;
    let whole = TokenWindow {
        y0: 0,
        x0: 0,
        h: m / 4,
        w: m / 4,
    };
    click_maps_in(prompts, config, prior, &whole, device)
}

/// [`click_maps`] covering `window` of the embedding grid (`[N, 1, 4h, 4w]`, for
/// [`SimSam::decode_windows`]); the prompts stay in the whole input frame, `prior` covers the
/// window. For a model without [`Config::click_maps`] the map is `prior` alone (0 without).
pub fn click_maps_in(
    prompts: &[ClickPrompt],
    config: &Config,
    prior: Option<&Tensor>,
    window: &TokenWindow,
    device: Device,
) -> Tensor {
    let (mh, mw) = (4 * window.h as usize, 4 * window.w as usize);
    let scale = f64::from(config.mask_stride());
    // The window's top-left corner, mask-map pixels of the whole frame.
    let (oy, ox) = (4.0 * window.y0 as f64, 4.0 * window.x0 as f64);
    let n = prompts.len();
    let mut maps = vec![0f32; n * mh * mw];
    let prior_values: Option<Vec<f32>> = prior.map(|p| {
        Vec::<f32>::try_from(
            p.clamp(-CLICK_LOGIT, CLICK_LOGIT)
                .to_kind(Kind::Float)
                .to_device(Device::Cpu)
                .flatten(0, -1),
        )
        .unwrap_or_default()
    });
    let area = mh * mw;
    for (r, prompt) in prompts.iter().enumerate() {
        let map = &mut maps[r * area..(r + 1) * area];
        if let Some(values) = &prior_values
            && values.len() == n * area
        {
            map.copy_from_slice(&values[r * area..(r + 1) * area]);
        }
        if !config.click_maps {
            // SAM's mask prompt is the previous answer alone.
            continue;
        }
        // Prompt coordinates → this map's pixels.
        let to_map = |x: f32, y: f32| (f64::from(x) / scale - ox, f64::from(y) / scale - oy);
        if let Some([x0, y0, x1, y1]) = prompt.bbox {
            let ((x0, y0), (x1, y1)) = (to_map(x0, y0), to_map(x1, y1));
            for (i, v) in map.iter_mut().enumerate() {
                let (x, y) = ((i % mw) as f64 + 0.5, (i / mw) as f64 + 0.5);
                let inside = x >= x0 && x <= x1 && y >= y0 && y <= y1;
                *v += if inside { BOX_LOGIT } else { -BOX_LOGIT } as f32;
            }
        }
        for &(px, py, label) in prompt.points {
            if label != 0 && label != 1 {
                continue;
            }
            let (cx, cy) = to_map(px, py);
            let value = if label == 1 {
                CLICK_LOGIT
            } else {
                -CLICK_LOGIT
            } as f32;
            let r2 = CLICK_RADIUS * CLICK_RADIUS;
            let span = |c: f64, len: usize| {
                let lo = (c - CLICK_RADIUS).floor().clamp(0.0, len as f64) as usize;
                let hi = (c + CLICK_RADIUS).ceil().clamp(0.0, len as f64) as usize;
                lo..hi
            };
            for y in span(cy, mh) {
                for x in span(cx, mw) {
                    let (dx, dy) = (x as f64 + 0.5 - cx, y as f64 + 0.5 - cy);
                    if dx * dx + dy * dy <= r2 {
                        map[y * mw + x] = value;
                    }
                }
            }
        }
    }
    Tensor::from_slice(&maps)
        .view([n as i64, 1, mh as i64, mw as i64])
        .to_device(device)
}
