//! TinyViT as MobileSAM's image encoder (`image_encoder.*` of MobileSAM's `mobile_sam.pt`):
//! a convolutional stem and MBConv stage at stride 4, then three stages of local-window
//! attention blocks (a learnt bias per head and relative offset, a depthwise 3×3 convolution
//! between attention and MLP), patch merging between stages, and SAM's neck to 256 channels:
//! `[B, 3, H, W]` → `[B, 256, H/16, W/16]`.
//!
//! The struct tree is the checkpoint's key tree (`patch_embed.seq.0.c`, `layers.1.blocks.0.attn`,
//! `neck.0`, …); every convolution is `Conv2d_BN`, a bias-free convolution `c` and a batch norm
//! `bn`, used with its running statistics. The classification head of TinyViT (`norm_head`,
//! `head`) is in the checkpoint but unused by SAM; scripts/convert_weights.py leaves it out.

use serde::{Deserialize, Serialize};
use tch::nn::{self, Module, ModuleT};
use tch::{Kind, Tensor};

use crate::error::{Result, VisionError};
use crate::sam::layer_norm_channels_first;

const MODEL: &str = "TinyViT";

/// The layout (MobileSAM's `TinyViT(...)` arguments in `build_sam_vit_t`); the defaults are
/// MobileSAM's.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TinyVitConfig {
    /// Channels of the four stages (the first is the MBConv stage at stride 4).
    pub embed_dims: [usize; 4],
    /// Blocks per stage.
    pub depths: [usize; 4],
    /// Attention heads of stages 1–3 (stage 0 has none; its entry is unused).
    pub num_heads: [usize; 4],
    /// Side of the attention windows of stages 1–3, tokens.
    pub window_sizes: [usize; 4],
    /// Stride of the patch merging after stages 0, 1 and 2. MobileSAM merges the last time
    /// without downsampling, which keeps the embedding at stride 16.
    pub merge_strides: [usize; 3],
    pub mlp_ratio: usize,
    pub mbconv_expand_ratio: usize,
    pub local_conv_size: usize,
    /// Channels of the neck's output, the image embedding.
    pub out_channels: usize,
}

impl Default for TinyVitConfig {
    fn default() -> Self {
        Self {
            embed_dims: [64, 128, 160, 320],
            depths: [2, 2, 6, 2],
            num_heads: [2, 4, 5, 10],
            window_sizes: [7, 7, 14, 7],
            merge_strides: [2, 2, 1],
            mlp_ratio: 4,
            mbconv_expand_ratio: 4,
            local_conv_size: 3,
            out_channels: 256,
        }
    }
}

impl TinyVitConfig {
    /// Input pixels per embedding token: the stem's 4 times the merges' strides.
    pub fn stride(&self) -> usize {
        4 * self.merge_strides.iter().product::<usize>()
    }

    pub fn validate(&self) -> Result<()> {
        let bad = |detail: String| {
            Err(VisionError::Config {
                model: MODEL,
                detail,
            })
        };
        for i in 1..4 {
            let (d, h) = (self.embed_dims[i], self.num_heads[i]);
            if h == 0 || !d.is_multiple_of(h) {
                return bad(format!(
                    "embed_dims[{i}] {d} must be a multiple of num_heads[{i}] {h}"
                ));
            }
            if self.window_sizes[i] == 0 {
                return bad(format!("window_sizes[{i}] must be positive"));
            }
        }
        if self.merge_strides.iter().any(|s| !matches!(s, 1 | 2)) {
            return bad(format!(
                "merge_strides {:?} must be 1 or 2 each",
                self.merge_strides
            ));
        }
        if self.embed_dims.contains(&0) || self.out_channels == 0 || self.local_conv_size == 0 {
            return bad("embed_dims, out_channels and local_conv_size must be positive".into());
        }
        Ok(())
    }
}

/// `Conv2d_BN`: a bias-free convolution and a batch norm.
struct ConvBn {
    c: nn::Conv2D,
    bn: nn::BatchNorm,
}

impl ConvBn {
    fn new(
        vs: nn::Path,
        c_in: usize,
        c_out: usize,
        k: usize,
        stride: usize,
        groups: usize,
    ) -> Self {
        let config = nn::ConvConfig {
            stride: stride as i64,
            padding: (k / 2) as i64,
            groups: groups as i64,
            bias: false,
            ..Default::default()
        };
        Self {
            c: nn::conv2d(&vs / "c", c_in as i64, c_out as i64, k as i64, config),
            bn: nn::batch_norm2d(&vs / "bn", c_out as i64, Default::default()),
        }
    }

    fn forward(&self, xs: &Tensor) -> Tensor {
        self.bn.forward_t(&self.c.forward(xs), false)
    }
}

fn gelu(xs: &Tensor) -> Tensor {
    xs.gelu("none")
}

/// MBConv: 1×1 expand, 3×3 depthwise, 1×1 project, a skip, GELU after each.
struct MbConv {
    conv1: ConvBn,
    conv2: ConvBn,
    conv3: ConvBn,
}

impl MbConv {
    fn new(vs: nn::Path, dim: usize, expand: usize) -> Self {
        let hidden = dim * expand;
        Self {
            conv1: ConvBn::new(&vs / "conv1", dim, hidden, 1, 1, 1),
            conv2: ConvBn::new(&vs / "conv2", hidden, hidden, 3, 1, hidden),
            conv3: ConvBn::new(&vs / "conv3", hidden, dim, 1, 1, 1),
        }
    }

    fn forward(&self, xs: &Tensor) -> Tensor {
        let ys = gelu(&self.conv1.forward(xs));
        let ys = gelu(&self.conv2.forward(&ys));
        gelu(&(self.conv3.forward(&ys) + xs))
    }
}

/// Patch merging: 1×1, depthwise 3×3 (strided), 1×1; `[B, C, H, W]` → `[B, C', H', W']`.
struct PatchMerging {
    conv1: ConvBn,
    conv2: ConvBn,
    conv3: ConvBn,
}

impl PatchMerging {
    fn new(vs: nn::Path, dim: usize, out: usize, stride: usize) -> Self {
        Self {
            conv1: ConvBn::new(&vs / "conv1", dim, out, 1, 1, 1),
            conv2: ConvBn::new(&vs / "conv2", out, out, 3, stride, out),
            conv3: ConvBn::new(&vs / "conv3", out, out, 1, 1, 1),
        }
    }

    fn forward(&self, xs: &Tensor) -> Tensor {
        let ys = gelu(&self.conv1.forward(xs));
        let ys = gelu(&self.conv2.forward(&ys));
        self.conv3.forward(&ys)
    }
}

/// Window attention with LeViT's attention biases: one learnt bias per head and per
/// (|Δy|, |Δx|) offset inside the window.
struct Attention {
    norm: nn::LayerNorm,
    qkv: nn::Linear,
    proj: nn::Linear,
    /// `[heads, ws²]`, one per offset, gathered to `[heads, N, N]` by `idxs` (`[N²]`).
    attention_biases: Tensor,
    idxs: Tensor,
    heads: i64,
    key_dim: i64,
}

impl Attention {
    fn new(vs: nn::Path, dim: usize, heads: usize, window: usize) -> Self {
        let key_dim = dim / heads;
        let biases = vs.zeros(
            "attention_biases",
            &[heads as i64, (window * window) as i64],
        );
        // Offsets are numbered in order of first appearance over the window's points in
        // row-major order, which for |Δy|, |Δx| < window is |Δy|·window + |Δx|.
        let n = window * window;
        let mut idxs = Vec::with_capacity(n * n);
        for p in 0..n {
            for q in 0..n {
                let (dy, dx) = (
                    (p / window).abs_diff(q / window),
                    (p % window).abs_diff(q % window),
                );
                idxs.push((dy * window + dx) as i64);
            }
        }
        let idxs = Tensor::from_slice(&idxs).to_device(biases.device());
        Self {
            norm: nn::layer_norm(&vs / "norm", vec![dim as i64], Default::default()),
            qkv: nn::linear(&vs / "qkv", dim as i64, 3 * dim as i64, Default::default()),
            proj: nn::linear(&vs / "proj", dim as i64, dim as i64, Default::default()),
            attention_biases: biases,
            idxs,
            heads: heads as i64,
            key_dim: key_dim as i64,
        }
    }

    /// `[B', N, C]` windows → same.
    fn forward(&self, xs: &Tensor) -> Tensor {
        let (b, n, _) = xs.size3().expect("3-d, made by the block");
        let (h, kd) = (self.heads, self.key_dim);
        let qkv = self
            .qkv
            .forward(&self.norm.forward(xs))
            .view([b, n, h, 3 * kd]);
        let parts = qkv.split_with_sizes([kd, kd, kd], 3);
        let [q, k, v] = [0, 1, 2].map(|i| parts[i].permute([0, 2, 1, 3]));
        let scale = (kd as f64).powf(-0.5);
        let bias = self
            .attention_biases
            .index_select(1, &self.idxs)
            .view([h, n, n]);
        let attn = (q.matmul(&k.transpose(-2, -1)) * scale + bias).softmax(-1, Kind::Float);
        let ys = attn.matmul(&v).transpose(1, 2).reshape([b, n, h * kd]);
        self.proj.forward(&ys)
    }
}

struct Mlp {
    norm: nn::LayerNorm,
    fc1: nn::Linear,
    fc2: nn::Linear,
}

impl Mlp {
    fn new(vs: nn::Path, dim: usize, hidden: usize) -> Self {
        let (d, hd) = (dim as i64, hidden as i64);
        Self {
            norm: nn::layer_norm(&vs / "norm", vec![d], Default::default()),
            fc1: nn::linear(&vs / "fc1", d, hd, Default::default()),
            fc2: nn::linear(&vs / "fc2", hd, d, Default::default()),
        }
    }

    fn forward(&self, xs: &Tensor) -> Tensor {
        self.fc2
            .forward(&gelu(&self.fc1.forward(&self.norm.forward(xs))))
    }
}

/// TinyViT's block: attention in non-overlapping windows (the map zero-padded bottom-right to
/// whole windows), the depthwise `local_conv`, then the MLP.
struct Block {
    attn: Attention,
    local_conv: ConvBn,
    mlp: Mlp,
    window: i64,
}

impl Block {
    fn new(vs: nn::Path, dim: usize, heads: usize, window: usize, c: &TinyVitConfig) -> Self {
        Self {
            attn: Attention::new(&vs / "attn", dim, heads, window),
            local_conv: ConvBn::new(&vs / "local_conv", dim, dim, c.local_conv_size, 1, dim),
            mlp: Mlp::new(&vs / "mlp", dim, dim * c.mlp_ratio),
            window: window as i64,
        }
    }

    /// `[B, C, H, W]` → same.
    fn forward(&self, xs: &Tensor) -> Tensor {
        let (b, c, h, w) = xs.size4().expect("4-d, checked by the encoder");
        let ws = self.window;
        let (pad_b, pad_r) = ((ws - h % ws) % ws, (ws - w % ws) % ws);
        let (ph, pw) = (h + pad_b, w + pad_r);
        let tokens = xs.permute([0, 2, 3, 1]); // [B, H, W, C]
        let padded = if pad_b > 0 || pad_r > 0 {
            tokens.constant_pad_nd([0, 0, 0, pad_r, 0, pad_b])
        } else {
            tokens.shallow_clone()
        };
        let (nh, nw) = (ph / ws, pw / ws);
        let windows = padded
            .view([b, nh, ws, nw, ws, c])
            .transpose(2, 3)
            .reshape([b * nh * nw, ws * ws, c]);
        let attended = self
            .attn
            .forward(&windows)
            .view([b, nh, nw, ws, ws, c])
            .transpose(2, 3)
            .reshape([b, ph, pw, c])
            .narrow(1, 0, h)
            .narrow(2, 0, w);
        let ys = (tokens + attended).permute([0, 3, 1, 2]);
        let ys = self.local_conv.forward(&ys.contiguous());
        let flat = ys.permute([0, 2, 3, 1]);
        let flat = &flat + self.mlp.forward(&flat);
        flat.permute([0, 3, 1, 2]).contiguous()
    }
}

enum Stage {
    Conv(Vec<MbConv>),
    Attention(Vec<Block>),
}

/// One stage (`layers.i`) and the merging after it.
struct Layer {
    blocks: Stage,
    downsample: Option<PatchMerging>,
}

struct PatchEmbed {
    conv0: ConvBn,
    conv2: ConvBn,
}

struct Neck {
    conv0: nn::Conv2D,
    norm1: nn::LayerNorm,
    conv2: nn::Conv2D,
    norm3: nn::LayerNorm,
}

/// The encoder (`image_encoder`).
pub struct TinyVit {
    patch_embed: PatchEmbed,
    layers: Vec<Layer>,
    neck: Neck,
    config: TinyVitConfig,
}

impl TinyVit {
    pub fn new(vs: nn::Path, c: &TinyVitConfig) -> Result<Self> {
        c.validate()?;
        let d = c.embed_dims;
        let seq = &vs / "patch_embed" / "seq";
        let patch_embed = PatchEmbed {
            conv0: ConvBn::new(&seq / 0, 3, d[0] / 2, 3, 2, 1),
            conv2: ConvBn::new(&seq / 2, d[0] / 2, d[0], 3, 2, 1),
        };
        let layers = (0..4)
            .map(|i| {
                let lvs = &vs / "layers" / i;
                let bvs = &lvs / "blocks";
                let blocks = if i == 0 {
                    Stage::Conv(
                        (0..c.depths[0])
                            .map(|j| MbConv::new(&bvs / j, d[0], c.mbconv_expand_ratio))
                            .collect(),
                    )
                } else {
                    Stage::Attention(
                        (0..c.depths[i])
                            .map(|j| {
                                Block::new(&bvs / j, d[i], c.num_heads[i], c.window_sizes[i], c)
                            })
                            .collect(),
                    )
                };
                let downsample = (i < 3).then(|| {
                    PatchMerging::new(&lvs / "downsample", d[i], d[i + 1], c.merge_strides[i])
                });
                Layer { blocks, downsample }
            })
            .collect();
        let nvs = &vs / "neck";
        let out = c.out_channels as i64;
        let conv = |vs: nn::Path, c_in: i64, k: i64| {
            let config = nn::ConvConfig {
                padding: k / 2,
                bias: false,
                ..Default::default()
            };
            nn::conv2d(vs, c_in, out, k, config)
        };
        let norm = |vs: nn::Path| {
            let config = nn::LayerNormConfig {
                eps: 1e-6,
                ..Default::default()
            };
            nn::layer_norm(vs, vec![out], config)
        };
        let neck = Neck {
            conv0: conv(&nvs / 0, d[3] as i64, 1),
            norm1: norm(&nvs / 1),
            conv2: conv(&nvs / 2, out, 3),
            norm3: norm(&nvs / 3),
        };
        Ok(Self {
            patch_embed,
            layers,
            neck,
            config: c.clone(),
        })
    }

    pub fn config(&self) -> &TinyVitConfig {
        &self.config
    }

    /// `[B, 3, H, W]` normalised pixels, sides multiples of the stride → `[B, out_channels,
    /// H/stride, W/stride]`. MobileSAM was trained at 1024²; the windows and convolutions take
    /// any size.
    pub fn forward(&self, pixels: &Tensor) -> Result<Tensor> {
        let s = pixels.size();
        let stride = self.config.stride() as i64;
        let fits = |side: i64| side > 0 && side % stride == 0;
        if s.len() != 4 || s[0] == 0 || s[1] != 3 || !fits(s[2]) || !fits(s[3]) {
            return Err(VisionError::shape(
                MODEL,
                "pixels",
                format!("[B, 3, H, W], H and W multiples of {stride}"),
                s,
            ));
        }
        let mut xs = gelu(&self.patch_embed.conv0.forward(pixels));
        xs = self.patch_embed.conv2.forward(&xs);
        for layer in &self.layers {
            match &layer.blocks {
                Stage::Conv(blocks) => blocks.iter().for_each(|b| xs = b.forward(&xs)),
                Stage::Attention(blocks) => blocks.iter().for_each(|b| xs = b.forward(&xs)),
            }
            if let Some(merge) = &layer.downsample {
                xs = merge.forward(&xs);
            }
        }
        let n = &self.neck;
        let xs = layer_norm_channels_first(&n.norm1, &n.conv0.forward(&xs));
        Ok(layer_norm_channels_first(&n.norm3, &n.conv2.forward(&xs)))
    }
}
