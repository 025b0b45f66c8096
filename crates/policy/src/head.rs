//! The flow-matching action head (`action_head.*`): GR00T N1.5's `FlowmatchingActionHead`
//! with the gaze branch. Training predicts the velocity `action − noise` at a random time;
//! inference integrates it from noise in a few Euler steps.

use tch::{Device, Kind, Tensor, nn};

use crate::PolicyError;
use crate::config::ActionHeadConfig;
use crate::dit::Dit;
use crate::gaze::{GazeEncoder, GazeInput};
use crate::layers::{
    CategoryLinear, CategoryMlp, Init, LayerNorm, Materialize, Params, SelfAttentionBlock,
    sinusoids,
};

/// What the head is conditioned on, for a batch of B samples.
pub struct Conditioning {
    /// B × N × backbone_embedding_dim: the vision-language backbone's tokens.
    pub vl_tokens: Tensor,
    /// B × N (bool), true where a token is real; `None`: all are.
    pub vl_mask: Option<Tensor>,
    /// B × max_state_dim (padded with zeros past the embodiment's own channels).
    pub state: Tensor,
    /// B embodiment ids (int64, < max_num_embodiments).
    pub embodiment: Tensor,
    /// The gaze branch's input; `None` (or a vanilla head) ignores gaze.
    pub gaze: Option<GazeInput>,
}

/// GR00T's `MultiEmbodimentActionEncoder`: `W3(swish(W2([W1(a), sinusoid(bucket)])))`.
#[derive(Debug)]
struct ActionEncoder {
    w1: CategoryLinear,
    w2: CategoryLinear,
    w3: CategoryLinear,
    width: i64,
}

impl ActionEncoder {
    fn new(p: &Params, config: &ActionHeadConfig) -> Self {
        let p = p.sub("action_encoder");
        let (n, w) = (config.max_num_embodiments, config.input_embedding_dim);
        let std = config.category_init_std;
        Self {
            w1: CategoryLinear::new(&p, "W1", n, config.action_dim, w, std),
            w2: CategoryLinear::new(&p, "W2", n, 2 * w, w, std),
            w3: CategoryLinear::new(&p, "W3", n, w, w, std),
            width: w,
        }
    }

    fn forward(&self, actions: &Tensor, buckets: &Tensor, category: &Tensor) -> Tensor {
        let (b, t, _) = actions.size3().expect("B × T × action_dim");
        let a = self.w1.forward(actions, category);
        let tau = sinusoids(
            &buckets.unsqueeze(1).expand([b, t], false),
            self.width,
            0.0,
            false,
        )
        .to_kind(a.kind());
        let x = self.w2.forward(&Tensor::cat(&[a, tau], -1), category);
        self.w3.forward(&x.silu(), category)
    }
}

/// What every denoising pass of one batch shares.
struct Prepared {
    /// Per DiT block, the keys and values of the backbone tokens (after `vlln` and the VL
    /// self-attention) and of the gaze tokens.
    contexts: Vec<crate::dit::BlockContext>,
    /// The state token (B × 1 × input_embedding_dim).
    state: Tensor,
    /// The backbone tokens' mask, on the head's device.
    vl_mask: Option<Tensor>,
}

/// The action head and the variables it lives in.
pub struct ActionHead {
    pub config: ActionHeadConfig,
    vs: nn::VarStore,
    state_encoder: CategoryMlp,
    action_encoder: ActionEncoder,
    action_decoder: CategoryMlp,
    future_tokens: Tensor,
    position_embedding: Tensor,
    vlln: LayerNorm,
    vl_blocks: Vec<SelfAttentionBlock>,
    gaze_encoder: Option<GazeEncoder>,
    model: Dit,
}

/// The prefix every parameter name has (as in a GR00T checkpoint).
pub const PREFIX: &str = "action_head";

impl ActionHead {
    /// A freshly initialised head on `device`.
    pub fn new(config: ActionHeadConfig, device: Device) -> Result<Self, PolicyError> {
        Self::build(config, device, Materialize::Initialised)
    }

    /// Builds the head; with [`Materialize::ShapesOnly`] its parameters are uninitialised
    /// storage, for counting them (never run such a head).
    pub fn build(
        config: ActionHeadConfig,
        device: Device,
        mode: Materialize,
    ) -> Result<Self, PolicyError> {
        config.validate()?;
        let vs = nn::VarStore::new(device);
        let p = Params::new(vs.root().sub(PREFIX), mode);
        let c = &config;
        let vl = &c.vl_self_attention;
        let vl_p = p.sub("vl_self_attention").sub("transformer_blocks");
        let head = Self {
            state_encoder: CategoryMlp::new(
                &p,
                "state_encoder",
                [
                    c.max_num_embodiments,
                    c.max_state_dim,
                    c.hidden_size,
                    c.input_embedding_dim,
                ],
                c.category_init_std,
            ),
            action_encoder: ActionEncoder::new(&p, c),
            action_decoder: CategoryMlp::new(
                &p,
                "action_decoder",
                [
                    c.max_num_embodiments,
                    c.hidden_size,
                    c.hidden_size,
                    c.action_dim,
                ],
                c.category_init_std,
            ),
            future_tokens: p.sub("future_tokens").var(
                "weight",
                &[c.num_target_vision_tokens, c.input_embedding_dim],
                Init::Normal(0.02),
            ),
            position_embedding: p.sub("position_embedding").var(
                "weight",
                &[c.max_seq_len, c.input_embedding_dim],
                Init::Normal(0.02),
            ),
            vlln: LayerNorm::new(&p, "vlln", c.backbone_embedding_dim, 1e-5, true),
            vl_blocks: (0..vl.num_layers)
                .map(|i| {
                    SelfAttentionBlock::new(
                        &vl_p.sub(i),
                        vl.num_attention_heads,
                        vl.attention_head_dim,
                        vl.dropout,
                    )
                })
                .collect(),
            gaze_encoder: c.gaze.enabled.then(|| GazeEncoder::new(&p, c)),
            model: Dit::new(&p.sub("model"), c),
            vs,
            config,
        };
        Ok(head)
    }

    pub fn var_store(&self) -> &nn::VarStore {
        &self.vs
    }

    pub fn var_store_mut(&mut self) -> &mut nn::VarStore {
        &mut self.vs
    }

    pub fn device(&self) -> Device {
        self.vs.device()
    }

    /// The parameters' element type (the VL tokens and state are cast to it).
    pub fn kind(&self) -> Kind {
        self.future_tokens.kind()
    }

    /// Whether a parameter belongs to the gaze branch (absent from a GR00T checkpoint).
    pub fn is_gaze_parameter(name: &str) -> bool {
        name.contains("_gaze.") || name.contains(".gaze_encoder.")
    }

    /// Checks the conditioning's shapes; returns the batch size.
    fn check(&self, c: &Conditioning) -> Result<i64, PolicyError> {
        let cfg = &self.config;
        let vl = c.vl_tokens.size();
        let [batch, tokens, width] = vl.as_slice() else {
            return Err(PolicyError::Shape(format!(
                "VL tokens are {vl:?}, expected [batch, tokens, {}]",
                cfg.backbone_embedding_dim
            )));
        };
        if *width != cfg.backbone_embedding_dim || *tokens == 0 {
            return Err(PolicyError::Shape(format!(
                "VL tokens are {vl:?}, expected [batch, tokens ≥ 1, {}] (backbone_embedding_dim)",
                cfg.backbone_embedding_dim
            )));
        }
        let batch = *batch;
        if let Some(mask) = &c.vl_mask
            && mask.size() != [batch, *tokens]
        {
            return Err(PolicyError::Shape(format!(
                "VL mask is {:?}, expected [{batch}, {tokens}]",
                mask.size()
            )));
        }
        if c.state.size() != [batch, cfg.max_state_dim] {
            return Err(PolicyError::Shape(format!(
                "state is {:?}, expected [{batch}, {}] (max_state_dim; pad with zeros)",
                c.state.size(),
                cfg.max_state_dim
            )));
        }
        if c.embodiment.size() != [batch] {
            return Err(PolicyError::Shape(format!(
                "embodiment ids are {:?}, expected [{batch}]",
                c.embodiment.size()
            )));
        }
        let (lo, hi) = (
            i64::try_from(c.embodiment.min()).unwrap_or(-1),
            i64::try_from(c.embodiment.max()).unwrap_or(i64::MAX),
        );
        if lo < 0 || hi >= cfg.max_num_embodiments {
            return Err(PolicyError::Shape(format!(
                "embodiment ids span {lo}..={hi}, must be in 0..{} (max_num_embodiments)",
                cfg.max_num_embodiments
            )));
        }
        Ok(batch)
    }

    /// Velocity predicted for `noisy` actions (B × H × action_dim) at time buckets `buckets`.
    fn velocity(
        &self,
        c: &Conditioning,
        prepared: &Prepared,
        noisy: &Tensor,
        buckets: &Tensor,
        train: bool,
    ) -> Tensor {
        let Prepared {
            contexts,
            state,
            vl_mask,
        } = prepared;
        let (batch, horizon, _) = noisy.size3().expect("B × H × action_dim");
        let embodiment = c.embodiment.to_device(self.device());
        let mut actions = self.action_encoder.forward(noisy, buckets, &embodiment);
        actions += self.position_embedding.narrow(0, 0, horizon).unsqueeze(0);
        let future = self.future_tokens.unsqueeze(0).expand(
            [
                batch,
                self.config.num_target_vision_tokens,
                self.config.input_embedding_dim,
            ],
            false,
        );
        let tokens = Tensor::cat(&[state.shallow_clone(), future, actions], 1);
        let out = self
            .model
            .forward(&tokens, buckets, contexts, vl_mask.as_ref(), train);
        let decoded = self.action_decoder.forward(&out, &embodiment);
        let t = decoded.size()[1];
        decoded.narrow(1, t - horizon, horizon)
    }

    /// What every pass shares: the VL tokens through `vlln` and the self-attention, the state
    /// token, and the gaze tokens.
    fn prepare(&self, c: &Conditioning, batch: i64, train: bool) -> Result<Prepared, PolicyError> {
        let kind = self.kind();
        let device = self.device();
        let mut vl = self
            .vlln
            .forward(&c.vl_tokens.to_device(device).to_kind(kind));
        let mask = c.vl_mask.as_ref().map(|m| m.to_device(device));
        for block in &self.vl_blocks {
            vl = block.forward(&vl, mask.as_ref(), train);
        }
        let state = self.state_encoder.forward(
            &c.state.to_device(device).to_kind(kind).unsqueeze(1),
            &c.embodiment.to_device(device),
        );
        let gaze = match (&self.gaze_encoder, &c.gaze) {
            (Some(encoder), Some(input)) => Some(encoder.forward(input, batch, kind)?),
            _ => None,
        };
        let contexts = self.model.contexts(&vl, gaze.as_ref());
        Ok(Prepared {
            contexts,
            state,
            vl_mask: mask,
        })
    }

    /// The flow-matching loss on a batch of action chunks (B × H × action_dim), with `mask`
    /// (same shape, 1 on the embodiment's real channels) and the dropout of training.
    pub fn loss(
        &self,
        c: &Conditioning,
        actions: &Tensor,
        mask: &Tensor,
        train: bool,
    ) -> Result<Tensor, PolicyError> {
        let batch = self.check(c)?;
        let cfg = &self.config;
        let want = [batch, cfg.action_horizon, cfg.action_dim];
        if actions.size() != want || mask.size() != want {
            return Err(PolicyError::Shape(format!(
                "actions {:?} and mask {:?} must both be {want:?} (batch, action_horizon, action_dim)",
                actions.size(),
                mask.size()
            )));
        }
        let prepared = self.prepare(c, batch, train)?;
        let kind = self.kind();
        let device = self.device();
        let actions = actions.to_device(device).to_kind(kind);
        let noise = actions.randn_like();
        let t = self.sample_time(batch, device).to_kind(kind);
        let t3 = t.view([batch, 1, 1]);
        let noisy = (-&t3 + 1.0) * &noise + &t3 * &actions;
        let target = &actions - &noise;
        let buckets = (t * cfg.flow.num_timestep_buckets as f64).to_kind(Kind::Int64);
        let predicted = self.velocity(c, &prepared, &noisy, &buckets, train);
        let mask = mask.to_device(device).to_kind(Kind::Float);
        let squared =
            (predicted.to_kind(Kind::Float) - target.to_kind(Kind::Float)).square() * &mask;
        Ok(squared.sum(Kind::Float) / mask.sum(Kind::Float).clamp_min(1.0))
    }

    /// Flow times `t = (s − Beta(α, β)) / s` for a batch.
    fn sample_time(&self, batch: i64, device: Device) -> Tensor {
        let f = &self.config.flow;
        let opts = (Kind::Float, device);
        // Beta(α, β) = X / (X + Y) with X ~ Gamma(α), Y ~ Gamma(β).
        let x = Tensor::full([batch], f.noise_beta_alpha, opts).internal_standard_gamma();
        let y = Tensor::full([batch], f.noise_beta_beta, opts).internal_standard_gamma();
        let beta = &x / (&x + &y);
        (-beta + f.noise_s) / f.noise_s
    }

    /// An action chunk (B × H × action_dim): `noise` (same shape; N(0, I) when `None`)
    /// integrated with `num_inference_timesteps` Euler steps at buckets 0, 1000/n, ….
    pub fn sample(&self, c: &Conditioning, noise: Option<&Tensor>) -> Result<Tensor, PolicyError> {
        let batch = self.check(c)?;
        let cfg = &self.config;
        let shape = [batch, cfg.action_horizon, cfg.action_dim];
        let mut actions = match noise {
            Some(n) if n.size() != shape => {
                return Err(PolicyError::Shape(format!(
                    "noise is {:?}, expected {shape:?}",
                    n.size()
                )));
            }
            Some(n) => n.to_device(self.device()).to_kind(self.kind()),
            None => Tensor::randn(shape, (self.kind(), self.device())),
        };
        tch::no_grad(|| {
            let prepared = self.prepare(c, batch, false)?;
            let steps = cfg.flow.num_inference_timesteps;
            let dt = 1.0 / steps as f64;
            for step in 0..steps {
                let bucket =
                    (step as f64 / steps as f64 * cfg.flow.num_timestep_buckets as f64) as i64;
                let buckets = Tensor::full([batch], bucket, (Kind::Int64, self.device()));
                let v = self.velocity(c, &prepared, &actions, &buckets, false);
                actions = &actions + v * dt;
            }
            Ok(actions)
        })
    }
}
