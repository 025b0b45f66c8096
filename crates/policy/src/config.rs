//! Policy configuration: the action head's sizes (GR00T N1.5 by default, so its checkpoint
//! loads), flow matching, and the gaze branch.

use serde::{Deserialize, Serialize};

use crate::PolicyError;

/// A policy config file (`configs/policy.yml`); every section and key is optional.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PolicyConfig {
    pub action_head: ActionHeadConfig,
    /// What the policy reads: the embodiment's joints, the target slots, the encoders.
    pub inputs: InputsConfig,
    /// Joint ranges mapped to [-1, 1]; `gaze2act train` measures them on its data. None: the
    /// head sees radians as they are.
    pub normalization: Option<crate::normalize::Normalization>,
    /// How `gaze2act train` trains it.
    pub train: crate::train::TrainConfig,
}

impl PolicyConfig {
    /// Reads and checks a YAML policy config.
    pub fn from_yaml_file(path: &std::path::Path) -> Result<Self, PolicyError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| PolicyError::Config(format!("reading {}: {e}", path.display())))?;
        Self::from_yaml_str(&text).map_err(|e| match e {
            PolicyError::Config(why) => PolicyError::Config(format!("{}: {why}", path.display())),
            other => other,
        })
    }

    /// Parses a YAML policy config. `action_head.preset` (`n1_5`, the default, `small` or
    /// `tiny`) picks the sizes the other `action_head` keys then override.
    pub fn from_yaml_str(text: &str) -> Result<Self, PolicyError> {
        let bad = |e: serde_yaml::Error| PolicyError::Config(e.to_string());
        let mut root: serde_yaml::Value = serde_yaml::from_str(text).map_err(bad)?;
        if root.is_null() {
            root = serde_yaml::Value::Mapping(Default::default());
        }
        if let Some(head) = root.get_mut("action_head").and_then(|h| h.as_mapping_mut()) {
            let preset = match head.remove("preset") {
                None => ActionHeadConfig::n1_5(),
                Some(p) => match p.as_str() {
                    Some("n1_5") => ActionHeadConfig::n1_5(),
                    Some("small") => ActionHeadConfig::small(),
                    Some("tiny") => ActionHeadConfig::tiny(),
                    _ => {
                        return Err(PolicyError::Config(format!(
                            "action_head.preset = {p:?}: use n1_5, small or tiny"
                        )));
                    }
                },
            };
            let mut merged = serde_yaml::to_value(preset).map_err(bad)?;
            gaze2act_messages::yaml::overlay(
                &mut merged,
                serde_yaml::Value::Mapping(std::mem::take(head)),
            );
            *head = merged.as_mapping().cloned().unwrap_or_default();
        }
        let config: Self = serde_yaml::from_value(root).map_err(bad)?;
        config.validate()?;
        Ok(config)
    }

    /// Checks the head's sizes and that the embodiment's joints fit them.
    pub fn validate(&self) -> Result<(), PolicyError> {
        self.action_head.validate()?;
        let (head, inputs) = (&self.action_head, &self.inputs);
        let joints = inputs.joints() as i64;
        if joints == 0 || joints > head.action_dim || joints > head.max_state_dim {
            return Err(PolicyError::Config(format!(
                "inputs.joint_groups have {joints} joints; need 1..={} (action_head.action_dim and max_state_dim)",
                head.action_dim.min(head.max_state_dim)
            )));
        }
        if inputs.embodiment_id < 0 || inputs.embodiment_id >= head.max_num_embodiments {
            return Err(PolicyError::Config(format!(
                "inputs.embodiment_id {} must be in 0..{} (action_head.max_num_embodiments)",
                inputs.embodiment_id, head.max_num_embodiments
            )));
        }
        if let Some(n) = &self.normalization {
            n.check(joints as usize)?;
        }
        if inputs.slots == 0 || inputs.slots > 16 {
            return Err(PolicyError::Config(format!(
                "inputs.slots = {}: use 1..=16 target slots",
                inputs.slots
            )));
        }
        Ok(())
    }
}

/// What the policy reads besides the head's own sizes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct InputsConfig {
    /// The embodiment's joint groups in state and action order (the first channels of the
    /// padded state and action vectors). Default: GR00T's G1 layout, both 7-DoF arms then both
    /// 7-DoF Dex3 hands (28 joints).
    pub joint_groups: Vec<JointGroupConfig>,
    /// The embodiment's row in the per-embodiment encoders (< `max_num_embodiments`). 0.
    pub embodiment_id: i64,
    /// Target slots the gaze branch reads (slot 0: the object to manipulate, 1: where to put
    /// it, …). 2.
    pub slots: usize,
    /// The vision-language backbone.
    pub backbone: BackboneConfig,
}

impl Default for InputsConfig {
    fn default() -> Self {
        let group = |name: &str| JointGroupConfig {
            name: name.to_owned(),
            dim: 7,
        };
        Self {
            joint_groups: ["left_arm", "right_arm", "left_hand", "right_hand"]
                .into_iter()
                .map(group)
                .collect(),
            embodiment_id: 0,
            slots: 2,
            backbone: BackboneConfig::Builtin,
        }
    }
}

impl InputsConfig {
    /// Joints in all: the real channels of state and action.
    pub fn joints(&self) -> usize {
        self.joint_groups.iter().map(|g| g.dim).sum()
    }
}

/// A named block of joints.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointGroupConfig {
    pub name: String,
    pub dim: usize,
}

/// Where the VL tokens come from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum BackboneConfig {
    /// The built-in image + instruction-byte encoder, trained with the head.
    Builtin,
    /// A TorchScript export of the user's backbone (frozen), see `backbone.rs`.
    Torchscript { path: std::path::PathBuf },
}

/// The flow-matching action head (GR00T N1.5's `FlowmatchingActionHead`, plus the gaze branch).
///
/// Every key is optional in YAML; the defaults are N1.5's except `action_horizon` (Gaze2Act
/// predicts 50 steps; N1.5 predicts 16, and its 1024-row position table allows either).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ActionHeadConfig {
    /// Action channels per step (padded: an embodiment uses the first few). N1.5: 32.
    pub action_dim: i64,
    /// State channels (padded). N1.5: 64.
    pub max_state_dim: i64,
    /// Steps per action chunk `H`. Gaze2Act: 50.
    pub action_horizon: i64,
    /// Width of the state encoder's and action decoder's hidden layer, and the DiT's output.
    /// N1.5: 1024.
    pub hidden_size: i64,
    /// Width of the tokens the DiT runs on (state, future and action tokens). N1.5: 1536.
    pub input_embedding_dim: i64,
    /// Width of the vision-language backbone's tokens. N1.5: 2048.
    pub backbone_embedding_dim: i64,
    /// Embodiments with their own encoder/decoder weights. N1.5: 32.
    pub max_num_embodiments: i64,
    /// Learned tokens between the state and the actions. N1.5: 32.
    pub num_target_vision_tokens: i64,
    /// Rows of the action position table (`action_horizon` must fit). N1.5: 1024.
    pub max_seq_len: i64,
    /// Initial standard deviation of the per-embodiment encoder/decoder weights. GR00T's 0.02
    /// keeps a 1536-wide layer's output near unit scale (0.02·√1536 ≈ 0.8); at toy widths it
    /// would shrink the noisy actions' signal through three such layers a hundredfold, and
    /// training from scratch stalls.
    pub category_init_std: f64,
    /// The diffusion transformer.
    pub dit: DitConfig,
    /// Self-attention over the backbone tokens before the DiT reads them.
    pub vl_self_attention: TransformerConfig,
    /// Training noise schedule and inference steps.
    pub flow: FlowConfig,
    /// The gaze branch.
    pub gaze: GazeConfig,
}

impl Default for ActionHeadConfig {
    fn default() -> Self {
        Self::n1_5()
    }
}

impl ActionHeadConfig {
    /// GR00T N1.5's action head, with Gaze2Act's 50-step horizon.
    pub fn n1_5() -> Self {
        Self {
            action_dim: 32,
            max_state_dim: 64,
            action_horizon: 50,
            hidden_size: 1024,
            input_embedding_dim: 1536,
            backbone_embedding_dim: 2048,
            max_num_embodiments: 32,
            num_target_vision_tokens: 32,
            max_seq_len: 1024,
            category_init_std: 0.02,
            dit: DitConfig::default(),
            vl_self_attention: TransformerConfig {
                num_layers: 4,
                num_attention_heads: 32,
                attention_head_dim: 64,
                dropout: 0.2,
            },
            flow: FlowConfig::default(),
            gaze: GazeConfig::default(),
        }
    }

    /// The built-in small head for the simulated tasks: trains on a CPU, a 4-step chunk in
    /// milliseconds there. Same structure and names, 128 wide.
    pub fn small() -> Self {
        Self {
            max_num_embodiments: 4,
            num_target_vision_tokens: 8,
            hidden_size: 128,
            input_embedding_dim: 128,
            backbone_embedding_dim: 128,
            category_init_std: 0.05,
            dit: DitConfig {
                num_layers: 6,
                num_attention_heads: 4,
                attention_head_dim: 32,
                dropout: 0.1,
                norm_eps: 1e-5,
            },
            vl_self_attention: TransformerConfig {
                num_layers: 2,
                num_attention_heads: 4,
                attention_head_dim: 32,
                dropout: 0.1,
            },
            gaze: GazeConfig {
                object_feature_dim: 128,
                token_dim: 128,
                ..GazeConfig::default()
            },
            ..Self::n1_5()
        }
    }

    /// The same structure (every parameter name) at toy sizes: for tests.
    pub fn tiny() -> Self {
        Self {
            action_dim: 8,
            max_state_dim: 12,
            action_horizon: 6,
            hidden_size: 32,
            input_embedding_dim: 48,
            backbone_embedding_dim: 40,
            max_num_embodiments: 2,
            num_target_vision_tokens: 4,
            max_seq_len: 16,
            category_init_std: 0.15,
            dit: DitConfig {
                num_layers: 4,
                num_attention_heads: 4,
                attention_head_dim: 12,
                dropout: 0.0,
                norm_eps: 1e-5,
            },
            vl_self_attention: TransformerConfig {
                num_layers: 2,
                num_attention_heads: 4,
                attention_head_dim: 10,
                dropout: 0.0,
            },
            flow: FlowConfig::default(),
            gaze: GazeConfig {
                object_feature_dim: 16,
                token_dim: 24,
                ..GazeConfig::default()
            },
        }
    }

    /// The DiT's token width (heads × head width); must equal `input_embedding_dim`.
    pub fn inner_dim(&self) -> i64 {
        self.dit.num_attention_heads * self.dit.attention_head_dim
    }

    /// Checks the sizes fit together; the error names the key to change.
    pub fn validate(&self) -> Result<(), PolicyError> {
        let bad = |why: String| Err(PolicyError::Config(why));
        let positive = [
            ("action_dim", self.action_dim),
            ("max_state_dim", self.max_state_dim),
            ("action_horizon", self.action_horizon),
            ("hidden_size", self.hidden_size),
            ("input_embedding_dim", self.input_embedding_dim),
            ("backbone_embedding_dim", self.backbone_embedding_dim),
            ("max_num_embodiments", self.max_num_embodiments),
            ("num_target_vision_tokens", self.num_target_vision_tokens),
            ("dit.num_layers", self.dit.num_layers),
            ("dit.num_attention_heads", self.dit.num_attention_heads),
            ("dit.attention_head_dim", self.dit.attention_head_dim),
            (
                "vl_self_attention.num_attention_heads",
                self.vl_self_attention.num_attention_heads,
            ),
            (
                "vl_self_attention.attention_head_dim",
                self.vl_self_attention.attention_head_dim,
            ),
            (
                "flow.num_inference_timesteps",
                self.flow.num_inference_timesteps,
            ),
            ("flow.num_timestep_buckets", self.flow.num_timestep_buckets),
            ("gaze.object_feature_dim", self.gaze.object_feature_dim),
            ("gaze.token_dim", self.gaze.token_dim),
            ("gaze.tokens_per_target", self.gaze.tokens_per_target),
        ];
        if let Some((name, v)) = positive.iter().find(|(_, v)| *v <= 0) {
            return bad(format!("{name} = {v} must be positive"));
        }
        if self.inner_dim() != self.input_embedding_dim {
            return bad(format!(
                "dit.num_attention_heads × dit.attention_head_dim = {} must equal input_embedding_dim = {}",
                self.inner_dim(),
                self.input_embedding_dim
            ));
        }
        let vl = &self.vl_self_attention;
        if vl.num_layers > 0
            && vl.num_attention_heads * vl.attention_head_dim != self.backbone_embedding_dim
        {
            return bad(format!(
                "vl_self_attention heads × head width = {} must equal backbone_embedding_dim = {}",
                vl.num_attention_heads * vl.attention_head_dim,
                self.backbone_embedding_dim
            ));
        }
        if self.category_init_std.is_nan() || self.category_init_std <= 0.0 {
            return bad(format!(
                "category_init_std = {} must be positive",
                self.category_init_std
            ));
        }
        if self.action_horizon > self.max_seq_len {
            return bad(format!(
                "action_horizon = {} exceeds the position table's max_seq_len = {}",
                self.action_horizon, self.max_seq_len
            ));
        }
        if self.gaze.position_channels % 4 != 0 || self.gaze.position_channels == 0 {
            return bad(format!(
                "gaze.position_channels = {} must be a positive multiple of 4 (sin and cos of u and v)",
                self.gaze.position_channels
            ));
        }
        let f = &self.flow;
        if !(f.noise_s > 0.0
            && f.noise_s <= 1.0
            && f.noise_beta_alpha > 0.0
            && f.noise_beta_beta > 0.0)
        {
            return bad(format!(
                "flow: need 0 < noise_s ≤ 1 and positive Beta parameters, got s = {}, α = {}, β = {}",
                f.noise_s, f.noise_beta_alpha, f.noise_beta_beta
            ));
        }
        Ok(())
    }
}

/// The diffusion transformer (`action_head.model`): blocks alternate between cross-attention to
/// the backbone tokens (even blocks) and self-attention (odd blocks).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DitConfig {
    /// N1.5: 16.
    pub num_layers: i64,
    /// N1.5: 32.
    pub num_attention_heads: i64,
    /// N1.5: 48 (32 × 48 = 1536).
    pub attention_head_dim: i64,
    /// Dropout after attention and in the feed-forward (training only). N1.5: 0.2.
    pub dropout: f64,
    /// LayerNorm epsilon of the blocks. N1.5: 1e-5.
    pub norm_eps: f64,
}

impl Default for DitConfig {
    fn default() -> Self {
        Self {
            num_layers: 16,
            num_attention_heads: 32,
            attention_head_dim: 48,
            dropout: 0.2,
            norm_eps: 1e-5,
        }
    }
}

/// A plain pre-norm transformer (`action_head.vl_self_attention`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TransformerConfig {
    /// 0 leaves the backbone tokens as they are (after `vlln`).
    pub num_layers: i64,
    pub num_attention_heads: i64,
    pub attention_head_dim: i64,
    pub dropout: f64,
}

impl Default for TransformerConfig {
    fn default() -> Self {
        ActionHeadConfig::n1_5().vl_self_attention
    }
}

/// Flow matching (GR00T's schedule): training times `t = (s − Beta(α, β)) / s`, Euler steps at
/// inference.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FlowConfig {
    pub noise_beta_alpha: f64,
    pub noise_beta_beta: f64,
    pub noise_s: f64,
    /// Discrete time buckets the timestep encoder sees (`floor(t · buckets)`). 1000.
    pub num_timestep_buckets: i64,
    /// Euler steps per chunk. 4.
    pub num_inference_timesteps: i64,
}

impl Default for FlowConfig {
    fn default() -> Self {
        Self {
            noise_beta_alpha: 1.5,
            noise_beta_beta: 1.0,
            noise_s: 0.999,
            num_timestep_buckets: 1000,
            num_inference_timesteps: 4,
        }
    }
}

/// The gaze branch: one gaze token per target slot, read by a second attention in every
/// cross-attention block of the DiT.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GazeConfig {
    /// `false` is the vanilla head (no gaze parameters at all): the ablation baseline.
    pub enabled: bool,
    /// Channels of the 2-D sinusoidal code of `p_t` (a quarter each: sin u, cos u, sin v, cos v).
    pub position_channels: i64,
    /// Width of the object encoder's feature of the target's crop.
    pub object_feature_dim: i64,
    /// Width of a gaze token (W_fuse's output, the gaze K/V projections' input).
    pub token_dim: i64,
    /// Tokens each target expands to. 1 is the paper's form; with one token and no null key the
    /// softmax over it is always 1, so the query and `to_k_gaze` get no gradient. More tokens
    /// (a Linear + LayerNorm expansion) give the attention something to choose between.
    pub tokens_per_target: i64,
    /// A learned null key/value beside the gaze tokens, so attention can also look away.
    pub null_token: bool,
    /// How the gaze attention's output projection starts: `zero` (the head starts exactly as
    /// the vanilla one) or `random` (ablation).
    pub output_init: GazeInit,
}

impl Default for GazeConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            position_channels: 64,
            object_feature_dim: 384,
            token_dim: 1536,
            tokens_per_target: 1,
            null_token: false,
            output_init: GazeInit::Zero,
        }
    }
}

/// Initialisation of the gaze attention's output projection.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GazeInit {
    Zero,
    Random,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_are_valid_and_yaml_keys_are_checked() {
        ActionHeadConfig::n1_5().validate().unwrap();
        ActionHeadConfig::small().validate().unwrap();
        ActionHeadConfig::tiny().validate().unwrap();
        let mut c = ActionHeadConfig::tiny();
        c.dit.attention_head_dim = 5;
        let err = c.validate().unwrap_err().to_string();
        assert!(err.contains("input_embedding_dim"), "{err}");
        let err = serde_yaml::from_str::<ActionHeadConfig>("action_horizn: 4").unwrap_err();
        assert!(err.to_string().contains("action_horizn"), "{err}");
        let c: ActionHeadConfig = serde_yaml::from_str("action_horizon: 16").unwrap();
        assert_eq!((c.action_horizon, c.hidden_size), (16, 1024));
        let p = PolicyConfig::from_yaml_str(
            "action_head: { preset: small, action_horizon: 20, dit: { num_layers: 2 } }",
        )
        .unwrap();
        let want = ActionHeadConfig {
            action_horizon: 20,
            dit: DitConfig {
                num_layers: 2,
                ..ActionHeadConfig::small().dit
            },
            ..ActionHeadConfig::small()
        };
        assert_eq!(p.action_head, want);
        let err = PolicyConfig::from_yaml_str("action_head: { preset: huge }").unwrap_err();
        assert!(err.to_string().contains("n1_5, small or tiny"), "{err}");
        let err = PolicyConfig::from_yaml_str("action_head: { dit: { layers: 2 } }").unwrap_err();
        assert!(err.to_string().contains("layers"), "{err}");
        assert_eq!(
            PolicyConfig::from_yaml_str("").unwrap(),
            PolicyConfig::default()
        );
    }
}
