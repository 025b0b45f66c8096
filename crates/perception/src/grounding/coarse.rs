//! Coarse matching: ego reference masks at the gaze vs robot candidates, by masked mean feature.

use gaze2act_messages::{PixelBox, PixelPoint};
use image::RgbImage;

use super::{Grounder, GroundingConfig, RobotView, same_object};
use crate::features::{cosine, extract_region};
use crate::{Mask, PerceptionError};

/// Most reference granularities compared (finest first).
const MAX_REFERENCES: usize = 4;

/// One ego reference mask `M_ref` and its feature.
#[derive(Debug, Clone)]
pub(crate) struct Reference {
    pub mask: Mask,
    /// The ego region (mask box plus context) its features were computed on.
    pub region: PixelBox,
    pub feature: Vec<f32>,
}

/// The coarse decision.
#[derive(Debug, Clone)]
pub(crate) struct Choice {
    /// Index of the chosen candidate.
    pub best: usize,
    /// Per candidate: best cosine over the references, and which reference gave it.
    pub scores: Vec<f32>,
    pub ref_of: Vec<usize>,
    /// Best score minus the best non-overlapping runner-up's.
    pub margin: f32,
    /// Look-alikes: the best and every other distinct object within `twin_margin` of it.
    pub look_alikes: Vec<usize>,
}

/// Reference masks at the gaze point with their mean features, finest first.
pub(crate) fn references(
    g: &Grounder,
    ego: &RgbImage,
    gaze: PixelPoint,
) -> Result<Vec<Reference>, PerceptionError> {
    let masks = g.segmenter().at_point(ego, gaze)?;
    let patch = g.features().patch_px() as f32;
    let mut out = Vec::new();
    for mask in masks.into_iter().take(MAX_REFERENCES) {
        let Some(b) = mask.bbox() else { continue };
        let region = grow(b, 0.5, ego.width(), ego.height());
        let side = b.width().max(b.height()).max(1) as f32;
        let zoom = (g.config().ego_cells_across * patch / side).clamp(0.25, 8.0);
        let map = extract_region(g.features(), ego, region, zoom)?;
        if let Some(feature) = map.masked_mean(&mask, g.config().min_cell_coverage) {
            out.push(Reference {
                mask,
                region,
                feature,
            });
        }
    }
    if out.is_empty() {
        return Err(PerceptionError::Invalid {
            what: "ego image",
            reason: format!(
                "no segment at the gaze point ({:.1}, {:.1}) (the point is on a region too large or too small to be an object)",
                gaze.u, gaze.v
            ),
        });
    }
    Ok(out)
}

/// Scores every candidate against the references and picks the best.
/// Only candidates marked in `allowed` compete.
pub(crate) fn choose(
    config: &GroundingConfig,
    refs: &[Reference],
    view: &RobotView,
    allowed: &[bool],
) -> Choice {
    // The largest reference is the whole object (rim, body and handle of a cup); finer ones
    // are its parts. Match the whole object, and fall back to the parts only when it matches
    // nothing: a part alone (a white rim) looks like many things (a white bowl).
    let score_with = |r: &Reference| -> Vec<f32> {
        allowed
            .iter()
            .enumerate()
            .map(|(i, &ok)| {
                if ok {
                    cosine(&r.feature, view.feature(i))
                } else {
                    f32::NEG_INFINITY
                }
            })
            .collect()
    };
    let primary = refs.len() - 1;
    let mut scores = score_with(&refs[primary]);
    // Whole objects compete with whole objects: a cup's rim alone must not beat the cup.
    let whole: Vec<f32> = scores
        .iter()
        .enumerate()
        .map(|(i, &s)| {
            if view.maximal(i) {
                s
            } else {
                f32::NEG_INFINITY
            }
        })
        .collect();
    if whole.iter().any(|&s| s >= config.min_score) {
        scores = whole;
    }
    let mut ref_of = vec![primary; scores.len()];
    if scores.iter().all(|&s| s.is_nan() || s < config.min_score) {
        for (i, r) in refs.iter().enumerate().take(primary) {
            for (k, s) in score_with(r).into_iter().enumerate() {
                if s > scores[k] {
                    scores[k] = s;
                    ref_of[k] = i;
                }
            }
        }
    }
    let mut order: Vec<usize> = (0..scores.len()).collect();
    order.sort_by(|&a, &b| scores[b].total_cmp(&scores[a]));
    let best = order[0];
    let distinct = |i: usize, chosen: &[usize]| {
        chosen.iter().all(|&j| {
            !same_object(
                &view.candidates[i].mask,
                &view.candidates[j].mask,
                config.same_object_iou,
            )
        })
    };
    let runner_up = order[1..]
        .iter()
        .copied()
        .filter(|&i| scores[i].is_finite())
        .find(|&i| distinct(i, &[best]));
    let margin = runner_up.map_or(1.0, |r| scores[best] - scores[r]);
    let mut look_alikes = vec![best];
    for &i in &order[1..] {
        // (NaN and -inf scores, i.e. excluded candidates, end the list too.)
        let gap = scores[best] - scores[i];
        if gap.is_nan() || gap > config.twin_margin {
            break;
        }
        if distinct(i, &look_alikes) {
            look_alikes.push(i);
        }
    }
    Choice {
        best,
        scores,
        ref_of,
        margin,
        look_alikes,
    }
}

/// `b` grown by `frac` of its longer side on every side, clamped to the image.
pub(crate) fn grow(b: PixelBox, frac: f32, width: u32, height: u32) -> PixelBox {
    let pad = (b.width().max(b.height()) as f32 * frac).ceil() as u32;
    PixelBox {
        x0: b.x0.saturating_sub(pad),
        y0: b.y0.saturating_sub(pad),
        x1: (b.x1 + pad).min(width),
        y1: (b.y1 + pad).min(height),
    }
}
