//! Test inputs shared by the policy's integration tests.

use gaze2act_policy::{ActionHeadConfig, Conditioning, GazeInput};
use tch::{Device, Kind, Tensor};

/// Random conditioning for `batch` samples (seeded): VL tokens, state, embodiment 0, and two
/// gaze slots of which the first holds a target.
pub fn conditioning(config: &ActionHeadConfig, batch: i64, seed: i64) -> Conditioning {
    tch::manual_seed(seed);
    let g = &config.gaze;
    Conditioning {
        vl_tokens: Tensor::randn(
            [batch, 5, config.backbone_embedding_dim],
            (Kind::Float, Device::Cpu),
        ),
        vl_mask: None,
        state: Tensor::randn([batch, config.max_state_dim], (Kind::Float, Device::Cpu)),
        embodiment: Tensor::zeros([batch], (Kind::Int64, Device::Cpu)),
        gaze: Some(GazeInput {
            points: Tensor::rand([batch, 2, 2], (Kind::Float, Device::Cpu)),
            object_features: Tensor::randn(
                [batch, 2, g.object_feature_dim],
                (Kind::Float, Device::Cpu),
            ),
            valid: Tensor::from_slice(&[true, false]).repeat([batch, 1]),
        }),
    }
}
