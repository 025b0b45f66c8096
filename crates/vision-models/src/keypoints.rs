//! Sparse features of one image, as every keypoint detector here returns them ([`crate::xfeat`],
//! [`crate::aliked`]) and [`crate::lightglue`] matches them.

use tch::Tensor;

use crate::lightglue::KeypointSet;

/// Keypoints, scores and descriptors of one image, in that image's pixels.
#[derive(Debug)]
pub struct Features {
    /// `[N, 2]` float (x, y), pixel coordinates of the input image (pixel centres at integers).
    pub keypoints: Tensor,
    /// `[N]` scores (XFeat: detection × reliability, descending; ALIKED: detection, in `[0, 1]`).
    pub scores: Tensor,
    /// `[N, dim]` L2-normalised descriptors (XFeat 64; ALIKED 64 for T16, else 128).
    pub descriptors: Tensor,
    /// `(width, height)` of the input image.
    pub image_size: (i64, i64),
}

impl Features {
    /// The set LightGlue matches.
    pub fn as_set(&self) -> KeypointSet<'_> {
        KeypointSet {
            keypoints: &self.keypoints,
            descriptors: &self.descriptors,
            image_size: self.image_size,
        }
    }
}
