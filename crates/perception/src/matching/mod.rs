//! Correspondences between the ego and robot images: sparse learned matches with a confidence
//! each (see `docs/ARCHITECTURE.md`, "Grounding"). The grounder fits view-to-view transforms to
//! them and scores robot candidates by the support they get.
//!
//! A backend prepares each image once ([`Matcher::prepare`]: keypoints and descriptors), so a
//! node can keep the latest robot frame's features ready and a trigger pays only for the ego
//! side and the matching ([`Matcher::correspond`]).

mod learned;

pub use learned::{LearnedMatcher, LearnedMatcherConfig};

use std::any::Any;

use gaze2act_messages::PixelPoint;
use image::RgbImage;
use serde::{Deserialize, Serialize};

use crate::PerceptionError;

/// One ego ↔ robot match, in each image's own pixels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Correspondence {
    pub ego: PixelPoint,
    pub robot: PixelPoint,
    /// The backend's match probability, in (0, 1].
    pub confidence: f32,
}

/// One image's features, as a backend prepared them (opaque to the grounder).
pub struct PreparedImage {
    pub width: u32,
    pub height: u32,
    /// Keypoints found (for logs).
    pub keypoints: usize,
    pub(crate) inner: Box<dyn Any + Send + Sync>,
}

impl std::fmt::Debug for PreparedImage {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "PreparedImage({}×{}, {} keypoints)",
            self.width, self.height, self.keypoints
        )
    }
}

/// How much of an image a backend describes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Detail {
    /// The configured resolution and keypoint count.
    Full,
    /// Half the resolution and a quarter of the keypoints: enough to tell which rotation the
    /// views are at, at a fraction of the cost.
    Coarse,
}

/// A sparse matcher.
pub trait Matcher: Send + Sync {
    /// Name for logs and errors, e.g. `xfeat`.
    fn name(&self) -> &str;

    /// Keypoints and descriptors of one image.
    fn prepare(&self, image: &RgbImage, detail: Detail) -> Result<PreparedImage, PerceptionError>;

    /// Matches between a prepared ego image and a prepared robot image (any detail of each).
    fn correspond(
        &self,
        ego: &PreparedImage,
        robot: &PreparedImage,
    ) -> Result<Vec<Correspondence>, PerceptionError>;

    /// Matches below this confidence are not used. The backend sets the scale.
    fn min_confidence(&self) -> f32;
}

/// Which matcher to use (`matcher:` in the grounding config).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(tag = "backend", rename_all = "kebab-case", deny_unknown_fields)]
pub enum MatcherConfig {
    /// No sparse matches: appearance and scene layout only (the weight-free fallback).
    #[default]
    None,
    /// XFeat keypoints and descriptors matched by LighterGlue.
    Xfeat(LearnedMatcherConfig),
    /// ALIKED keypoints and descriptors matched by LightGlue.
    LightglueAliked(LearnedMatcherConfig),
}

impl MatcherConfig {
    /// Builds the backend, loading its weights; `None` for `none`. A missing weights file is
    /// one error here, at start, naming where it was looked for.
    pub fn build(&self) -> Result<Option<Box<dyn Matcher>>, PerceptionError> {
        Ok(match self {
            Self::None => None,
            Self::Xfeat(c) => Some(Box::new(LearnedMatcher::xfeat(c)?)),
            Self::LightglueAliked(c) => Some(Box::new(LearnedMatcher::aliked(c)?)),
        })
    }
}
