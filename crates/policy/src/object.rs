//! The object encoder of the gaze branch: a feature of the target's 224×224 crop (paper §3.4).
//! Behind a trait so DINOv3's frozen CLS token can take the built-in CNN's place.

use tch::{Device, Kind, Tensor};

use crate::PolicyError;
use crate::conv::ConvStack;
use crate::layers::{Linear, Materialize, Params};

/// Side of the crop the encoder sees.
pub const CROP_PX: i64 = 224;

/// Image crops → one feature each.
pub trait ObjectEncoder {
    /// Width of the feature (`gaze.object_feature_dim`).
    fn feature_dim(&self) -> i64;
    /// `crops`: N × 3 × 224 × 224, f32 in [0, 1] → N × feature_dim.
    fn encode(&self, crops: &Tensor) -> Result<Tensor, PolicyError>;
}

/// The built-in encoder (`object_encoder.*`): the crop averaged down to 112×112 (the simulated
/// objects need no finer detail, and the first layer at 224 cost as much as the rest of a
/// training step), four strided convolutions, global average pooling, a projection.
#[derive(Debug)]
pub struct SmallCnn {
    stem: ConvStack,
    proj: Linear,
    dim: i64,
}

impl SmallCnn {
    /// A fresh encoder of `dim`-wide features, its parameters under `object_encoder.` in `vs`.
    pub fn new(vs: &tch::nn::VarStore, dim: i64) -> Self {
        let p = Params::new(vs.root().sub("object_encoder"), Materialize::Initialised);
        Self {
            stem: ConvStack::new(&p, 4, 16, 128),
            proj: Linear::new(&p, "proj", 128, dim),
            dim,
        }
    }
}

impl ObjectEncoder for SmallCnn {
    fn feature_dim(&self) -> i64 {
        self.dim
    }

    fn encode(&self, crops: &Tensor) -> Result<Tensor, PolicyError> {
        match crops.size().as_slice() {
            [_, 3, CROP_PX, CROP_PX] => {}
            other => {
                return Err(PolicyError::Shape(format!(
                    "object crops are {other:?}, expected [N, 3, {CROP_PX}, {CROP_PX}]"
                )));
            }
        }
        let kind = self.proj.weight.kind();
        let x = self.stem.forward(&crops.to_kind(kind).avg_pool2d(
            [2, 2],
            [2, 2],
            [0, 0],
            false,
            true,
            None,
        ));
        Ok(self
            .proj
            .forward(&x.mean_dim([2i64, 3].as_slice(), false, kind)))
    }
}

/// The 224×224 crop of `frame` (3 × H × W, f32 in [0, 1]) around the pixel box
/// `[x0, y0, x1, y1)`: a square on the box's longer side (the object keeps its aspect), 10%
/// margin, moved inside the image where it sticks out.
pub fn crop(frame: &Tensor, bbox: [f32; 4]) -> Result<Tensor, PolicyError> {
    let (_, h, w) = frame.size3().map_err(|_| {
        PolicyError::Shape(format!("frame is {:?}, expected [3, H, W]", frame.size()))
    })?;
    let [x0, y0, x1, y1] = bbox;
    if !bbox.iter().all(|v| v.is_finite()) || x1 <= x0 || y1 <= y0 {
        return Err(PolicyError::Shape(format!(
            "box {bbox:?} is empty or not finite"
        )));
    }
    let side = ((x1 - x0).max(y1 - y0) * 1.1).clamp(2.0, w.min(h) as f32);
    let (cx, cy) = ((x0 + x1) / 2.0, (y0 + y1) / 2.0);
    let start = |c: f32, len: i64| -> i64 {
        ((c - side / 2.0).round() as i64).clamp(0, (len - side.round() as i64).max(0))
    };
    let s = side.round() as i64;
    let (sx, sy) = (start(cx, w), start(cy, h));
    let region = frame
        .narrow(1, sy, s.min(h - sy))
        .narrow(2, sx, s.min(w - sx));
    Ok(region
        .unsqueeze(0)
        .upsample_bilinear2d([CROP_PX, CROP_PX], false, None, None)
        .squeeze_dim(0))
}

/// An RGB frame (row-major HWC bytes) as 3 × H × W f32 in [0, 1] on `device`.
pub fn frame_tensor(
    rgb: &[u8],
    width: u32,
    height: u32,
    device: Device,
) -> Result<Tensor, PolicyError> {
    let (w, h) = (i64::from(width), i64::from(height));
    if rgb.len() as i64 != w * h * 3 {
        return Err(PolicyError::Shape(format!(
            "{} bytes for a {width}×{height} RGB frame",
            rgb.len()
        )));
    }
    Ok(Tensor::from_slice(rgb)
        .view([h, w, 3])
        .permute([2, 0, 1])
        .to_device(device)
        .to_kind(Kind::Float)
        / 255.0)
}
