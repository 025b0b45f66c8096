//! Settings of the mask tracker (`tracker:` in the perception config).

use serde::{Deserialize, Serialize};

use crate::PerceptionError;

/// How the tracker follows, holds and gives up on a slot's mask. Pixel values are robot-frame
/// pixels at the frame's own resolution (the defaults suit 320×240 to 640×480).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrackerConfig {
    /// Largest motion per frame beyond the constant-velocity prediction, pixels. Cost grows with
    /// its square at the coarsest pyramid level only. Default 24.
    pub search_radius_px: f32,
    /// Once a slot is lost, the search radius around its last place is this many times
    /// `search_radius_px`. Default 3.
    pub lost_search_scale: f32,
    /// How long a target that is not seen (occluded) keeps its last mask as `held` before it is
    /// reported `lost`, seconds. Default 1.0.
    pub hold_s: f32,
    /// A template pixel matches the frame when the mean absolute RGB difference is below this
    /// (0–255); larger differences count as this much (a truncated, occlusion-robust cost).
    /// Default 28.
    pub match_tolerance: f32,
    /// While tracked, the target stays `tracked` when at least this fraction of its template
    /// pixels match at the best place; below it the target counts as occluded. Default 0.5.
    pub track_min_score: f32,
    /// A `held` or `lost` target is re-acquired when this fraction matches (hysteresis above
    /// `track_min_score`). Default 0.6.
    pub reacquire_min_score: f32,
    /// The appearance model (template and colour model) learns from a frame only when at least
    /// this fraction matches, so an occluder is not learnt. Default 0.7.
    pub update_min_score: f32,
    /// ... and only when less than this fraction matches: while the template still matches well
    /// it is kept, so that slow changes (scale, pose) add up against one reference instead of
    /// being lost between consecutive frames. 1 learns from every trusted frame. Default 0.9.
    pub refresh_below_score: f32,
    /// Weight of the new frame when the appearance model learns (1 = replace). Default 0.5.
    pub appearance_rate: f32,
    /// Relative scale step tried each frame (the object coming closer or moving away): scales
    /// `s · (1 + step/2)^k`, k = -2..=2, around the last one. 0 turns scale search off.
    /// Default 0.04.
    pub scale_step: f32,
    /// Template pixels compared at the finest level used; larger objects are matched one
    /// pyramid level up. Default 4000.
    pub max_template_px: u32,
    /// Snap the moved mask to the frame's segments around it (shape change). Default true.
    pub refine: bool,
    /// Felzenszwalb threshold of that segmentation, RGB units (larger → bigger segments).
    /// Default 200.
    pub refine_threshold: f32,
    /// Weight of the moved mask in the per-pixel vote of the snapping (0–1); the pixel's segment
    /// (the fraction of it inside the moved mask) and its colour (object vs background ring
    /// histograms) share the rest equally, and a vote ≥ ½ is inside. Above 0.5 the moved mask
    /// alone decides. Default 0.4.
    pub refine_motion_weight: f32,
    /// The snapped mask is kept only when its area is within this relative change of the moved
    /// mask's and overlaps it by IoU ≥ 0.6; otherwise the moved mask is used. Default 0.3.
    pub refine_max_area_change: f32,
    /// A promptable segmenter that re-segments the target each frame from its carried mask
    /// (SAM2-style, [`crate::segment::Segmenter::at_mask`]), e.g. `{backend: sim_sam}`. Its
    /// mask is taken when it overlaps the carried one by IoU ≥ `segmenter_min_iou` (a hand
    /// touching the object stays out of it) and its area is within a factor
    /// `1 + segmenter_max_area_change` of the grounding-time area times the tracked scale²
    /// (which bounds how far its errors compound over frames); otherwise the segment snapping
    /// above decides. Default none: the snapping only.
    pub segmenter: Option<crate::segment::SegmenterConfig>,
    /// Default 0.5.
    pub segmenter_min_iou: f32,
    /// Default 0.35.
    pub segmenter_max_area_change: f32,
    /// `p_t` is re-found within this many pixels of where the motion carries it, by matching the
    /// patch around it at grounding time. 0 only carries it. Default 2.
    pub point_search_px: u32,
    /// Radius of the patch around `p_t` that must be visible for `point_in_mask`, pixels.
    /// Default 4.
    pub point_patch_px: u32,
}

impl Default for TrackerConfig {
    fn default() -> Self {
        Self {
            search_radius_px: 24.0,
            lost_search_scale: 3.0,
            hold_s: 1.0,
            match_tolerance: 28.0,
            track_min_score: 0.5,
            reacquire_min_score: 0.6,
            update_min_score: 0.7,
            refresh_below_score: 0.9,
            appearance_rate: 0.5,
            scale_step: 0.04,
            max_template_px: 4000,
            refine: true,
            refine_threshold: 200.0,
            refine_motion_weight: 0.4,
            refine_max_area_change: 0.3,
            segmenter: None,
            segmenter_min_iou: 0.5,
            segmenter_max_area_change: 0.35,
            point_search_px: 2,
            point_patch_px: 4,
        }
    }
}

impl TrackerConfig {
    /// Checks ranges serde cannot.
    pub fn validate(&self) -> Result<(), PerceptionError> {
        let bad = |reason: String| Err(PerceptionError::Config(format!("tracker: {reason}")));
        let unit = |v: f32| (0.0..=1.0).contains(&v);
        if !(self.search_radius_px >= 1.0 && self.search_radius_px <= 512.0) {
            return bad(format!(
                "search_radius_px = {} must be in 1..=512",
                self.search_radius_px
            ));
        }
        if !(self.lost_search_scale >= 1.0 && self.lost_search_scale <= 16.0) {
            return bad(format!(
                "lost_search_scale = {} must be in 1..=16",
                self.lost_search_scale
            ));
        }
        if !(self.hold_s >= 0.0 && self.hold_s.is_finite()) {
            return bad(format!("hold_s = {} must be ≥ 0", self.hold_s));
        }
        if !(self.match_tolerance > 0.0 && self.match_tolerance <= 255.0) {
            return bad(format!(
                "match_tolerance = {} must be in (0, 255]",
                self.match_tolerance
            ));
        }
        for (name, v) in [
            ("track_min_score", self.track_min_score),
            ("reacquire_min_score", self.reacquire_min_score),
            ("update_min_score", self.update_min_score),
            ("refresh_below_score", self.refresh_below_score),
            ("refine_motion_weight", self.refine_motion_weight),
        ] {
            if !unit(v) {
                return bad(format!("{name} = {v} must be in [0, 1]"));
            }
        }
        if !(self.appearance_rate > 0.0 && self.appearance_rate <= 1.0) {
            return bad(format!(
                "appearance_rate = {} must be in (0, 1]",
                self.appearance_rate
            ));
        }
        if !(0.0..0.5).contains(&self.scale_step) {
            return bad(format!(
                "scale_step = {} must be in [0, 0.5)",
                self.scale_step
            ));
        }
        if self.max_template_px < 64 {
            return bad(format!(
                "max_template_px = {} must be ≥ 64",
                self.max_template_px
            ));
        }
        if !(self.refine_threshold > 0.0 && self.refine_max_area_change >= 0.0) {
            return bad("refine_threshold must be > 0 and refine_max_area_change ≥ 0".into());
        }
        if !((0.0..=1.0).contains(&self.segmenter_min_iou) && self.segmenter_max_area_change >= 0.0)
        {
            return bad(format!(
                "segmenter_min_iou = {} must be in [0, 1] and segmenter_max_area_change = {} ≥ 0",
                self.segmenter_min_iou, self.segmenter_max_area_change
            ));
        }
        if self.point_search_px > 16 || self.point_patch_px > 32 {
            return bad(format!(
                "point_search_px = {} must be ≤ 16 and point_patch_px = {} ≤ 32",
                self.point_search_px, self.point_patch_px
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use crate::PerceptionConfig;

    #[test]
    fn tracker_section_parses_and_checks_ranges() {
        let c = PerceptionConfig::from_yaml_str("tracker: { hold_s: 0.5, refine: false }").unwrap();
        assert_eq!(c.tracker.hold_s, 0.5);
        assert!(!c.tracker.refine);
        assert_eq!(c.tracker.search_radius_px, 24.0);
        c.validate().unwrap();
        let err = PerceptionConfig::from_yaml_str("tracker: { hold: 0.5 }").unwrap_err();
        assert!(err.to_string().contains("hold"), "{err}");
        let c = PerceptionConfig::from_yaml_str("tracker: { track_min_score: 1.5 }").unwrap();
        let err = c.validate().unwrap_err().to_string();
        assert!(err.contains("track_min_score"), "{err}");
    }
}
