//! A strided 3×3 convolution stack: the built-in encoders' image stem.

use tch::Tensor;

use crate::layers::{Init, Params};

/// `conv{i}`: 3×3, stride 2, padding 1, ReLU after each; the channels double from `first`.
#[derive(Debug)]
pub(crate) struct ConvStack {
    layers: Vec<(Tensor, Tensor)>,
}

impl ConvStack {
    /// `depth` convolutions from 3 input channels; the last has `out` channels.
    pub fn new(p: &Params, depth: usize, first: i64, out: i64) -> Self {
        let mut channels = 3;
        let layers = (0..depth)
            .map(|i| {
                let next = if i + 1 == depth {
                    out
                } else {
                    (first << i).min(out)
                };
                let c = p.sub(format!("conv{i}"));
                let fan_in = channels * 9;
                let layer = (
                    c.var(
                        "weight",
                        &[next, channels, 3, 3],
                        Init::LinearDefault(fan_in),
                    ),
                    c.var("bias", &[next], Init::LinearDefault(fan_in)),
                );
                channels = next;
                layer
            })
            .collect();
        Self { layers }
    }

    /// B × 3 × H × W → B × out × H/2^depth × W/2^depth.
    pub fn forward(&self, images: &Tensor) -> Tensor {
        let kind = images.kind();
        let compute = crate::layers::reduced_kind(kind).unwrap_or(kind);
        let mut x = images.to_kind(compute);
        for (w, b) in &self.layers {
            let (w, b) = (w.to_kind(compute), b.to_kind(compute));
            x = x.conv2d(&w, Some(&b), [2, 2], [1, 1], [1, 1], 1).relu();
        }
        x.to_kind(kind)
    }
}
