//! The diffusion transformer (`action_head.model`): GR00T N1.5's interleaved DiT, plus the gaze
//! branch's second attention in every cross-attention block.

use tch::{Kind, Tensor};

use crate::config::{ActionHeadConfig, GazeInit};
use crate::layers::{Attention, FeedForward, Init, Linear, Params, attend, sinusoids, split_heads};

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

    /// The gaze keys and values, and which samples have any real gaze token.
    fn context(&self, heads: i64, gaze: &GazeTokens) -> GazeContext {
        let k = split_heads(&self.to_k_gaze.forward(&gaze.tokens), heads);
        let v = split_heads(&self.to_v_gaze.forward(&gaze.tokens), heads);
        let valid = gaze.valid.to_kind(Kind::Bool);
        let any = valid.any_dim(1, true);
        // A sample whose every slot is padding attends to them anyway (softmax needs one key)
        // and its result is then zeroed.
        let mask = valid.logical_or(&any.logical_not());
        GazeContext { k, v, mask, any }
    }

    /// `Attn(Q, K_g, V_g)` projected out; zero for a sample with no real gaze token.
    fn forward(&self, queries: &Tensor, gaze: &GazeContext) -> Tensor {
        let attended = attend(queries, &gaze.k, &gaze.v, Some(&gaze.mask));
        self.to_out_gaze.forward(&attended) * gaze.any.unsqueeze(-1).to_kind(attended.kind())
    }
}

/// A gaze attention's keys and values, fixed for every denoising step of a chunk.
struct GazeContext {
    k: Tensor,
    v: Tensor,
    /// B × S: which keys to attend to.
    mask: Tensor,
    /// B × 1: whether the sample has a real gaze token.
    any: Tensor,
}

/// What a block reads besides its own tokens, computed once per chunk: the backbone tokens'
/// keys and values (cross-attention blocks) and the gaze keys and values.
pub(crate) struct BlockContext {
    vl: Option<(Tensor, Tensor)>,
    gaze: Option<GazeContext>,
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

    fn context(&self, vl: &Tensor, gaze: Option<&GazeTokens>) -> BlockContext {
        BlockContext {
            vl: self.cross.then(|| self.attn1.keys_values(vl)),
            gaze: match (&self.gaze, gaze) {
                (Some(branch), Some(g)) => Some(branch.context(self.attn1.heads, g)),
                _ => None,
            },
        }
    }

    fn forward(
        &self,
        xs: &Tensor,
        temb: &Tensor,
        context: &BlockContext,
        vl_mask: Option<&Tensor>,
        train: bool,
    ) -> Tensor {
        let mods = self.ada_linear.forward(&temb.silu()).chunk(2, 1);
        let (scale, shift) = (mods[0].unsqueeze(1), mods[1].unsqueeze(1));
        let normed = xs.layer_norm([self.dim], None::<Tensor>, None::<Tensor>, self.eps, true)
            * (scale + 1.0)
            + shift;
        let queries = self.attn1.queries(&normed);
        let attended = match &context.vl {
            Some((k, v)) => attend(&queries, k, v, vl_mask),
            None => self.attn1.attend(&queries, &normed, None),
        };
        let mut out = self.attn1.project_out(&attended);
        if let (Some(branch), Some(gaze)) = (&self.gaze, &context.gaze) {
            out += branch.forward(&queries, gaze);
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

    /// Per block, the keys and values of the backbone tokens (`vl`: B × N × backbone) and the
    /// gaze tokens: the same for every denoising step of a chunk.
    pub fn contexts(&self, vl: &Tensor, gaze: Option<&GazeTokens>) -> Vec<BlockContext> {
        self.blocks.iter().map(|b| b.context(vl, gaze)).collect()
    }

    /// `xs`: B × T × inner tokens, `buckets`: B time buckets (int64), `contexts` from
    /// [`Self::contexts`]. Returns B × T × hidden_size.
    pub fn forward(
        &self,
        xs: &Tensor,
        buckets: &Tensor,
        contexts: &[BlockContext],
        vl_mask: Option<&Tensor>,
        train: bool,
    ) -> Tensor {
        let code = sinusoids(buckets, TIME_CHANNELS, 1.0, true).to_kind(xs.kind());
        let temb = self.linear_2.forward(&self.linear_1.forward(&code).silu());
        let mut h = xs.shallow_clone();
        for (block, context) in self.blocks.iter().zip(contexts) {
            h = block.forward(&h, &temb, context, vl_mask, train);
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
