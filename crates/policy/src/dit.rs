//! The diffusion transformer (`action_head.model`): GR00T N1.5's interleaved DiT, plus the gaze
//! branch's second attention in every cross-attention block.

use tch::Tensor;

use crate::config::{ActionHeadConfig, GazeInit};
use crate::layers::{Attention, FeedForward, Init, Linear, Params, sinusoids};

/// The gaze tokens a DiT pass reads: B × S × token_dim, and which are real (B × S; a slot with
/// no target is padding).
pub struct GazeTokens {
    pub tokens: Tensor,
    pub valid: Tensor,
}

/// The gaze branch of one cross-attention block: its own keys and values on the gaze tokens,
/// the block's queries, and an output projection that starts at zero so the block starts out
/// exactly as the vanilla one.
#[derive(Debug)]
struct GazeAttention {
    to_k_gaze: Linear,
    to_v_gaze: Linear,
    to_out_gaze: Linear,
}

impl GazeAttention {
    fn new(p: &Params, config: &ActionHeadConfig) -> Self {
        let inner = config.inner_dim();
        let token = config.gaze.token_dim;
        let out_init = match config.gaze.output_init {
            GazeInit::Zero => Init::Zeros,
            GazeInit::Random => Init::LinearDefault(inner),
        };
        Self {
            to_k_gaze: Linear::new(p, "to_k_gaze", token, inner),
            to_v_gaze: Linear::new(p, "to_v_gaze", token, inner),
            to_out_gaze: Linear::with_init(p, "to_out_gaze", inner, inner, out_init),
        }
    }

    /// `Attn(Q, K_g, V_g)` projected out; zero for a sample with no real gaze token.
    fn forward(&self, heads: i64, queries: &Tensor, gaze: &GazeTokens) -> Tensor {
        let k = crate::layers::split_heads(&self.to_k_gaze.forward(&gaze.tokens), heads);
        let v = crate::layers::split_heads(&self.to_v_gaze.forward(&gaze.tokens), heads);
        let valid = gaze.valid.to_kind(tch::Kind::Bool);
        // A sample whose every slot is padding attends to them anyway (softmax needs one key)
        // and its result is then zeroed.
        let any = valid.any_dim(1, true);
        let mask = valid
            .logical_or(&any.logical_not())
            .unsqueeze(1)
            .unsqueeze(1);
        let attended = crate::layers::merge_heads(&Tensor::scaled_dot_product_attention(
            queries,
            &k,
            &v,
            Some(mask),
            0.0,
            false,
            None,
            false,
        ));
        self.to_out_gaze.forward(&attended) * any.unsqueeze(-1).to_kind(attended.kind())
    }
}

/// `transformer_blocks.{i}`: `x += attn1(AdaLN(x, temb), source)` (+ the gaze attention), then
/// `x += ff(LN(x))`.
#[derive(Debug)]
struct DitBlock {
    /// `norm1.linear`: SiLU(temb) → (scale, shift).
    ada_linear: Linear,
    attn1: Attention,
    gaze: Option<GazeAttention>,
    ff: FeedForward,
    dim: i64,
    eps: f64,
    dropout: f64,
    cross: bool,
}

impl DitBlock {
    fn new(p: &Params, config: &ActionHeadConfig, cross: bool) -> Self {
        let dim = config.inner_dim();
        let dit = &config.dit;
        let kv_dim = if cross {
            config.backbone_embedding_dim
        } else {
            dim
        };
        let attn = p.sub("attn1");
        Self {
            ada_linear: Linear::new(&p.sub("norm1"), "linear", dim, 2 * dim),
            attn1: Attention::new(
                &attn,
                dim,
                kv_dim,
                dit.num_attention_heads,
                dit.attention_head_dim,
            ),
            gaze: (cross && config.gaze.enabled).then(|| GazeAttention::new(&attn, config)),
            ff: FeedForward::new(p, dim, dit.dropout),
            dim,
            eps: dit.norm_eps,
            dropout: dit.dropout,
            cross,
        }
    }

    fn forward(
        &self,
        xs: &Tensor,
        temb: &Tensor,
        vl: &Tensor,
        vl_mask: Option<&Tensor>,
        gaze: Option<&GazeTokens>,
        train: bool,
    ) -> Tensor {
        let mods = self.ada_linear.forward(&temb.silu()).chunk(2, 1);
        let (scale, shift) = (mods[0].unsqueeze(1), mods[1].unsqueeze(1));
        let normed = xs.layer_norm([self.dim], None::<Tensor>, None::<Tensor>, self.eps, true)
            * (scale + 1.0)
            + shift;
        let queries = self.attn1.queries(&normed);
        let mut out = if self.cross {
            self.attn1
                .project_out(&self.attn1.attend(&queries, vl, vl_mask))
        } else {
            self.attn1
                .project_out(&self.attn1.attend(&queries, &normed, None))
        };
        if let (Some(branch), Some(gaze)) = (&self.gaze, gaze) {
            out += branch.forward(self.attn1.heads, &queries, gaze);
        }
        let xs = xs + out.dropout(self.dropout, train);
        let normed = xs.layer_norm([self.dim], None::<Tensor>, None::<Tensor>, self.eps, true);
        &xs + self.ff.forward(&normed, train)
    }
}

/// The DiT: timestep encoder, blocks, AdaLN output and `proj_out_2` to `hidden_size`.
#[derive(Debug)]
pub(crate) struct Dit {
    linear_1: Linear,
    linear_2: Linear,
    blocks: Vec<DitBlock>,
    proj_out_1: Linear,
    proj_out_2: Linear,
    dim: i64,
}

/// Channels of the DiT's timestep sinusoid (diffusers `Timesteps(256, …)`).
const TIME_CHANNELS: i64 = 256;

impl Dit {
    pub fn new(p: &Params, config: &ActionHeadConfig) -> Self {
        let dim = config.inner_dim();
        let embedder = p.sub("timestep_encoder").sub("timestep_embedder");
        let blocks = p.sub("transformer_blocks");
        Self {
            linear_1: Linear::new(&embedder, "linear_1", TIME_CHANNELS, dim),
            linear_2: Linear::new(&embedder, "linear_2", dim, dim),
            blocks: (0..config.dit.num_layers)
                .map(|i| DitBlock::new(&blocks.sub(i), config, i % 2 == 0))
                .collect(),
            proj_out_1: Linear::new(p, "proj_out_1", dim, 2 * dim),
            proj_out_2: Linear::new(p, "proj_out_2", dim, config.hidden_size),
            dim,
        }
    }

    /// `xs`: B × T × inner tokens, `buckets`: B time buckets (int64), `vl`: B × N × backbone
    /// tokens. Returns B × T × hidden_size.
    pub fn forward(
        &self,
        xs: &Tensor,
        buckets: &Tensor,
        vl: &Tensor,
        vl_mask: Option<&Tensor>,
        gaze: Option<&GazeTokens>,
        train: bool,
    ) -> Tensor {
        let code = sinusoids(buckets, TIME_CHANNELS, 1.0, true).to_kind(xs.kind());
        let temb = self.linear_2.forward(&self.linear_1.forward(&code).silu());
        let mut h = xs.shallow_clone();
        for block in &self.blocks {
            h = block.forward(&h, &temb, vl, vl_mask, gaze, train);
        }
        // GR00T's output modulation splits (shift, scale), the reverse of the blocks' AdaLN.
        let mods = self.proj_out_1.forward(&temb.silu()).chunk(2, 1);
        let (shift, scale) = (mods[0].unsqueeze(1), mods[1].unsqueeze(1));
        let h = h.layer_norm([self.dim], None::<Tensor>, None::<Tensor>, 1e-6, true)
            * (scale + 1.0)
            + shift;
        self.proj_out_2.forward(&h)
    }
}
