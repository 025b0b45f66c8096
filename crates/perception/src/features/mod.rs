//! Dense patch features φ(image): a grid of cells, each a D-dim descriptor, compared by cosine.
//!
//! The paper uses DINOv3 ViT-L/16 tokens from five layers, each L2-normalised and then averaged.
//! A backend here does the same with whatever "layers" it has (the built-in one: descriptor scales)
//! and returns one [`FeatureMap`] per image, in a batch, so a tensor backend can run them at once.

mod colour;
mod handcrafted;
mod lab;
mod learned;
mod map;

pub use colour::{colour_histogram, histogram_similarity};
pub use handcrafted::{HandcraftedConfig, HandcraftedFeatures};
pub use lab::srgb_to_lab;
pub use learned::{
    DinoModel, Dinov3Features, Dinov3FeaturesConfig, XfeatFeatures, XfeatFeaturesConfig,
};
mod region;

pub use map::{FeatureMap, cosine};
pub use region::extract_region;

use image::RgbImage;
use serde::{Deserialize, Serialize};

use crate::PerceptionError;

/// A dense feature extractor.
pub trait FeatureExtractor: Send + Sync {
    /// Name for logs and errors, e.g. `handcrafted`.
    fn name(&self) -> &str;

    /// Cell side in pixels of the image as the backend sees it (16 for ViT-L/16). Callers that
    /// zoom into a region use it to pick the zoom.
    fn patch_px(&self) -> u32;

    /// One feature map per image. Maps are in the input image's pixel coordinates (a backend that
    /// resizes to its input resolution scales `cell_px` accordingly).
    fn extract(&self, images: &[&RgbImage]) -> Result<Vec<FeatureMap>, PerceptionError>;
}

/// Which feature backend to use (`features:` in the perception config).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "backend", rename_all = "snake_case", deny_unknown_fields)]
pub enum FeaturesConfig {
    /// Weight-free colour + gradient descriptors (the default).
    Handcrafted(HandcraftedConfig),
    /// DINOv3 ViT patch tokens (the paper's φ), from the user's weights.
    Dinov3(Dinov3FeaturesConfig),
    /// XFeat's dense 64-d descriptors (weights from the project's setup).
    Xfeat(XfeatFeaturesConfig),
}

impl Default for FeaturesConfig {
    fn default() -> Self {
        Self::Handcrafted(HandcraftedConfig::default())
    }
}

impl FeaturesConfig {
    /// Builds the configured backend.
    pub fn build(&self) -> Result<Box<dyn FeatureExtractor>, PerceptionError> {
        match self {
            Self::Handcrafted(c) => Ok(Box::new(HandcraftedFeatures::new(c.clone())?)),
            Self::Dinov3(c) => Ok(Box::new(Dinov3Features::new(c)?)),
            Self::Xfeat(c) => Ok(Box::new(XfeatFeatures::new(c)?)),
        }
    }
}
