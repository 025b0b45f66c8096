//! Grounding settings (`grounding:` in the perception config). Every key has a default.

use serde::{Deserialize, Serialize};

use super::correspond::CorrespondenceConfig;
use crate::features::FeaturesConfig;
use crate::matching::MatcherConfig;
use crate::segment::SegmenterConfig;

/// How ego gaze is grounded in the robot view.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GroundingConfig {
    /// Dense feature backend φ.
    pub features: FeaturesConfig,
    /// Segmentation backend (point prompt on the ego image, automatic on the robot image).
    pub segmenter: SegmenterConfig,
    /// Another backend for the robot image only (its candidates, the region at a transferred
    /// point); `segmenter` then serves the ego image alone. Default none: one for both. A
    /// model whose masks are better in the robot's close view need not be trusted with the
    /// wearer's wide one (docs/ARCHITECTURE.md, Grounding).
    pub robot_segmenter: Option<SegmenterConfig>,
    /// After scene matching, the chosen object's mask is asked again of this backend, clicked
    /// at the grounded point; of its answers, the one that looks most like the gazed ego object
    /// replaces the mask where it looks more alike than the chosen candidate did and holds at
    /// least `refine_min_cover` of it. For candidates the automatic mode cut short (a bowl in
    /// halves, a cup behind the fingers). Default none.
    pub refine_segmenter: Option<SegmenterConfig>,
    /// The share of the chosen mask a refined answer must hold. An answer inside the chosen
    /// object (a cup's white rim alone) can look more like the gazed object than the whole
    /// does, so refinement only completes a mask, never cuts it. Default 0.8.
    pub refine_min_cover: f32,
    /// Sparse matcher between the views (`none`, `xfeat`, `lightglue-aliked`). Default none.
    pub matcher: MatcherConfig,
    /// How the sparse matches are used (only with a matcher).
    pub correspondence: CorrespondenceConfig,
    /// The ego reference region is zoomed so the reference mask spans about this many feature
    /// cells across (objects far from the wearer are small in a 110° view). Default 10.
    pub ego_cells_across: f32,
    /// Cells less covered than this by a mask don't count toward its mean feature. Default 0.5.
    pub min_cell_coverage: f32,
    /// Fine matching neighbourhood radius R: the ego reference is the mean of (2R+1)² cells
    /// around the gaze cell. Default 1.
    pub fine_radius: u32,
    /// Refine the fine match to pixel precision by zero-mean normalised cross-correlation of the
    /// image patch around the gaze (only accepted where the views look alike). Default true.
    pub refine_pixels: bool,
    /// Minimum ZNCC for the pixel refinement (and the patch tie-break) to be accepted.
    /// Default 0.7.
    pub refine_min_zncc: f32,
    /// A gaze patch found anywhere in the robot image with at least this ZNCC, and unique
    /// (the next peak `pin_distinct` lower), restricts the candidates to those containing it.
    /// Default 0.7.
    pub pin_min_zncc: f32,
    /// See `pin_min_zncc`. Default 0.05.
    pub pin_distinct: f32,
    /// The patch tie-break decides between look-alikes when the best one's ZNCC beats the
    /// runner-up's by this much. Default 0.15.
    pub patch_decisive: f32,
    /// Best cosine below this → ambiguous (nothing in the robot view looks like the gazed
    /// object). Default 0.5.
    pub min_score: f32,
    /// Margin to the runner-up below this → ambiguous, unless the layout breaks the tie.
    /// Default 0.02.
    pub ambiguous_margin: f32,
    /// Candidates within this margin of the best are look-alikes: the layout decides among them.
    /// Default 0.05.
    pub twin_margin: f32,
    /// Candidates overlapping the winner by IoU above this (or lying mostly inside each other)
    /// are the same object at another granularity, not runners-up. Default 0.3.
    pub same_object_iou: f32,
    /// The scene-layout tie-break for look-alikes.
    pub layout: LayoutConfig,
    /// Scene matching of whole objects (tried first; point-prompt matching is the fallback).
    pub scene: SceneConfig,
    /// Threads one grounding may use: with 2 or more, the robot view and the ego objects are
    /// computed at once. 1 keeps grounding on the caller's thread. Default 2.
    pub threads: usize,
}

impl Default for GroundingConfig {
    fn default() -> Self {
        Self {
            features: FeaturesConfig::default(),
            segmenter: SegmenterConfig::default(),
            robot_segmenter: None,
            refine_segmenter: None,
            refine_min_cover: 0.8,
            matcher: MatcherConfig::default(),
            correspondence: CorrespondenceConfig::default(),
            ego_cells_across: 10.0,
            min_cell_coverage: 0.5,
            fine_radius: 1,
            refine_pixels: true,
            refine_min_zncc: 0.7,
            patch_decisive: 0.15,
            pin_min_zncc: 0.7,
            pin_distinct: 0.05,
            min_score: 0.5,
            ambiguous_margin: 0.02,
            twin_margin: 0.05,
            same_object_iou: 0.3,
            layout: LayoutConfig::default(),
            scene: SceneConfig::default(),
            threads: 2,
        }
    }
}

/// The layout tie-break: objects matched confidently between the views (anchors) fix a
/// view-to-view transform; the look-alike nearest to where it sends the gazed object wins.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LayoutConfig {
    /// Turn the tie-break off (look-alikes are then reported ambiguous). Default true.
    pub enabled: bool,
    /// Anchors are sought in an ego window this many times the gazed object's size (at least
    /// 128 px). Default 8.
    pub context_sides: u32,
    /// Ego objects at least this similar to the gazed one are its look-alikes (assigned to the
    /// robot look-alikes by the layout, never used as anchors). Default 0.9.
    pub twin_min_cosine: f32,
    /// An anchor's match needs at least this cosine. Default 0.8.
    pub anchor_min_score: f32,
    /// … and this margin to its own runner-up. Default 0.04.
    pub anchor_margin: f32,
    /// An anchor's size may change between the views by at most this factor more (or less)
    /// than the gazed object's did. Default 3.
    pub max_scale_change: f32,
    /// Fewest points (anchors plus assigned look-alikes) a layout fit needs. Default 3.
    pub min_anchors: usize,
    /// Residuals are truncated at this fraction of the robot image diagonal (a wrong anchor
    /// costs at most that much). Default 0.06.
    pub inlier_frac: f32,
    /// The best assignment's fitting cost must be at most this fraction of the best cost that
    /// assigns the gazed object elsewhere. Default 0.6.
    pub decisive_ratio: f32,
}

impl Default for LayoutConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            context_sides: 8,
            twin_min_cosine: 0.9,
            anchor_min_score: 0.8,
            anchor_margin: 0.04,
            max_scale_change: 3.0,
            min_anchors: 3,
            inlier_frac: 0.06,
            decisive_ratio: 0.6,
        }
    }
}

/// Scene matching: whole objects in both views, the gazed one matched with the others as
/// context (see `grounding::scene`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SceneConfig {
    /// Turn scene matching off (point-prompt matching only). Default true.
    pub enabled: bool,
    /// The ego window segmented for objects, as a fraction of the ego image's longer side,
    /// centred on the gaze. Default 0.5.
    pub ego_window_frac: f32,
    /// Each ego object's neighbourhood is zoomed so the object spans about this many feature
    /// cells. Default 6 (its mean feature is what counts; 10 matched no better and cost twice
    /// the time).
    pub ego_cells_across: f32,
    /// Most ego objects described: the one at the gaze and those nearest it. Default 10.
    pub max_ego_objects: usize,
    /// A gaze this close (ego pixels) to an object's outline still selects it. Default 4.
    pub gaze_slack_px: f32,
    /// The point prompt's answer at the gaze stands for the gazed object also when the whole
    /// objects holding the gaze are more than this many times its area (a fruit merged with
    /// the plate it touches). 0 keeps it for when no whole object holds the gaze. Default 0.
    pub click_merge_ratio: f32,
    /// Weight of the colour histogram against the feature cosine in object similarity.
    /// Default 0.5.
    pub colour_weight: f32,
    /// Colour histograms see every object at this size (longer side, pixels): a pattern that
    /// the far view blurs is blurred in the near one too. Default 16.
    pub colour_side_px: u32,
    /// Robot objects within this similarity of the best are hypotheses. Default 0.5: a twin
    /// seen from the other side (its handle, its lid hidden) can look much less like the gazed
    /// one than its sibling does, and only the context can tell.
    pub hypothesis_margin: f32,
    /// Most hypotheses scored. Default 10.
    pub max_hypotheses: usize,
    /// A context object's match needs at least this similarity, and contributes what it has
    /// above it. Default 0.6.
    pub min_context_similarity: f32,
    /// A context match must be within this of the ego object's best match and of the robot
    /// object's best ego match (mutual near-best). Default 0.2.
    pub context_margin: f32,
    /// Most robot matches tried per context object. Default 3.
    pub matches_per_object: usize,
    /// Most context objects. Default 7.
    pub max_context_objects: usize,
    /// Score lost per triangle whose orientation a match flips. Default 0.5.
    pub orientation_penalty: f32,
    /// With four or more matched pairs, one affine map must explain them: each pair's residual
    /// is measured in units of this fraction of the robot image diagonal (capped at 1)…
    /// Default 0.1.
    pub metric_tol_frac: f32,
    /// … and the sum costs this much score. 0 (the default) turns the check off: the robot's
    /// hands, held above the table, are anchors no planar map explains, and on the object-level
    /// suite the check lost as many cases as it won.
    pub metric_weight: f32,
    /// Triangles smaller than this many times the gazed object's area (in each view) are too
    /// flat for their orientation to count. Default 1.
    pub min_triangle: f32,
    /// Weight of the gazed object's own appearance in a hypothesis's score. Default 4.
    pub appearance_weight: f32,
    /// How the other objects vouch for a hypothesis: `homography` (the default), the plane
    /// homography through the hypothesis that the most of them fit (affine maps when no
    /// hypothesis has the three context objects a homography needs); `transfer`, affine maps
    /// only; `orientation`, the matching of them that flips the fewest triangles.
    pub context: ContextModel,
    /// `homography` and `transfer`: a mapped ego object lands on a robot object within this fraction of the robot
    /// image diagonal (centroids stand above the table, so they do not map exactly). Default 0.06.
    pub transfer_tol_frac: f32,
    /// `homography` and `transfer`: score for each object landing on a look-alike, on top of its similarity above
    /// `min_context_similarity`. Default 0.1.
    pub transfer_inlier_gain: f32,
    /// `homography` and `transfer`: robot pixels per ego pixel a map may have. Default [0.3, 15].
    pub transfer_scale: [f32; 2],
    /// `homography` and `transfer`: largest ratio of a map's two stretches (the wearer's grazing view of the
    /// table foreshortens it). Default 4.
    pub transfer_max_anisotropy: f32,
    /// `homography` and `transfer`: an object fits a map only if its robot area is within this
    /// factor of its ego area times the map's area scale there (a fruit does not land on a floor
    /// tile); 0 turns the check off. Default 0.
    pub transfer_area_ratio: f32,
    /// Where both frames carry their camera's geometry (intrinsics and gravity): context maps
    /// are similarities of the table plane seen from above (`ground_plane.rs`), two object
    /// pairs fixing one, instead of `context`'s maps of pixels. Default true.
    pub ground_plane: bool,
    /// `ground_plane`: the ego camera's height above the table over the robot camera's that a
    /// map may have. Default [0.25, 4].
    pub ground_scale: [f32; 2],
    /// `ground_plane`: objects standing farther from a camera than this many times its height
    /// above the table take no part (they are placed poorly, and the floor beyond the table
    /// would pass for more of it). Default 2.5.
    pub ground_max_distance: f32,
    /// `appearance_weight` where the context is on the table plane: two pairs fix its map and
    /// four or five agree, so the context deserves more say than a homography of pixels'.
    /// Default 2.
    pub ground_appearance_weight: f32,
    /// `ground_plane`: a context pair fits a plane map only if the robot object's footprint is
    /// within this factor of the width the map gives the ego object's (objects keep their
    /// width across views; a partly hidden one looks narrower). 0 turns the check off.
    pub ground_width_ratio: f32,
    /// The robot's own arms: robot objects reaching the frame's bottom edge, and those touching
    /// them that look at least this alike (colour and feature, like `colour_weight`), are
    /// neither hypotheses nor context. 0 turns it off. Default 0.
    pub own_body_similarity: f32,
    /// Objects at least this elongated (sqrt of the ratio of their second moments) in both views
    /// get `p_t` by the gaze's position along their axis (hammer head, neck, handle) instead of
    /// feature matching. 0 turns it off. Default 2.5.
    pub axis_min_elongation: f32,
    /// Hypothesis margin under which the answer is ambiguous. Default 0.05.
    pub ambiguous_margin: f32,
}

/// How scene context scores a hypothesis (`scene.context`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ContextModel {
    /// An affine view-to-view map through the hypothesis, fitted to the other objects.
    Transfer,
    /// A plane homography through the hypothesis, fitted to the other objects.
    Homography,
    /// Triangle orientations kept by a matching of the other objects.
    Orientation,
}

impl Default for SceneConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            ego_window_frac: 0.5,
            ego_cells_across: 6.0,
            max_ego_objects: 10,
            gaze_slack_px: 4.0,
            click_merge_ratio: 0.0,
            colour_weight: 0.5,
            colour_side_px: 16,
            hypothesis_margin: 0.5,
            max_hypotheses: 10,
            min_context_similarity: 0.6,
            context_margin: 0.2,
            matches_per_object: 3,
            max_context_objects: 7,
            orientation_penalty: 0.5,
            metric_tol_frac: 0.1,
            metric_weight: 0.0,
            min_triangle: 1.0,
            appearance_weight: 4.0,
            context: ContextModel::Homography,
            transfer_tol_frac: 0.06,
            transfer_inlier_gain: 0.1,
            transfer_scale: [0.3, 15.0],
            transfer_max_anisotropy: 4.0,
            transfer_area_ratio: 0.0,
            ground_plane: true,
            ground_scale: [0.25, 4.0],
            ground_max_distance: 2.5,
            ground_appearance_weight: 2.0,
            ground_width_ratio: 1.6,
            own_body_similarity: 0.0,
            ambiguous_margin: 0.05,
            axis_min_elongation: 2.5,
        }
    }
}
