//! Which device a model runs on, as configs name it.

use serde::{Deserialize, Serialize};
use tch::Device;

/// `cpu`, `cuda` (the first GPU; an error when there is none) or `auto` (CUDA when present).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum DeviceChoice {
    #[default]
    Cpu,
    Cuda,
    Auto,
}

impl DeviceChoice {
    pub fn device(self) -> Result<Device, crate::VisionError> {
        match self {
            DeviceChoice::Cpu => Ok(Device::Cpu),
            DeviceChoice::Auto => Ok(Device::cuda_if_available()),
            DeviceChoice::Cuda if tch::Cuda::is_available() => Ok(Device::Cuda(0)),
            DeviceChoice::Cuda => Err(crate::VisionError::Config {
                model: "device",
                detail: "`cuda` asked for but libtorch sees no CUDA device (use `cpu` or `auto`)"
                    .into(),
            }),
        }
    }
}
