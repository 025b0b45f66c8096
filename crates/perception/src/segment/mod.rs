//! Segmenters: a point prompt gives the masks around a point (the ego image at the gaze), the
//! automatic mode gives object-sized candidate masks (the robot image).
//!
//! Like SAM, a segmenter may answer with several granularities; the grounder compares them all.

mod cache;
mod graph;
mod labels;
mod sim_sam;

pub use cache::CachedSegmenter;
pub use graph::{GraphSegmenter, GraphSegmenterConfig};
pub use labels::LabelMap;
pub use sim_sam::{SimSamSegmenter, SimSamSegmenterConfig, resolve_model_dir};

use gaze2act_messages::PixelPoint;
use image::RgbImage;
use serde::{Deserialize, Serialize};

use crate::{Mask, PerceptionError};

/// A segmentation backend.
pub trait Segmenter: Send + Sync {
    /// Name for logs and errors, e.g. `graph`.
    fn name(&self) -> &str;

    /// Automatic mode: candidate object masks of the whole image, sized like the image.
    fn candidates(&self, image: &RgbImage) -> Result<Vec<Mask>, PerceptionError>;

    /// Whole objects only (standing on a table, the floor): the candidates compared first, and
    /// the scene layout's landmarks. Backends without that notion return their candidates.
    fn objects(&self, image: &RgbImage) -> Result<Vec<Mask>, PerceptionError> {
        self.candidates(image)
    }

    /// Both automatic outputs of one image, computed together where the backend can share work.
    fn automatic(&self, image: &RgbImage) -> Result<AutomaticMasks, PerceptionError> {
        Ok(AutomaticMasks {
            candidates: self.candidates(image)?,
            objects: self.objects(image)?,
        })
    }

    /// Point prompt: masks containing `point`, finest first, sized like the image.
    fn at_point(&self, image: &RgbImage, point: PixelPoint) -> Result<Vec<Mask>, PerceptionError>;

    /// Mask prompt, for tracking (SAM2-style): the object's mask in `image` given `prior`, its
    /// mask carried into this frame by the motion. `None` when the backend has no prompted
    /// mode (the tracker then snaps to its own segments).
    fn at_mask(&self, image: &RgbImage, prior: &Mask) -> Result<Option<Mask>, PerceptionError> {
        let _ = (image, prior);
        Ok(None)
    }
}

/// What automatic segmentation found in one image.
#[derive(Debug, Clone, Default)]
pub struct AutomaticMasks {
    /// Every candidate granularity ([`Segmenter::candidates`]).
    pub candidates: Vec<Mask>,
    /// Whole objects ([`Segmenter::objects`]).
    pub objects: Vec<Mask>,
}

/// Which segmenter to use (`segmenter:` in the perception config).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "backend", rename_all = "snake_case", deny_unknown_fields)]
pub enum SegmenterConfig {
    /// Graph-based (Felzenszwalb–Huttenlocher) segmentation at several thresholds (the default).
    Graph(GraphSegmenterConfig),
    /// SimSam, the project's promptable segmenter trained on its simulator (SAM's automatic
    /// mask generator for candidates, a zoomed click for point prompts).
    SimSam(SimSamSegmenterConfig),
}

impl Default for SegmenterConfig {
    fn default() -> Self {
        Self::Graph(GraphSegmenterConfig::default())
    }
}

impl SegmenterConfig {
    /// The `backend:` tag, e.g. `graph`.
    pub fn backend_name(&self) -> &'static str {
        match self {
            Self::Graph(_) => "graph",
            Self::SimSam(_) => "sim_sam",
        }
    }

    pub fn build(&self) -> Result<Box<dyn Segmenter>, PerceptionError> {
        match self {
            Self::Graph(c) => Ok(Box::new(GraphSegmenter::new(c.clone())?)),
            Self::SimSam(c) => Ok(Box::new(SimSamSegmenter::new(c)?)),
        }
    }

    /// What makes two segmenters answer alike, for [`CachedSegmenter`]: this configuration and,
    /// for a trained model, the size and modification time of each of its files (a retrained
    /// model is another segmenter).
    pub fn identity(&self) -> String {
        let mut id = serde_yaml::to_string(self).unwrap_or_default();
        if let Self::SimSam(c) = self
            && let Ok(dir) = resolve_model_dir(&c.model)
            && let Ok(entries) = std::fs::read_dir(&dir)
        {
            let mut files: Vec<String> = entries
                .flatten()
                .filter_map(|e| {
                    let meta = e.metadata().ok()?;
                    let modified = meta.modified().ok()?;
                    Some(format!("{:?} {} {modified:?}", e.file_name(), meta.len()))
                })
                .collect();
            files.sort();
            id.push_str(&files.join("\n"));
        }
        id
    }
}
