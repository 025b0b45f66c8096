//! Vision-language backbones: the prompted robot frame and the instruction → the tokens the
//! action head attends to (B × N × backbone_embedding_dim, and which are real).
//!
//! - [`TorchScriptBackbone`]: a module the user exports from their own VLM (`torch.jit.script`
//!   or `trace`), with `forward(images: Tensor[B, 3, H, W] in [0, 1], text: List[str])`
//!   returning `tokens` or `(tokens, mask)`.
//! - [`BuiltinBackbone`]: a small image encoder plus a byte-level text embedding, trained with
//!   the head on the simulated tasks.

use std::path::Path;

use tch::{Device, IValue, Kind, Tensor, nn};

use crate::PolicyError;
use crate::conv::ConvStack;
use crate::layers::{Init, Materialize, Params};

/// Tokens for the action head.
pub struct VlTokens {
    /// B × N × D.
    pub tokens: Tensor,
    /// B × N (bool): true where a token is real.
    pub mask: Tensor,
}

pub trait VlBackbone {
    /// Width D of the tokens (`backbone_embedding_dim`).
    fn dim(&self) -> i64;
    /// `images`: B × 3 × H × W, f32 in [0, 1]; one instruction per image.
    fn encode(&self, images: &Tensor, text: &[String]) -> Result<VlTokens, PolicyError>;
}

fn check_images(images: &Tensor, text: &[String]) -> Result<i64, PolicyError> {
    match images.size().as_slice() {
        [b, 3, h, w] if *h > 0 && *w > 0 && *b as usize == text.len() => Ok(*b),
        other => Err(PolicyError::Shape(format!(
            "images are {other:?} with {} instructions; expected [B, 3, H, W] and B instructions",
            text.len()
        ))),
    }
}

/// A TorchScript module exported from the user's own backbone.
pub struct TorchScriptBackbone {
    module: tch::CModule,
    dim: i64,
    device: Device,
}

impl TorchScriptBackbone {
    /// Loads `path` onto `device`; `dim` is the token width it produces (checked on every call).
    pub fn load(path: &Path, dim: i64, device: Device) -> Result<Self, PolicyError> {
        let module =
            tch::CModule::load_on_device(path, device).map_err(|e| PolicyError::Checkpoint {
                path: path.display().to_string(),
                reason: format!("not a TorchScript module (torch.jit.save it): {e}"),
            })?;
        Ok(Self {
            module,
            dim,
            device,
        })
    }
}

impl VlBackbone for TorchScriptBackbone {
    fn dim(&self) -> i64 {
        self.dim
    }

    fn encode(&self, images: &Tensor, text: &[String]) -> Result<VlTokens, PolicyError> {
        let batch = check_images(images, text)?;
        let text = IValue::StringList(text.to_vec());
        let out = self
            .module
            .forward_is(&[IValue::Tensor(images.to_device(self.device)), text])?;
        let (tokens, mask) = match out {
            IValue::Tensor(t) => (t, None),
            IValue::Tuple(mut v) if v.len() == 2 => match (v.remove(0), v.remove(0)) {
                (IValue::Tensor(t), IValue::Tensor(m)) => (t, Some(m)),
                _ => {
                    return Err(PolicyError::Shape(
                        "the backbone's tuple must hold two tensors".into(),
                    ));
                }
            },
            other => {
                return Err(PolicyError::Shape(format!(
                    "the backbone returned {other:?}; expected tokens or (tokens, mask)"
                )));
            }
        };
        let size = tokens.size();
        let [b, n, d] = size.as_slice() else {
            return Err(PolicyError::Shape(format!(
                "backbone tokens are {size:?}, expected [B, N, D]"
            )));
        };
        if *b != batch || *d != self.dim {
            return Err(PolicyError::Shape(format!(
                "backbone tokens are {size:?}, expected [{batch}, N, {}]",
                self.dim
            )));
        }
        let mask = match mask {
            Some(m) if m.size() == [*b, *n] => m.to_kind(Kind::Bool),
            Some(m) => {
                return Err(PolicyError::Shape(format!(
                    "backbone mask is {:?}, expected [{b}, {n}]",
                    m.size()
                )));
            }
            None => Tensor::ones([*b, *n], (Kind::Bool, tokens.device())),
        };
        Ok(VlTokens {
            tokens: tokens.to_kind(Kind::Float),
            mask,
        })
    }
}

/// Side the built-in backbone resizes images to: 4 strided convolutions make it 8 × 8 tokens.
const IMAGE_PX: i64 = 128;
const IMAGE_TOKENS: i64 = 64;
/// Instruction bytes read (UTF-8); longer ones are cut.
pub const MAX_TEXT_TOKENS: i64 = 32;
/// Byte values, plus padding.
const TEXT_VOCAB: i64 = 257;

/// The built-in backbone (`backbone.*`): 8 × 8 image patch tokens and up to 32 instruction-byte
/// tokens, each with a learned position.
pub struct BuiltinBackbone {
    device: Device,
    stem: ConvStack,
    image_position: Tensor,
    text_embedding: Tensor,
    text_position: Tensor,
    dim: i64,
}

impl BuiltinBackbone {
    /// A fresh backbone of `dim`-wide tokens, its parameters under `backbone.` in `vs` (the
    /// policy's store, so that one optimiser and one checkpoint cover it with the head).
    pub fn new(vs: &nn::VarStore, dim: i64) -> Self {
        let p = Params::new(vs.root().sub("backbone"), Materialize::Initialised);
        Self {
            stem: ConvStack::new(&p.sub("stem"), 4, 32, dim),
            image_position: p.var("image_position", &[IMAGE_TOKENS, dim], Init::Normal(0.02)),
            text_embedding: p.sub("text_embedding").var(
                "weight",
                &[TEXT_VOCAB, dim],
                Init::Normal(0.02),
            ),
            text_position: p.var("text_position", &[MAX_TEXT_TOKENS, dim], Init::Normal(0.02)),
            dim,
            device: vs.device(),
        }
    }
}

impl VlBackbone for BuiltinBackbone {
    fn dim(&self) -> i64 {
        self.dim
    }

    fn encode(&self, images: &Tensor, text: &[String]) -> Result<VlTokens, PolicyError> {
        let batch = check_images(images, text)?;
        let device = self.device;
        let x = images
            .to_device(device)
            .to_kind(Kind::Float)
            .upsample_bilinear2d([IMAGE_PX, IMAGE_PX], false, None, None);
        let patches = self.stem.forward(&x).flatten(2, 3).transpose(1, 2) + &self.image_position;
        let mut ids = vec![TEXT_VOCAB - 1; batch as usize * MAX_TEXT_TOKENS as usize];
        let mut real = vec![false; ids.len()];
        for (i, t) in text.iter().enumerate() {
            for (j, byte) in t.bytes().take(MAX_TEXT_TOKENS as usize).enumerate() {
                ids[i * MAX_TEXT_TOKENS as usize + j] = i64::from(byte);
                real[i * MAX_TEXT_TOKENS as usize + j] = true;
            }
        }
        let ids = Tensor::from_slice(&ids)
            .view([batch, MAX_TEXT_TOKENS])
            .to_device(device);
        let words = self
            .text_embedding
            .index_select(0, &ids.flatten(0, 1))
            .view([batch, MAX_TEXT_TOKENS, self.dim])
            + &self.text_position;
        let text_mask = Tensor::from_slice(&real)
            .view([batch, MAX_TEXT_TOKENS])
            .to_device(device);
        Ok(VlTokens {
            tokens: Tensor::cat(&[patches, words], 1),
            mask: Tensor::cat(
                &[
                    Tensor::ones([batch, IMAGE_TOKENS], (Kind::Bool, device)),
                    text_mask,
                ],
                1,
            ),
        })
    }
}
