//! Images in and out of tensors.

use image::RgbImage;
use tch::{Device, Kind, Tensor};

/// `[1, 3, H, W]` float RGB in `[0, 1]` on `device`.
pub fn rgb_to_tensor(image: &RgbImage, device: Device) -> Tensor {
    let (w, h) = image.dimensions();
    Tensor::from_slice(image.as_raw())
        .view([h as i64, w as i64, 3])
        .permute([2, 0, 1])
        .unsqueeze(0)
        .to_kind(Kind::Float)
        .divide_scalar(255.0)
        .to_device(device)
}
