//! Pretrained vision models for gaze2act, native in libtorch (see `docs/ARCHITECTURE.md`,
//! "Vision models"). No dora, no Python at run time.
//!
//! One file per model, after candle-transformers: a serde config mirroring the checkpoint's, a
//! struct tree equal to the checkpoint's key tree (`Model::new(vs / "prefix", &config)`), shapes
//! checked at the top of `forward`, `Result` rather than panics.
//!
//! - [`xfeat`]: XFeat keypoints and dense 64-d descriptors;
//! - [`lightglue`]: LightGlue, which also serves as XFeat's LighterGlue (a smaller config);
//! - [`aliked`]: ALIKED keypoints and descriptors (t16, n16, n16rot, n32);
//! - [`dinov3`]: the DINOv3 ViT, and its dense features φ (the paper's matching features);
//! - [`sam`]: SAM v1 (Segment Anything): image encoder, prompt encoder, mask decoder, and
//!   SamProcessor's pre- and postprocessing;
//! - [`sam2`]: SAM 2's image path (Hiera encoder with its FPN neck, prompt encoder, mask decoder
//!   with high-resolution features and the object score) and Sam2Processor's pre- and
//!   postprocessing; the video memory path is not ported;
//! - [`sim_sam`]: SimSam, gaze2act's own promptable segmenter (a small encoder with SAM's
//!   prompt encoder and mask decoder), trained on the simulator by `gaze2act train segmenter`;
//!   the same model with [`tiny_vit`]'s encoder runs MobileSAM's released weights;
//! - [`tiny_vit`]: TinyViT, MobileSAM's image encoder.
//!
//! Both keypoint detectors return [`keypoints::Features`].
//!
//! Weights: [`weights::Checkpoint`] (safetensors, strict loading).

pub mod aliked;
pub mod device;
pub mod dinov3;
pub mod error;
pub mod image;
pub mod keypoints;
pub mod lightglue;
pub mod sam;
pub mod sam2;
pub mod sim_sam;
pub mod tiny_vit;
pub mod weights;
pub mod xfeat;

pub use device::DeviceChoice;
pub use error::{Result, VisionError};
