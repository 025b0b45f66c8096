//! The gaze token (paper §3.4): a 2-D sinusoidal code of the fixation point `p_t` beside the
//! object encoder's feature of the target's crop, fused by `W_fuse` (`action_head.gaze_encoder`).

use tch::{Kind, Tensor};

use crate::PolicyError;
use crate::config::ActionHeadConfig;
use crate::dit::GazeTokens;
use crate::layers::{Init, LayerNorm, Linear, Params};

/// What the gaze branch knows of each target slot.
pub struct GazeInput {
    /// B × S × 2: `p_t` in normalised image coordinates (u / width, v / height), or the mask's
    /// centre where `p_t` is not in the mask.
    pub points: Tensor,
    /// B × S × object_feature_dim: the object encoder's feature of each target's crop.
    pub object_features: Tensor,
    /// B × S (bool): which slots hold a target.
    pub valid: Tensor,
}

/// Lowest and highest frequency of the point code, in cycles per image: 1/2 resolves the
/// image's halves, 64 a 128th of it.
const CODE_OCTAVES: f64 = 7.0;

/// The 2-D sinusoidal code of normalised points (… × 2) in `channels` channels:
/// `[sin(ω·u), cos(ω·u), sin(ω·v), cos(ω·v)]` over `channels / 4` frequencies from π to
/// π·2^7, log-spaced.
pub fn point_code(points: &Tensor, channels: i64) -> Tensor {
    let n = channels / 4;
    let steps = Tensor::arange(n, (Kind::Float, points.device()));
    let denom = (n - 1).max(1) as f64;
    let freqs =
        (steps * (CODE_OCTAVES * std::f64::consts::LN_2 / denom)).exp() * std::f64::consts::PI;
    let p = points.to_kind(Kind::Float);
    let angles = |c: i64| p.select(-1, c).unsqueeze(-1) * &freqs;
    let (u, v) = (angles(0), angles(1));
    Tensor::cat(&[u.sin(), u.cos(), v.sin(), v.cos()], -1)
}

/// `W_fuse` and the optional token expansion and null token.
#[derive(Debug)]
pub(crate) struct GazeEncoder {
    w_fuse: Linear,
    /// `tokens_per_target` > 1: Linear(token → n·token) then LayerNorm per token.
    expand: Option<(Linear, LayerNorm, i64)>,
    null_token: Option<Tensor>,
    position_channels: i64,
    object_feature_dim: i64,
    token_dim: i64,
}

impl GazeEncoder {
    pub fn new(p: &Params, config: &ActionHeadConfig) -> Self {
        let g = &config.gaze;
        let p = p.sub("gaze_encoder");
        let n = g.tokens_per_target;
        Self {
            w_fuse: Linear::new(
                &p,
                "w_fuse",
                g.position_channels + g.object_feature_dim,
                g.token_dim,
            ),
            expand: (n > 1).then(|| {
                (
                    Linear::new(&p, "expand", g.token_dim, n * g.token_dim),
                    LayerNorm::new(&p, "expand_norm", g.token_dim, 1e-5, true),
                    n,
                )
            }),
            null_token: g
                .null_token
                .then(|| p.var("null_token", &[1, 1, g.token_dim], Init::Normal(0.02))),
            position_channels: g.position_channels,
            object_feature_dim: g.object_feature_dim,
            token_dim: g.token_dim,
        }
    }

    /// Tokens for the DiT's gaze attention, checking every shape against the config.
    pub fn forward(
        &self,
        input: &GazeInput,
        batch: i64,
        kind: Kind,
    ) -> Result<GazeTokens, PolicyError> {
        let shape = |t: &Tensor| t.size();
        let points = shape(&input.points);
        let slots = match points.as_slice() {
            [b, s, 2] if *b == batch => *s,
            _ => {
                return Err(PolicyError::Shape(format!(
                    "gaze points are {points:?}, expected [{batch}, slots, 2]"
                )));
            }
        };
        let features = shape(&input.object_features);
        if features != [batch, slots, self.object_feature_dim] {
            return Err(PolicyError::Shape(format!(
                "gaze object features are {features:?}, expected [{batch}, {slots}, {}] (gaze.object_feature_dim)",
                self.object_feature_dim
            )));
        }
        let valid = shape(&input.valid);
        if valid != [batch, slots] {
            return Err(PolicyError::Shape(format!(
                "gaze valid flags are {valid:?}, expected [{batch}, {slots}]"
            )));
        }
        let code = point_code(&input.points, self.position_channels).to_kind(kind);
        let fused = self.w_fuse.forward(&Tensor::cat(
            &[code, input.object_features.to_kind(kind)],
            -1,
        ));
        let mut valid = input.valid.to_kind(Kind::Bool);
        let mut tokens = match &self.expand {
            Some((linear, norm, n)) => {
                valid = valid
                    .unsqueeze(-1)
                    .expand([batch, slots, *n], false)
                    .reshape([batch, slots * n]);
                norm.forward(
                    &linear
                        .forward(&fused)
                        .reshape([batch, slots * n, self.token_dim]),
                )
            }
            None => fused,
        };
        if let Some(null) = &self.null_token {
            tokens = Tensor::cat(
                &[
                    tokens,
                    null.expand([batch, 1, self.token_dim], false).to_kind(kind),
                ],
                1,
            );
            valid = Tensor::cat(
                &[
                    valid,
                    Tensor::ones([batch, 1], (Kind::Bool, tokens.device())),
                ],
                1,
            );
        }
        Ok(GazeTokens { tokens, valid })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn point_code_separates_nearby_points_and_is_bounded() {
        let p = Tensor::from_slice(&[0.5f32, 0.5, 0.51, 0.5, 0.5, 0.9]).view([3, 2]);
        let code = point_code(&p, 64);
        assert_eq!(code.size(), [3, 64]);
        let d = |i: i64, j: i64| f64::try_from((code.get(i) - code.get(j)).norm()).unwrap();
        assert!(
            d(0, 1) > 0.1,
            "a 1% shift must change the code: {}",
            d(0, 1)
        );
        assert!(d(0, 2) > d(0, 1));
        assert!(f64::try_from(code.abs().max()).unwrap() <= 1.0);
    }
}
