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
mod coarse;
mod config;
mod fine;
mod layout;
mod scene;
mod transfer;

pub use config::{ContextModel, GroundingConfig, LayoutConfig, SceneConfig};
pub use layout::TieBreak;

use gaze2act_messages::{PixelBox, PixelPoint};
use image::RgbImage;

use crate::features::{FeatureExtractor, FeatureMap};
use crate::segment::Segmenter;
use crate::{Mask, PerceptionError};

/// The grounding stage: backends plus settings.
pub struct Grounder {
    config: GroundingConfig,
    features: Box<dyn FeatureExtractor>,
    segmenter: Box<dyn Segmenter>,
}

/// A robot-view candidate with what matching needs of it.
#[derive(Debug, Clone)]
pub struct Candidate {
    pub mask: Mask,
    /// Masked mean feature.
    pub feature: Vec<f32>,
    pub centroid: PixelPoint,
    pub area: usize,
    /// Not inside a larger candidate: a whole object rather than one of its parts.
    pub maximal: bool,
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
            config.ambiguous_margin >= 0.0 && config.twin_margin >= config.ambiguous_margin,
            "need 0 ≤ ambiguous_margin ≤ twin_margin",
        )?;
        let features = config.features.build()?;
        let segmenter = config.segmenter.build()?;
        Ok(Self {
            config,
            features,
            segmenter,
        })
    }

    pub fn config(&self) -> &GroundingConfig {
        &self.config
    }

    /// Features and candidates of a robot frame (reusable for several gaze points).
    pub fn prepare_robot(&self, robot: &RgbImage) -> Result<RobotView, PerceptionError> {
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
        let masks = self.segmenter.automatic(robot)?;
        let t_segment = started.elapsed();
        let objects = masks.objects.len();
        let candidates = masks
            .objects
            .into_iter()
            .chain(masks.candidates)
            .enumerate()
            .filter_map(|(i, mask)| {
                let feature = features.masked_mean(&mask, self.config.min_cell_coverage)?;
                let centroid = mask.centroid()?;
                let area = mask.area();
                let object = i < objects;
                Some(Candidate {
                    colour: if object {
                        crate::features::colour_histogram(
                            robot,
                            &mask,
                            self.config.scene.colour_side_px,
                        )
                    } else {
                        None
                    },
                    mask,
                    feature,
                    centroid,
                    area,
                    maximal: true,
                    object,
                })
            })
            .collect::<Vec<_>>();
        let mut candidates = candidates;
        let boxes: Vec<Option<PixelBox>> = candidates.iter().map(|c| c.mask.bbox()).collect();
        for i in 0..candidates.len() {
            let Some(bi) = boxes[i] else { continue };
            let inside_larger = candidates.iter().enumerate().any(|(j, d)| {
                // Cheap box test first: most of `i` must lie in `j`'s box.
                let Some(bj) = boxes[j] else { return false };
                let (w, h) = (
                    bi.x1.min(bj.x1).saturating_sub(bi.x0.max(bj.x0)),
                    bi.y1.min(bj.y1).saturating_sub(bi.y0.max(bj.y0)),
                );
                j != i
                    && d.area as f32 > 1.2 * candidates[i].area as f32
                    && (w * h) as f32 >= 0.9 * candidates[i].area as f32
                    && candidates[i].mask.intersection(&d.mask) as f32
                        > 0.9 * candidates[i].area as f32
            });
            candidates[i].maximal = !inside_larger;
        }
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
            gray: image::imageops::grayscale(robot),
            features,
            candidates,
        })
    }

    /// Grounds `gaze` (ego pixels) in the robot image.
    pub fn ground(
        &self,
        ego: &RgbImage,
        gaze: PixelPoint,
        robot: &RgbImage,
    ) -> Result<Grounding, PerceptionError> {
        let view = self.prepare_robot(robot)?;
        self.ground_in(ego, gaze, robot, &view)
    }

    /// Grounds `gaze` in a robot frame already prepared with [`Self::prepare_robot`].
    pub fn ground_in(
        &self,
        ego: &RgbImage,
        gaze: PixelPoint,
        robot: &RgbImage,
        view: &RobotView,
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
        if gaze.pixel_in(ego.width(), ego.height()).is_none() {
            return Err(PerceptionError::GazeOutside {
                u: gaze.u,
                v: gaze.v,
                width: ego.width(),
                height: ego.height(),
            });
        }
        if view.candidates.is_empty() {
            return Err(PerceptionError::Invalid {
                what: "robot image",
                reason: "segmentation found no object-sized region".into(),
            });
        }
        let started = std::time::Instant::now();
        // A strong, unique patch match pins the candidates to those holding it. It costs a scan
        // of the whole robot image, so it is computed only when asked for.
        let pin_cell = std::cell::OnceCell::new();
        let pin = || {
            *pin_cell.get_or_init(|| {
                let t = std::time::Instant::now();
                let pinned = if self.config.refine_pixels {
                    fine::global_patch(
                        ego,
                        gaze,
                        view,
                        self.config.pin_min_zncc,
                        self.config.pin_distinct,
                    )
                } else {
                    None
                };
                tracing::debug!("gaze patch pin {pinned:?} ({:.1?})", t.elapsed());
                pinned
            })
        };
        if self.config.scene.enabled {
            match scene::match_scene(self, ego, gaze, view, &|| pin().map(|(p, _)| p)) {
                Ok(m) => return self.finish_scene(ego, gaze, robot, view, m),
                Err(why) => tracing::debug!("scene matching not used: {why}"),
            }
        }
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
        let bbox = best.mask.bbox().ok_or_else(|| PerceptionError::Invalid {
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
            point_in_mask: best.mask.contains_point(point),
            mask: best.mask.clone(),
            bbox,
            point,
            score: m.score,
            margin: m.margin,
            ambiguous: reason.is_some(),
            reason,
            tie_break,
            reference: m.reference.mask,
            candidates: view.candidates.len(),
        })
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

    pub(crate) fn features(&self) -> &dyn FeatureExtractor {
        self.features.as_ref()
    }

    pub(crate) fn segmenter(&self) -> &dyn Segmenter {
        self.segmenter.as_ref()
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
