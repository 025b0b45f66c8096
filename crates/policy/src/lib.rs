//! gaze2act's gaze-conditioned vision-language-action policy (paper §3.4, App. A.4), on
//! libtorch through `tch`. No dora here: the `operators/policy` node adapts it.
//!
//! - [`ActionHead`]: GR00T N1.5's flow-matching action head, with its parameter names, so an
//!   N1.5 checkpoint's `action_head.*` tensors load ([`checkpoint::load`]); plus the gaze
//!   branch (`*_gaze`, `gaze_encoder.*`), which starts as a no-op.
//! - [`config`]: sizes (N1.5 by default, [`ActionHeadConfig::tiny`] for tests), flow matching,
//!   the gaze branch's options.
//! - [`Policy`]: the head with its encoders, from an [`Observation`] (prompted frame,
//!   instruction, joints, targets) to an action chunk; [`Demonstration`]s batch for training.
//! - [`backbone`]: VL tokens from the prompted frame and the instruction (a user's TorchScript
//!   export, or the built-in small encoder); [`object`]: the gaze branch's crop feature.

pub mod backbone;
pub mod checkpoint;
pub mod config;
mod conv;
pub mod dataset;
mod dit;
pub mod gaze;
mod head;
mod layers;
pub mod messages;
pub mod normalize;
pub mod object;
pub mod policy;
pub mod train;

pub use config::{
    ActionHeadConfig, BackboneConfig, GazeConfig, GazeInit, InputsConfig, PolicyConfig,
};
pub use dataset::Demonstration;
pub use dit::GazeTokens;
pub use gaze::GazeInput;
pub use head::{ActionHead, Conditioning, PREFIX};
pub use layers::{Materialize, with_compute_kind};
pub use policy::{Observation, Policy, TargetView};

/// `cpu`, `cuda` or `cuda:N`, checked against the devices libtorch sees.
pub fn parse_device(name: &str) -> Result<tch::Device, PolicyError> {
    let device = match name {
        "cpu" => tch::Device::Cpu,
        "cuda" => tch::Device::Cuda(0),
        _ => match name.strip_prefix("cuda:").and_then(|n| n.parse().ok()) {
            Some(n) => tch::Device::Cuda(n),
            None => {
                return Err(PolicyError::Config(format!(
                    "device `{name}`: use cpu, cuda or cuda:N"
                )));
            }
        },
    };
    if let tch::Device::Cuda(n) = device
        && (n as i64) >= tch::Cuda::device_count()
    {
        return Err(PolicyError::Config(format!(
            "device `{name}`: libtorch sees {} CUDA devices (is this a CUDA build of PyTorch, with a driver?)",
            tch::Cuda::device_count()
        )));
    }
    Ok(device)
}

/// What can go wrong in the policy; each message names what to fix.
#[derive(Debug, thiserror::Error)]
pub enum PolicyError {
    #[error("policy config: {0}")]
    Config(String),
    #[error("policy input: {0}")]
    Shape(String),
    #[error("checkpoint {path}: {reason}")]
    Checkpoint { path: String, reason: String },
    #[error("libtorch: {0}")]
    Torch(#[from] tch::TchError),
}
