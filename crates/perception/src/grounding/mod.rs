//! Cross-view gaze grounding (paper §3.2): from a gaze point in the ego image to a mask `m_t` and
//! a point `p_t` in the robot image.
//!
//! 1. **Coarse**: point-prompted segmentation of the ego image at the gaze gives reference masks
//!    (several granularities); automatic segmentation of the robot image gives candidates. Masked
//!    mean features, cosine similarity, argmax → `m_t`, with its margin to the runner-up.
//! 2. **Look-alikes**: when several candidates score within `twin_margin` of the best, the scene
//!    layout decides ([`layout`]): objects matched confidently in both views fix a view-to-view
//!    transform, and the look-alike nearest to where it sends the gazed object wins.
//! 3. **Fine**: the mean feature of the (2R+1)² cells around the gaze cell, matched against the
//!    robot cells inside `m_t` → `p_t`, refined to sub-cell and, where the views look alike,
//!    pixel precision.

mod axis;
mod body;
mod coarse;
mod config;
mod correspond;
mod fine;
mod ground_plane;
mod layout;
mod scene;
mod transfer;

pub use config::{ContextModel, GroundingConfig, LayoutConfig, SceneConfig};
pub use correspond::{CorrespondenceConfig, Transferred, ViewMatches};
pub use ground_plane::Cameras;
pub use layout::TieBreak;

use gaze2act_messages::{PixelBox, PixelPoint};
use image::RgbImage;

use crate::features::{FeatureExtractor, FeatureMap};
use crate::matching::{Detail, Matcher, PreparedImage};
use crate::segment::{Segmenter, SegmenterConfig};
use crate::{Mask, PerceptionError};

/// The grounding stage: backends plus settings.
pub struct Grounder {
    config: GroundingConfig,
    features: Box<dyn FeatureExtractor>,
    segmenter: Box<dyn Segmenter>,
    /// The robot image's own segmenter (`robot_segmenter:`), when configured.
    robot_segmenter: Option<Box<dyn Segmenter>>,
    /// Re-segments the chosen object (`refine_segmenter:`), when configured.
    refine_segmenter: Option<Box<dyn Segmenter>>,
    /// Sparse matches between the views (`matcher:`), when configured.
    matcher: Option<Box<dyn Matcher>>,
    /// The ego rotation of the last trusted view map (`u32::MAX`: none yet), tried first next
    /// time: the operator rarely moves between triggers.
    last_rotation: std::sync::atomic::AtomicU32,
}

/// A robot-view candidate with what matching needs of it.
#[derive(Debug, Clone)]
pub struct Candidate {
    pub mask: Mask,
    /// Masked mean feature ([`RobotView::feature`]): computed up front for whole objects, on
    /// first use for the rest (only the point-prompt fallback compares them).
    feature: std::sync::OnceLock<Vec<f32>>,
    pub centroid: PixelPoint,
    pub area: usize,
    /// A whole object standing on a surface ([`crate::segment::Segmenter::objects`]).
    pub object: bool,
    /// Colour histogram (objects only: scene matching compares them).
    pub colour: Option<Vec<f32>>,
}

/// A robot frame prepared for grounding: features and candidates, computed once per frame.
#[derive(Debug, Clone)]
pub struct RobotView {
    pub width: u32,
    pub height: u32,
    /// Luma, for patch correlation.
    pub gray: image::GrayImage,
    pub features: FeatureMap,
    pub candidates: Vec<Candidate>,
    /// Cells a mask must cover this much to count in its mean feature.
    min_cell_coverage: f32,
    /// Per candidate: not inside a larger one ([`RobotView::maximal`]), on first use.
    maximal: std::sync::OnceLock<Vec<bool>>,
    /// Every candidate granularity is here, not only the whole objects.
    complete: bool,
}

/// Which robot candidates a view describes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Candidates {
    All,
    Objects,
}

/// A gaze point must lie on the ego image.
fn check_gaze(ego: &RgbImage, gaze: PixelPoint) -> Result<(), PerceptionError> {
    if gaze.pixel_in(ego.width(), ego.height()).is_none() {
        return Err(PerceptionError::GazeOutside {
            u: gaze.u,
            v: gaze.v,
            width: ego.width(),
            height: ego.height(),
        });
    }
    Ok(())
}

impl RobotView {
    /// Candidate `i`'s masked mean feature (empty when it covers no cell well enough: it then
    /// matches nothing).
    pub fn feature(&self, i: usize) -> &[f32] {
        let c = &self.candidates[i];
        c.feature.get_or_init(|| {
            self.features
                .masked_mean(&c.mask, self.min_cell_coverage)
                .unwrap_or_default()
        })
    }

    /// Whether candidate `i` is a whole object rather than one of a larger candidate's parts
    /// (not 90% inside one that is 1.2× its size).
    pub fn maximal(&self, i: usize) -> bool {
        self.maximal.get_or_init(|| {
            let c = &self.candidates;
            let boxes: Vec<Option<PixelBox>> = c.iter().map(|c| c.mask.bbox()).collect();
            (0..c.len())
                .map(|i| {
                    let Some(bi) = boxes[i] else { return true };
                    !c.iter().enumerate().any(|(j, d)| {
                        // Cheap box test first: most of `i` must lie in `j`'s box.
                        let Some(bj) = boxes[j] else { return false };
                        let (w, h) = (
                            bi.x1.min(bj.x1).saturating_sub(bi.x0.max(bj.x0)),
                            bi.y1.min(bj.y1).saturating_sub(bi.y0.max(bj.y0)),
                        );
                        j != i
                            && d.area as f32 > 1.2 * c[i].area as f32
                            && (w * h) as f32 >= 0.9 * c[i].area as f32
                            && c[i].mask.intersection(&d.mask) as f32 > 0.9 * c[i].area as f32
                    })
                })
                .collect()
        })[i]
    }
}

/// What grounding by matches needs of a robot frame, computed between triggers
/// ([`Grounder::prepare_matches`]): the matcher's features and the frame's whole objects (the
/// regions a carried gaze point selects from).
pub struct PreparedMatches {
    pub image: PreparedImage,
    objects: Vec<Mask>,
}

impl PreparedMatches {
    /// Frame size it was prepared for.
    pub fn dimensions(&self) -> (u32, u32) {
        (self.image.width, self.image.height)
    }
}

/// The grounded target in the robot view.
#[derive(Debug, Clone)]
pub struct Grounding {
    /// `m_t`, sized like the robot image.
    pub mask: Mask,
    pub bbox: PixelBox,
    /// `p_t` in robot-image pixels.
    pub point: PixelPoint,
    pub point_in_mask: bool,
    /// Cosine similarity of the chosen candidate to the ego reference.
    pub score: f32,
    /// Score minus the best non-overlapping runner-up's (1 when there is none).
    pub margin: f32,
    /// No clear winner: the mask is a best guess and must not be acted on.
    pub ambiguous: bool,
    /// Why it is ambiguous, for the log.
    pub reason: Option<String>,
    /// How look-alikes were told apart, if they had to be.
    pub tie_break: TieBreak,
    /// The ego reference mask `M_ref`, sized like the ego image.
    pub reference: Mask,
    /// How many candidates the robot view offered.
    pub candidates: usize,
    /// What the sparse matches said, when a matcher is configured.
    pub correspondence: Option<CorrespondenceSummary>,
}

/// The sparse matches of one grounding, for the log and the message metadata.
#[derive(Debug, Clone, PartialEq)]
pub struct CorrespondenceSummary {
    /// Ego rotation (degrees) under which the views matched best.
    pub rotation_deg: u32,
    pub matches: usize,
    /// Matches one view-to-view homography explains.
    pub inliers: usize,
    /// The map was trusted (enough inliers, a large enough share).
    pub reliable: bool,
    /// The gaze carried into the robot view, when the map was trusted.
    pub transferred: Option<PixelPoint>,
    /// Inliers of the local map that carried it (0: the global homography).
    pub local_matches: usize,
    /// Inliers whose ego end is on the gazed object and robot end on the chosen candidate.
    pub support: usize,
}

impl Grounder {
    pub fn new(config: GroundingConfig) -> Result<Self, PerceptionError> {
        let check = |ok: bool, what: &str| {
            if ok {
                Ok(())
            } else {
                Err(PerceptionError::Config(format!("grounding: {what}")))
            }
        };
        check(
            config.ego_cells_across.is_finite() && config.ego_cells_across >= 2.0,
            "ego_cells_across must be ≥ 2",
        )?;
        check(
            (0.0..=1.0).contains(&config.min_cell_coverage),
            "min_cell_coverage must be in [0, 1]",
        )?;
        check(config.fine_radius <= 8, "fine_radius must be ≤ 8")?;
        check(
            (0.0..=1.0).contains(&config.refine_min_cover),
            "refine_min_cover must be in [0, 1]",
        )?;
        check(
            config.ambiguous_margin >= 0.0 && config.twin_margin >= config.ambiguous_margin,
            "need 0 ≤ ambiguous_margin ≤ twin_margin",
        )?;
        let [lo, hi] = config.scene.ground_scale;
        check(
            lo > 0.0 && lo <= hi && hi.is_finite(),
            "scene.ground_scale must be [low, high] with 0 < low ≤ high",
        )?;
        check(
            config.scene.ground_max_distance > 0.0,
            "scene.ground_max_distance must be > 0 (camera heights)",
        )?;
        let ratio = config.scene.ground_width_ratio;
        check(
            ratio == 0.0 || ratio >= 1.0,
            "scene.ground_width_ratio must be 0 (off) or at least 1",
        )?;
        config.correspondence.validate()?;
        let features = config.features.build()?;
        let segmenter = config.segmenter.build()?;
        let robot_segmenter = config
            .robot_segmenter
            .as_ref()
            .map(SegmenterConfig::build)
            .transpose()?;
        let refine_segmenter = config
            .refine_segmenter
            .as_ref()
            .map(SegmenterConfig::build)
            .transpose()?;
        let matcher = config.matcher.build()?;
        Ok(Self {
            config,
            features,
            segmenter,
            robot_segmenter,
            refine_segmenter,
            matcher,
            last_rotation: std::sync::atomic::AtomicU32::new(u32::MAX),
        })
    }

    pub fn config(&self) -> &GroundingConfig {
        &self.config
    }

    /// This grounder with its segmenter's answers kept under `dir` and reused by later runs
    /// ([`crate::segment::CachedSegmenter`]): parameter sweeps over the same cases.
    pub fn with_segment_cache(self, dir: &std::path::Path) -> Result<Self, PerceptionError> {
        let cached = |segmenter, config: &SegmenterConfig| -> Result<Box<dyn Segmenter>, _> {
            Ok(Box::new(crate::segment::CachedSegmenter::new(
                segmenter,
                dir,
                config.identity(),
            )?))
        };
        let optional =
            |segmenter: Option<Box<dyn Segmenter>>, config: &Option<SegmenterConfig>| match (
                segmenter, config,
            ) {
                (Some(s), Some(config)) => cached(s, config).map(Some),
                _ => Ok(None),
            };
        Ok(Self {
            segmenter: cached(self.segmenter, &self.config.segmenter)?,
            robot_segmenter: optional(self.robot_segmenter, &self.config.robot_segmenter)?,
            refine_segmenter: optional(self.refine_segmenter, &self.config.refine_segmenter)?,
            ..self
        })
    }

    /// A grounder whose segmenter is `segmenter` rather than the configured one (tests script
    /// what the segmenter answers).
    #[cfg(test)]
    pub(crate) fn with_segmenter(
        config: GroundingConfig,
        segmenter: Box<dyn Segmenter>,
    ) -> Result<Self, PerceptionError> {
        Ok(Self {
            segmenter,
            ..Self::new(config)?
        })
    }

    /// This grounder with `segmenter` as its `robot_segmenter` (tests script its answers).
    #[cfg(test)]
    pub(crate) fn with_robot_segmenter(self, segmenter: Box<dyn Segmenter>) -> Self {
        Self {
            robot_segmenter: Some(segmenter),
            ..self
        }
    }

    /// This grounder with `segmenter` as its `refine_segmenter` (tests script its answers).
    #[cfg(test)]
    pub(crate) fn with_refine_segmenter(self, segmenter: Box<dyn Segmenter>) -> Self {
        Self {
            refine_segmenter: Some(segmenter),
            ..self
        }
    }

    /// Features and candidates of a robot frame (reusable for several gaze points).
    pub fn prepare_robot(&self, robot: &RgbImage) -> Result<RobotView, PerceptionError> {
        self.describe_robot(robot, image::imageops::grayscale(robot), Candidates::All)
    }

    /// [`Self::prepare_robot`], with every candidate granularity or only the whole objects
    /// (what scene matching needs; the point-prompt fallback needs them all); `gray` is the
    /// robot image's luma.
    fn describe_robot(
        &self,
        robot: &RgbImage,
        gray: image::GrayImage,
        which: Candidates,
    ) -> Result<RobotView, PerceptionError> {
        non_empty("robot", robot)?;
        let started = std::time::Instant::now();
        let features =
            self.features
                .extract(&[robot])?
                .pop()
                .ok_or_else(|| PerceptionError::Backend {
                    backend: self.features.name().to_owned(),
                    reason: "returned no feature map".into(),
                })?;
        let t_features = started.elapsed();
        let masks = match which {
            Candidates::All => self.robot_segmenter().automatic(robot)?,
            Candidates::Objects => crate::segment::AutomaticMasks {
                candidates: Vec::new(),
                objects: self.robot_segmenter().objects(robot)?,
            },
        };
        let t_segment = started.elapsed();
        // Whole objects are what scene matching compares, so they are described now (and
        // dropped when no cell describes them); the other candidates on first use.
        let candidates: Vec<Candidate> = masks
            .objects
            .into_iter()
            .map(|m| (m, true))
            .chain(masks.candidates.into_iter().map(|m| (m, false)))
            .filter_map(|(mask, object)| {
                let centroid = mask.centroid()?;
                let feature = std::sync::OnceLock::new();
                let mut colour = None;
                if object {
                    feature
                        .set(features.masked_mean(&mask, self.config.min_cell_coverage)?)
                        .expect("a new cell is empty");
                    colour = crate::features::colour_histogram(
                        robot,
                        &mask,
                        self.config.scene.colour_side_px,
                    );
                }
                Some(Candidate {
                    area: mask.area(),
                    mask,
                    feature,
                    centroid,
                    object,
                    colour,
                })
            })
            .collect();
        tracing::debug!(
            "robot view: features {:.1?}, segmentation {:.1?}, {} candidates described {:.1?}",
            t_features,
            t_segment - t_features,
            candidates.len(),
            started.elapsed() - t_segment
        );
        Ok(RobotView {
            width: robot.width(),
            height: robot.height(),
            gray,
            features,
            candidates,
            min_cell_coverage: self.config.min_cell_coverage,
            maximal: std::sync::OnceLock::new(),
            complete: which == Candidates::All,
        })
    }

    /// Grounds `gaze` (ego pixels) in the robot image.
    ///
    /// Scene matching needs only the robot view's whole objects, and until the two views are
    /// matched they are independent: with `threads` ≥ 2 the robot view and the ego objects
    /// are computed at once. Every candidate is described only when matching falls back to
    /// the point prompt.
    pub fn ground(
        &self,
        ego: &RgbImage,
        gaze: PixelPoint,
        robot: &RgbImage,
    ) -> Result<Grounding, PerceptionError> {
        self.ground_with_matches(ego, gaze, robot, None, None)
    }

    /// Whether sparse matches are part of grounding (`matcher:` is not `none`).
    pub fn has_matcher(&self) -> bool {
        self.matcher.is_some()
    }

    /// The matcher's features and the whole objects of a robot frame (`None` without a
    /// matcher), to keep ready for the next trigger ([`Self::ground_with_matches`]).
    pub fn prepare_matches(
        &self,
        robot: &RgbImage,
    ) -> Result<Option<PreparedMatches>, PerceptionError> {
        non_empty("robot", robot)?;
        let Some(matcher) = &self.matcher else {
            return Ok(None);
        };
        Ok(Some(PreparedMatches {
            image: matcher.prepare(robot, Detail::Full)?,
            objects: self.robot_segmenter().objects(robot)?,
        }))
    }

    /// [`Self::ground`] with the robot frame prepared beforehand ([`Self::prepare_matches`]
    /// on this very frame), or `None` to compute what is needed now; and with the two cameras'
    /// geometry where the frames carry it (scene context on the table plane, `ground_plane`).
    pub fn ground_with_matches(
        &self,
        ego: &RgbImage,
        gaze: PixelPoint,
        robot: &RgbImage,
        prepared: Option<&PreparedMatches>,
        cameras: Option<&Cameras>,
    ) -> Result<Grounding, PerceptionError> {
        let Some(matcher) = &self.matcher else {
            return self.ground_appearance(ego, gaze, robot, cameras);
        };
        // Bad input fails the same way with and without a matcher.
        non_empty("ego", ego)?;
        check_gaze(ego, gaze)?;
        non_empty("robot", robot)?;
        if let Some(p) = prepared
            && p.dimensions() != robot.dimensions()
        {
            let (w, h) = p.dimensions();
            return Err(PerceptionError::Invalid {
                what: "prepared robot matches",
                reason: format!(
                    "prepared for {w}×{h} but the robot image is {}×{}",
                    robot.width(),
                    robot.height()
                ),
            });
        }
        let started = std::time::Instant::now();
        use std::sync::atomic::Ordering::Relaxed;
        let last = self.last_rotation.load(Relaxed);
        let last = (last != u32::MAX).then_some(last);
        let owned;
        let robot_matches = match prepared {
            Some(p) => &p.image,
            None => {
                owned = matcher.prepare(robot, Detail::Full)?;
                &owned
            }
        };
        let view = correspond::match_views(
            matcher.as_ref(),
            ego,
            robot_matches,
            &self.config.correspondence,
            last,
        )?;
        if view.reliable(&self.config.correspondence) {
            self.last_rotation.store(view.rotation_deg, Relaxed);
        }
        let objects = prepared.map(|p| p.objects.as_slice());
        // A trusted view-to-view map is direct evidence of where the gazed point is (look-alikes
        // included): the matches ground alone. Otherwise appearance and the scene layout decide,
        // and the summary keeps what the matches said.
        let out = match self.ground_from_matches(ego, gaze, robot, &view, objects)? {
            Some(g) => g,
            None => {
                let mut g = self.ground_appearance(ego, gaze, robot, cameras)?;
                g.correspondence = Some(CorrespondenceSummary {
                    rotation_deg: view.rotation_deg,
                    matches: view.matches.len(),
                    inliers: view.inlier_count(),
                    reliable: view.reliable(&self.config.correspondence),
                    transferred: None,
                    local_matches: 0,
                    support: view.support(&g.reference, &g.mask),
                });
                g
            }
        };
        tracing::debug!(
            "correspondences: {:?} ({:.1?})",
            out.correspondence,
            started.elapsed()
        );
        Ok(out)
    }

    /// Appearance and scene layout alone (no sparse matches).
    fn ground_appearance(
        &self,
        ego: &RgbImage,
        gaze: PixelPoint,
        robot: &RgbImage,
        cameras: Option<&Cameras>,
    ) -> Result<Grounding, PerceptionError> {
        if !self.config.scene.enabled {
            let view = self.prepare_robot(robot)?;
            return self.ground_in(ego, gaze, robot, &view, cameras);
        }
        non_empty("ego", ego)?;
        check_gaze(ego, gaze)?;
        let gray = image::imageops::grayscale(robot);
        let (view, objects, pinned) = if self.config.threads >= 2 {
            // The ego side is the lighter one: it also scans the robot image for the gaze
            // patch, which scene matching may want.
            std::thread::scope(|s| {
                let view =
                    s.spawn(|| self.describe_robot(robot, gray.clone(), Candidates::Objects));
                let objects = scene::ego_objects(self, ego, gaze);
                let pinned = self.pin(ego, gaze, &gray)();
                let view = view.join().expect("describing the robot view panicked");
                (view, objects, Some(pinned))
            })
        } else {
            (
                self.describe_robot(robot, gray, Candidates::Objects),
                scene::ego_objects(self, ego, gaze),
                None,
            )
        };
        let view = view?;
        let lazy = self.pin(ego, gaze, &view.gray);
        self.scene_then_points(ego, gaze, robot, &view, objects, cameras, &|| {
            pinned.unwrap_or_else(&lazy)
        })
    }

    /// Scene matching with the ego objects, else point-prompt matching (on a view with every
    /// candidate, described now if `view` has only the whole objects).
    #[allow(clippy::too_many_arguments)] // the two grounding paths' shared tail
    fn scene_then_points(
        &self,
        ego: &RgbImage,
        gaze: PixelPoint,
        robot: &RgbImage,
        view: &RobotView,
        objects: Result<Vec<scene::EgoObject>, scene::NoScene>,
        cameras: Option<&Cameras>,
        pin: &dyn Fn() -> Option<(PixelPoint, f32)>,
    ) -> Result<Grounding, PerceptionError> {
        let frames = cameras
            .map(|c| {
                let scene = &self.config.scene;
                c.frames(scene.ground_scale, scene.ground_max_distance)
            })
            .transpose()?;
        match objects.and_then(|o| {
            scene::match_scene(self, o, gaze, view, frames.as_ref(), &|| {
                pin().map(|(p, _)| p)
            })
        }) {
            Ok(m) => return self.finish_scene(ego, gaze, robot, view, m),
            Err(why) => tracing::debug!("scene matching not used: {why}"),
        }
        if view.complete {
            return self.ground_points(ego, gaze, view, pin);
        }
        let full = self.prepare_robot(robot)?;
        self.ground_points(ego, gaze, &full, pin)
    }

    /// The gaze patch found in the robot view, computed on first call: a strong, unique match
    /// pins the candidates to those holding it. It costs a scan of the whole robot image.
    fn pin<'a>(
        &'a self,
        ego: &'a RgbImage,
        gaze: PixelPoint,
        robot_gray: &'a image::GrayImage,
    ) -> impl Fn() -> Option<(PixelPoint, f32)> + 'a {
        let cell = std::cell::OnceCell::new();
        move || {
            *cell.get_or_init(|| {
                let t = std::time::Instant::now();
                let pinned = if self.config.refine_pixels {
                    fine::global_patch(
                        ego,
                        gaze,
                        robot_gray,
                        self.config.pin_min_zncc,
                        self.config.pin_distinct,
                    )
                } else {
                    None
                };
                tracing::debug!("gaze patch pin {pinned:?} ({:.1?})", t.elapsed());
                pinned
            })
        }
    }

    /// Grounds `gaze` in a robot frame already prepared with [`Self::prepare_robot`].
    pub fn ground_in(
        &self,
        ego: &RgbImage,
        gaze: PixelPoint,
        robot: &RgbImage,
        view: &RobotView,
        cameras: Option<&Cameras>,
    ) -> Result<Grounding, PerceptionError> {
        non_empty("ego", ego)?;
        if robot.dimensions() != (view.width, view.height) {
            return Err(PerceptionError::Invalid {
                what: "robot view",
                reason: format!(
                    "prepared for {}×{} but the image is {}×{}",
                    view.width,
                    view.height,
                    robot.width(),
                    robot.height()
                ),
            });
        }
        check_gaze(ego, gaze)?;
        let objects = if self.config.scene.enabled {
            scene::ego_objects(self, ego, gaze)
        } else {
            Err("scene matching is off (scene.enabled)".into())
        };
        let pin = self.pin(ego, gaze, &view.gray);
        self.scene_then_points(ego, gaze, robot, view, objects, cameras, &pin)
    }

    /// Point-prompt matching: the ego masks at the gaze against every robot candidate.
    fn ground_points(
        &self,
        ego: &RgbImage,
        gaze: PixelPoint,
        view: &RobotView,
        pin: &dyn Fn() -> Option<(PixelPoint, f32)>,
    ) -> Result<Grounding, PerceptionError> {
        if view.candidates.is_empty() {
            return Err(PerceptionError::Invalid {
                what: "robot image",
                reason: "segmentation found no object-sized region".into(),
            });
        }
        let started = std::time::Instant::now();
        let allowed: Vec<bool> = view
            .candidates
            .iter()
            .map(|c| pin().is_none_or(|(p, _)| c.mask.contains_point(p)))
            .collect();
        let allowed = if allowed.iter().any(|&a| a) {
            allowed
        } else {
            vec![true; allowed.len()]
        };
        let references = coarse::references(self, ego, gaze)?;
        let t_refs = started.elapsed();
        let mut choice = coarse::choose(&self.config, &references, view, &allowed);
        let mut tie_break = TieBreak::NotNeeded;
        let mut reason = None;
        if choice.look_alikes.len() >= 2 {
            tie_break = if let Some(t) = self.patch_tie_break(ego, gaze, &references, view, &choice)
            {
                t
            } else if self.config.layout.enabled {
                layout::break_tie(
                    self,
                    ego,
                    &references[choice.ref_of[choice.best]],
                    view,
                    &choice,
                )
            } else {
                TieBreak::Failed("layout tie-break disabled".into())
            };
            if let TieBreak::Layout { chosen, .. } | TieBreak::Patch { chosen, .. } = &tie_break {
                choice.best = *chosen;
            }
        }
        let best = &view.candidates[choice.best];
        let score = choice.scores[choice.best];
        if score < self.config.min_score {
            reason = Some(format!(
                "best match scores {score:.3} < min_score {:.3}",
                self.config.min_score
            ));
        } else if choice.margin < self.config.ambiguous_margin
            && !matches!(tie_break, TieBreak::Layout { .. } | TieBreak::Patch { .. })
        {
            reason = Some(format!(
                "margin {:.3} to the runner-up < ambiguous_margin {:.3} and the layout did not decide ({})",
                choice.margin,
                self.config.ambiguous_margin,
                tie_break.describe()
            ));
        }
        let reference = &references[choice.ref_of[choice.best]];
        let t_coarse = started.elapsed();
        let point = fine::locate(self, ego, gaze, reference, view, best)?;
        tracing::debug!(
            "ego references {t_refs:.1?} ({}), coarse + tie-break {:.1?}, fine {:.1?}",
            references.len(),
            t_coarse - t_refs,
            started.elapsed() - t_coarse
        );
        let bbox = best.mask.bbox().ok_or_else(|| PerceptionError::Invalid {
            what: "candidate",
            reason: "empty mask".into(),
        })?;
        Ok(Grounding {
            point_in_mask: best.mask.contains_point(point),
            mask: best.mask.clone(),
            bbox,
            point,
            score,
            margin: choice.margin,
            ambiguous: reason.is_some(),
            reason,
            tie_break,
            reference: reference.mask.clone(),
            candidates: view.candidates.len(),
            correspondence: None,
        })
    }

    /// The grounding from a scene match: fine matching inside the chosen object.
    fn finish_scene(
        &self,
        ego: &RgbImage,
        gaze: PixelPoint,
        robot: &RgbImage,
        view: &RobotView,
        m: scene::SceneMatch,
    ) -> Result<Grounding, PerceptionError> {
        let best = &view.candidates[m.chosen];
        // Elongated objects (a hammer): the position along the axis carries over between views
        // better than the look of a part seen from the other side.
        let point = match axis::transfer(
            ego,
            &m.reference.mask,
            gaze,
            robot,
            &best.mask,
            self.config.scene.axis_min_elongation,
        ) {
            Some(p) => p,
            None => fine::locate(self, ego, gaze, &m.reference, view, best)?,
        };
        let mask = self.refined(robot, view, &m, &best.mask, point);
        let bbox = mask.bbox().ok_or_else(|| PerceptionError::Invalid {
            what: "candidate",
            reason: "empty mask".into(),
        })?;
        let reason = if m.score < self.config.min_score {
            Some(format!(
                "best match scores {:.3} < min_score {:.3}",
                m.score, self.config.min_score
            ))
        } else if m.margin < self.config.scene.ambiguous_margin {
            Some(format!(
                "scene hypotheses within {:.3} of each other (< scene.ambiguous_margin {:.3})",
                m.margin, self.config.scene.ambiguous_margin
            ))
        } else {
            None
        };
        let tie_break = if m.look_alikes {
            TieBreak::Scene {
                chosen: m.chosen,
                context: m.context,
                margin: m.margin,
                overruled_appearance: m.layout_decided,
            }
        } else {
            TieBreak::NotNeeded
        };
        Ok(Grounding {
            point_in_mask: mask.contains_point(point),
            mask,
            bbox,
            point,
            score: m.score,
            margin: m.margin,
            ambiguous: reason.is_some(),
            reason,
            tie_break,
            reference: m.reference.mask,
            candidates: view.candidates.len(),
            correspondence: None,
        })
    }

    /// The chosen object's mask, or the `refine_segmenter`'s answer at `point` that holds
    /// `refine_min_cover` of it and looks more like the gazed ego object than it (the choice
    /// stays; only its outline changes). A failing refiner is logged and leaves the mask as
    /// it was.
    fn refined(
        &self,
        robot: &RgbImage,
        view: &RobotView,
        m: &scene::SceneMatch,
        chosen: &Mask,
        point: PixelPoint,
    ) -> Mask {
        let Some(refiner) = &self.refine_segmenter else {
            return chosen.clone();
        };
        let answers = match refiner.at_point(robot, point) {
            Ok(answers) => answers,
            Err(e) => {
                tracing::warn!("refine_segmenter at {point:?}: {e}; the chosen mask stays");
                return chosen.clone();
            }
        };
        let scene = &self.config.scene;
        let best = answers
            .into_iter()
            .filter(|mask| chosen.fraction_inside(mask) >= self.config.refine_min_cover)
            .filter_map(|mask| {
                let feature = view
                    .features
                    .masked_mean(&mask, self.config.min_cell_coverage)?;
                let colour = crate::features::colour_histogram(robot, &mask, scene.colour_side_px)?;
                Some((m.likeness(scene.colour_weight, &feature, &colour), mask))
            })
            .max_by(|a, b| a.0.total_cmp(&b.0));
        tracing::debug!(
            "refine: chosen looks {:.3} alike, best answer {:?}",
            m.score,
            best.as_ref().map(|(s, mask)| (*s, mask.area()))
        );
        match best {
            Some((likeness, mask)) if likeness > m.score => mask,
            _ => chosen.clone(),
        }
    }

    /// Look-alikes told apart by the image patch at the gaze: where it reappears clearly (ZNCC)
    /// in one look-alike and not the others. Works when the views are alike (stereo, small
    /// viewpoint changes); identical twins correlate equally and go on to the layout.
    fn patch_tie_break(
        &self,
        ego: &RgbImage,
        gaze: PixelPoint,
        references: &[coarse::Reference],
        view: &RobotView,
        choice: &coarse::Choice,
    ) -> Option<TieBreak> {
        let mut scored: Vec<(usize, f32)> = choice
            .look_alikes
            .iter()
            .map(|&k| {
                let c = &view.candidates[k];
                let r = &references[choice.ref_of[k]];
                let scale = (c.area as f32 / r.mask.area().max(1) as f32).sqrt();
                let z = fine::patch_match(ego, gaze, scale, view, &c.mask, f32::NEG_INFINITY)
                    .map_or(f32::NEG_INFINITY, |(_, z)| z);
                (k, z)
            })
            .collect();
        scored.sort_by(|a, b| b.1.total_cmp(&a.1));
        let (chosen, zncc) = scored[0];
        let runner_up = scored.get(1).map_or(f32::NEG_INFINITY, |s| s.1);
        (zncc >= self.config.refine_min_zncc && zncc - runner_up >= self.config.patch_decisive)
            .then_some(TieBreak::Patch {
                chosen,
                zncc,
                runner_up,
            })
    }

    /// The gaze carried into the robot view by trusted matches, refined to the pixel around
    /// the carried point.
    fn transfer_gaze(
        &self,
        ego: &RgbImage,
        gaze: PixelPoint,
        robot: &RgbImage,
        matches: &ViewMatches,
    ) -> Option<correspond::Transferred> {
        let config = &self.config.correspondence;
        if !matches.reliable(config) {
            return None;
        }
        let ego_side = ego.width().max(ego.height()) as f32;
        let robot_diagonal = (robot.width() as f32).hypot(robot.height() as f32);
        let mut t = matches.transfer(gaze, ego_side, robot_diagonal, config)?;
        // The patch is warped by the local map's linear part and by the global map's: a
        // local map fixed by a few matches near the gaze may be poorly conditioned across them.
        // (Without a local map the carried point's Jacobian is the global one already.)
        let global_jacobian = matches
            .homography
            .as_ref()
            .filter(|_| t.local_matches > 0)
            .and_then(|h| transfer::PlaneMap::jacobian(h, gaze));
        let ego_gray = image::imageops::grayscale(ego);
        let templates: Vec<correspond::Template> = [t.jacobian, global_jacobian]
            .into_iter()
            .flatten()
            .filter_map(|j| correspond::Template::warped(&ego_gray, gaze, j))
            .collect();
        let robot_gray = image::imageops::grayscale(robot);
        let carried = t.point;
        let refined = (config.refine_radius_px > 0)
            .then(|| {
                templates
                    .iter()
                    .filter_map(|template| {
                        correspond::refine_point(
                            template,
                            &robot_gray,
                            carried,
                            config.refine_radius_px as i32,
                            self.config.refine_min_zncc,
                        )
                    })
                    .max_by(|a, b| a.1.total_cmp(&b.1))
            })
            .flatten();
        if let Some((p, z)) = refined {
            tracing::debug!("p_t carried to {carried:?}, refined to {p:?} (zncc {z:.3})");
            t.point = p;
        }
        t.point.pixel_in(robot.width(), robot.height()).map(|_| t)
    }

    /// A grounding from trusted matches alone: `p_t` where they carry the gaze, the smallest
    /// whole object holding it (else the finest segment there). `None` without a trusted map
    /// or a segment at the point.
    ///
    /// `objects`: the robot frame's whole objects when already segmented.
    fn ground_from_matches(
        &self,
        ego: &RgbImage,
        gaze: PixelPoint,
        robot: &RgbImage,
        matches: &ViewMatches,
        objects: Option<&[Mask]>,
    ) -> Result<Option<Grounding>, PerceptionError> {
        let Some(t) = self.transfer_gaze(ego, gaze, robot, matches) else {
            return Ok(None);
        };
        let started = std::time::Instant::now();
        let (Some((i, mask)), candidates) = self.region_at(robot, t.point, objects)? else {
            return Ok(None);
        };
        let Some(bbox) = mask.bbox() else {
            return Ok(None);
        };
        let reference = self
            .segmenter
            .at_point(ego, gaze)?
            .pop()
            .unwrap_or_else(|| Mask::new(ego.width(), ego.height()));
        tracing::debug!(
            "matches ground: robot region and ego reference {:.1?}",
            started.elapsed()
        );
        let inliers = matches.inlier_count();
        let summary = CorrespondenceSummary {
            rotation_deg: matches.rotation_deg,
            matches: matches.matches.len(),
            inliers,
            reliable: true,
            transferred: Some(t.point),
            local_matches: t.local_matches,
            support: matches.support(&reference, &mask),
        };
        Ok(Some(Grounding {
            mask,
            bbox,
            point: t.point,
            point_in_mask: true,
            // The share of the matches one map explains: how far the map is to be trusted.
            score: inliers as f32 / matches.matches.len().max(1) as f32,
            // No runner-up is scored: the margin is the score itself.
            margin: inliers as f32 / matches.matches.len().max(1) as f32,
            ambiguous: false,
            reason: None,
            tie_break: TieBreak::Correspondence {
                chosen: i,
                inliers,
                local_matches: t.local_matches,
                rotation_deg: matches.rotation_deg,
            },
            reference,
            candidates,
            correspondence: Some(summary),
        }))
    }

    /// The robot-view region at a transferred point: the smallest whole object holding it,
    /// else the finest segment there (point-prompted), with its index among the objects (or
    /// the objects' count for a segment). `None` when no segment holds the point. Also how
    /// many whole objects the view has. `objects`: the view's whole objects, when already
    /// segmented.
    fn region_at(
        &self,
        robot: &RgbImage,
        point: PixelPoint,
        objects: Option<&[Mask]>,
    ) -> Result<(Option<(usize, Mask)>, usize), PerceptionError> {
        let owned;
        let objects = match objects {
            Some(o) => o,
            None => {
                owned = self.robot_segmenter().objects(robot)?;
                &owned
            }
        };
        let n = objects.len();
        if let Some((i, m)) = objects
            .iter()
            .enumerate()
            .filter(|(_, m)| m.contains_point(point))
            .min_by_key(|(_, m)| m.area())
        {
            return Ok((Some((i, m.clone())), n));
        }
        Ok((
            self.robot_segmenter()
                .at_point(robot, point)?
                .into_iter()
                .next()
                .map(|m| (n, m)),
            n,
        ))
    }

    pub(crate) fn features(&self) -> &dyn FeatureExtractor {
        self.features.as_ref()
    }

    /// The ego image's segmenter (and the robot image's, unless it has its own).
    pub(crate) fn segmenter(&self) -> &dyn Segmenter {
        self.segmenter.as_ref()
    }

    /// The robot image's segmenter: `robot_segmenter` where configured, else `segmenter`.
    pub(crate) fn robot_segmenter(&self) -> &dyn Segmenter {
        self.robot_segmenter
            .as_deref()
            .unwrap_or(self.segmenter.as_ref())
    }
}

fn non_empty(what: &'static str, image: &RgbImage) -> Result<(), PerceptionError> {
    if image.width() == 0 || image.height() == 0 {
        return Err(PerceptionError::EmptyImage {
            what,
            width: image.width(),
            height: image.height(),
        });
    }
    Ok(())
}

/// Whether two masks are the same object at different granularities.
pub(crate) fn same_object(a: &Mask, b: &Mask, iou: f32) -> bool {
    let inter = a.intersection(b);
    if inter == 0 {
        return false;
    }
    let (aa, ab) = (a.area() as f32, b.area() as f32);
    let inter = inter as f32;
    inter / (aa + ab - inter) > iou || inter > 0.7 * aa || inter > 0.7 * ab
}
