//! The layout tie-break for look-alikes ("identical twins"): appearance cannot tell two identical
//! cups apart, but where they stand relative to the rest of the scene can.
//!
//! Other objects matched confidently between the views (mutual best matches with a clear margin)
//! are anchors. A RANSAC affine transform fitted to the anchors' centroids maps the gazed ego
//! object into the robot view; the look-alike nearest to that prediction wins if it is clearly
//! nearer than the others.

use gaze2act_messages::{PixelBox, PixelPoint};
use image::RgbImage;
use nalgebra::{DMatrix, Matrix2x3, Vector2};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::coarse::{Choice, Reference};
use super::{Grounder, RobotView, same_object};
use crate::features::{cosine, extract_region};

/// How look-alikes were (or were not) told apart.
#[derive(Debug, Clone, PartialEq)]
pub enum TieBreak {
    /// The appearance margin was clear.
    NotNeeded,
    /// The layout decided: `chosen` candidate, with `anchors` agreeing anchors, the prediction
    /// `error_px` from the winner and `runner_up_px` from the next look-alike.
    Layout {
        chosen: usize,
        anchors: usize,
        error_px: f32,
        runner_up_px: f32,
    },
    /// The image patch at the gaze reappears clearly in `chosen` only (ZNCC `zncc` against the
    /// runner-up's `runner_up`).
    Patch {
        chosen: usize,
        zncc: f32,
        runner_up: f32,
    },
    /// The layout could not decide, and why.
    Failed(String),
}

impl TieBreak {
    pub fn describe(&self) -> String {
        match self {
            Self::NotNeeded => "not needed".into(),
            Self::Layout {
                anchors,
                error_px,
                runner_up_px,
                ..
            } => format!(
                "layout: {anchors} anchors, winner {error_px:.1} px from the prediction, runner-up {runner_up_px:.1} px"
            ),
            Self::Patch {
                zncc, runner_up, ..
            } => format!("gaze patch: ZNCC {zncc:.2} vs runner-up {runner_up:.2}"),
            Self::Failed(why) => format!("layout failed: {why}"),
        }
    }
}

pub(crate) fn break_tie(
    g: &Grounder,
    ego: &RgbImage,
    reference: &Reference,
    view: &RobotView,
    choice: &Choice,
) -> TieBreak {
    let config = &g.config().layout;
    let same_iou = g.config().same_object_iou;
    let Some(ref_centroid) = reference.mask.centroid() else {
        return TieBreak::Failed("empty reference mask".into());
    };
    // The ego neighbourhood of the gazed object, segmented at its own resolution: in a wide
    // first-person view the objects are small, and around them the table dominates, which is
    // what lets the segmenter return whole objects.
    let Some(rb) = reference.mask.bbox() else {
        return TieBreak::Failed("empty reference mask".into());
    };
    let side = (rb.width().max(rb.height()) * config.context_sides)
        .max(128)
        .min(ego.width().max(ego.height()));
    let (cw, ch) = (side.min(ego.width()), side.min(ego.height()));
    let cx = ((rb.x0 + rb.x1) / 2)
        .saturating_sub(cw / 2)
        .min(ego.width() - cw);
    let cy = ((rb.y0 + rb.y1) / 2)
        .saturating_sub(ch / 2)
        .min(ego.height() - ch);
    let crop = image::imageops::crop_imm(ego, cx, cy, cw, ch).to_image();
    let crop_ref = crate::Mask::from_fn(cw, ch, |x, y| reference.mask.get(x + cx, y + cy));
    let ego_masks = match g.segmenter().candidates(&crop) {
        Ok(m) => m,
        Err(e) => return TieBreak::Failed(format!("ego segmentation: {e}")),
    };
    let best = &view.candidates[choice.best];
    let scale = (best.area as f32 / reference.mask.area().max(1) as f32).sqrt();
    let full = PixelBox {
        x0: 0,
        y0: 0,
        x1: cw,
        y1: ch,
    };
    // Zoomed to the robot's scale so that both views' cells cover similar parts of objects.
    let zoom = (scale * g.features().patch_px() as f32 / view.features.cell_px.0).clamp(0.25, 8.0);
    let ego_map = match extract_region(g.features(), &crop, full, zoom) {
        Ok(m) => m,
        Err(e) => return TieBreak::Failed(format!("ego features: {e}")),
    };
    let ego_objects: Vec<(PixelPoint, Vec<f32>, &crate::Mask)> = ego_masks
        .iter()
        .filter(|m| !same_object(m, &crop_ref, same_iou))
        // Cut by the crop border: its centroid is not the object's.
        .filter(|m| {
            m.bbox()
                .is_some_and(|b| b.x0 > 0 && b.y0 > 0 && b.x1 < cw && b.y1 < ch)
        })
        .filter_map(|m| {
            let c = m.centroid()?;
            Some((
                PixelPoint::new(c.u + cx as f32, c.v + cy as f32),
                ego_map.masked_mean(m, g.config().min_cell_coverage)?,
                m,
            ))
        })
        .collect();
    let robot_ok: Vec<usize> = (0..view.candidates.len())
        .filter(|&i| {
            choice.look_alikes.iter().all(|&t| {
                !same_object(&view.candidates[i].mask, &view.candidates[t].mask, same_iou)
            })
        })
        .collect();
    // Similarity matrix ego × robot (allowed candidates only). Objects on the same table are
    // at similar distances from each camera, so a match must change size by about as much as
    // the gazed object did; pairs that don't (the robot's own arm vs the wearer's view of its
    // torso, a wall patch vs a floor tile) are not anchors.
    let expected = scale * scale;
    let sims: Vec<Vec<f32>> = ego_objects
        .iter()
        .map(|(_, f, m)| {
            let ego_area = m.area().max(1) as f32;
            robot_ok
                .iter()
                .map(|&r| {
                    let c = &view.candidates[r];
                    let ratio = c.area as f32 / ego_area / expected;
                    if (1.0 / config.max_scale_change..=config.max_scale_change).contains(&ratio) {
                        cosine(f, &c.feature)
                    } else {
                        f32::NEG_INFINITY
                    }
                })
                .collect()
        })
        .collect();
    let mut pairs: Vec<(PixelPoint, PixelPoint)> = Vec::new();
    for (e, row) in sims.iter().enumerate() {
        let Some((j, &s)) = row.iter().enumerate().max_by(|a, b| a.1.total_cmp(b.1)) else {
            continue;
        };
        if s < config.anchor_min_score {
            continue;
        }
        let r = robot_ok[j];
        // Mutual: no other distinct ego object matches this robot candidate better.
        let mutual = sims.iter().enumerate().all(|(e2, row2)| {
            e2 == e || row2[j] < s || same_object(ego_objects[e2].2, ego_objects[e].2, same_iou)
        });
        if !mutual {
            continue;
        }
        let second = row
            .iter()
            .enumerate()
            .filter(|&(k, &v)| {
                v > s - config.anchor_margin
                    && !same_object(
                        &view.candidates[robot_ok[k]].mask,
                        &view.candidates[r].mask,
                        same_iou,
                    )
            })
            .count();
        if second == 0 {
            pairs.push((ego_objects[e].0, view.candidates[r].centroid));
        }
    }
    dedupe_pairs(&mut pairs);
    tracing::debug!(
        "layout anchors (ego → robot): {:?}",
        pairs
            .iter()
            .map(|(e, r)| format!("({:.0},{:.0})→({:.0},{:.0})", e.u, e.v, r.u, r.v))
            .collect::<Vec<_>>()
    );
    let diagonal = ((view.width as f32).powi(2) + (view.height as f32).powi(2)).sqrt();
    let Some((transform, inliers)) = ransac_affine(
        &pairs,
        config.inlier_frac * diagonal,
        config.ransac_iterations,
    ) else {
        return TieBreak::Failed(format!(
            "{} anchors are too few or degenerate for a transform",
            pairs.len()
        ));
    };
    if inliers < config.min_anchors {
        return TieBreak::Failed(format!(
            "only {inliers} of {} anchors agree on a transform (need {})",
            pairs.len(),
            config.min_anchors
        ));
    }
    let predicted = apply(&transform, ref_centroid);
    tracing::debug!(
        "layout: {inliers} inliers, gazed ego object at ({:.0}, {:.0}) → robot ({:.0}, {:.0})",
        ref_centroid.u,
        ref_centroid.v,
        predicted.u,
        predicted.v
    );
    let mut dists: Vec<(usize, f32)> = choice
        .look_alikes
        .iter()
        .map(|&t| {
            let c = view.candidates[t].centroid;
            (
                t,
                ((c.u - predicted.u).powi(2) + (c.v - predicted.v).powi(2)).sqrt(),
            )
        })
        .collect();
    dists.sort_by(|a, b| a.1.total_cmp(&b.1));
    let (chosen, error_px) = dists[0];
    let runner_up_px = dists.get(1).map_or(f32::INFINITY, |d| d.1);
    if error_px > config.max_error_frac * diagonal {
        return TieBreak::Failed(format!(
            "the prediction is {error_px:.0} px from the nearest look-alike (> {:.0} px)",
            config.max_error_frac * diagonal
        ));
    }
    if error_px > config.decisive_ratio * runner_up_px {
        return TieBreak::Failed(format!(
            "the prediction is {error_px:.0} px from one look-alike and {runner_up_px:.0} px from another: not decisive"
        ));
    }
    TieBreak::Layout {
        chosen,
        anchors: inliers,
        error_px,
        runner_up_px,
    }
}

/// Several granularities of one object give near-identical pairs; keep one.
fn dedupe_pairs(pairs: &mut Vec<(PixelPoint, PixelPoint)>) {
    let mut kept: Vec<(PixelPoint, PixelPoint)> = Vec::new();
    for p in pairs.drain(..) {
        let close = |a: PixelPoint, b: PixelPoint| (a.u - b.u).abs() + (a.v - b.v).abs() < 6.0;
        if kept.iter().all(|k| !(close(k.0, p.0) || close(k.1, p.1))) {
            kept.push(p);
        }
    }
    *pairs = kept;
}

fn apply(t: &Matrix2x3<f64>, p: PixelPoint) -> PixelPoint {
    let v = t * nalgebra::Vector3::new(f64::from(p.u), f64::from(p.v), 1.0);
    PixelPoint::new(v.x as f32, v.y as f32)
}

/// Least-squares affine map from the first to the second points; `None` when degenerate.
fn fit_affine(pairs: &[(PixelPoint, PixelPoint)]) -> Option<Matrix2x3<f64>> {
    if pairs.len() < 3 {
        return None;
    }
    let a = DMatrix::from_fn(pairs.len(), 3, |i, j| match j {
        0 => f64::from(pairs[i].0.u),
        1 => f64::from(pairs[i].0.v),
        _ => 1.0,
    });
    // Collinear (or coincident) anchors leave the map undetermined across their line: require
    // a spread of at least a few pixels in every direction.
    let n = pairs.len() as f64;
    let (mx, my) = pairs.iter().fold((0.0, 0.0), |(x, y), p| {
        (x + f64::from(p.0.u) / n, y + f64::from(p.0.v) / n)
    });
    let scatter = pairs.iter().fold(nalgebra::Matrix2::zeros(), |s, p| {
        let d = nalgebra::Vector2::new(f64::from(p.0.u) - mx, f64::from(p.0.v) - my);
        s + d * d.transpose() / n
    });
    if scatter.symmetric_eigenvalues().min() < 4.0 {
        return None;
    }
    let svd = a.svd(true, true);
    let mut t = Matrix2x3::zeros();
    for (row, coord) in [(0usize, 0u8), (1, 1)] {
        let b = nalgebra::DVector::from_fn(pairs.len(), |i, _| {
            f64::from(if coord == 0 {
                pairs[i].1.u
            } else {
                pairs[i].1.v
            })
        });
        let x = svd.solve(&b, 1e-9).ok()?;
        for j in 0..3 {
            t[(row, j)] = x[j];
        }
    }
    Some(t)
}

/// RANSAC over minimal 3-point fits, refit on the inliers. Deterministic (fixed seed).
fn ransac_affine(
    pairs: &[(PixelPoint, PixelPoint)],
    inlier_px: f32,
    iterations: usize,
) -> Option<(Matrix2x3<f64>, usize)> {
    if pairs.len() < 3 {
        return None;
    }
    let residual = |t: &Matrix2x3<f64>, (a, b): &(PixelPoint, PixelPoint)| {
        let p = apply(t, *a);
        Vector2::new(f64::from(p.u - b.u), f64::from(p.v - b.v)).norm() as f32
    };
    let mut rng = ChaCha8Rng::seed_from_u64(0x6a7e);
    let mut best: Option<(Matrix2x3<f64>, Vec<usize>)> = None;
    let n = pairs.len();
    for _ in 0..iterations.max(1) {
        let i = rng.random_range(0..n);
        let j = rng.random_range(0..n);
        let k = rng.random_range(0..n);
        if i == j || j == k || i == k {
            continue;
        }
        let Some(t) = fit_affine(&[pairs[i], pairs[j], pairs[k]]) else {
            continue;
        };
        let inliers: Vec<usize> = (0..n)
            .filter(|&m| residual(&t, &pairs[m]) <= inlier_px)
            .collect();
        if best.as_ref().is_none_or(|(_, b)| inliers.len() > b.len()) {
            best = Some((t, inliers));
        }
    }
    let (t, inliers) = best?;
    let subset: Vec<_> = inliers.iter().map(|&i| pairs[i]).collect();
    let refined = fit_affine(&subset).unwrap_or(t);
    let count = (0..n)
        .filter(|&m| residual(&refined, &pairs[m]) <= inlier_px)
        .count();
    Some((refined, count.max(inliers.len())))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ransac_recovers_a_rotation_with_an_outlier() {
        // 180° rotation about (100, 80) plus a shift, as between facing views.
        let map = |p: PixelPoint| PixelPoint::new(200.0 - p.u + 30.0, 160.0 - p.v + 10.0);
        let mut pairs: Vec<_> = [(10.0, 20.0), (150.0, 30.0), (60.0, 140.0), (120.0, 100.0)]
            .iter()
            .map(|&(u, v)| (PixelPoint::new(u, v), map(PixelPoint::new(u, v))))
            .collect();
        pairs.push((PixelPoint::new(80.0, 80.0), PixelPoint::new(5.0, 5.0)));
        let (t, inliers) = ransac_affine(&pairs, 3.0, 200).unwrap();
        assert_eq!(inliers, 4);
        let p = apply(&t, PixelPoint::new(40.0, 50.0));
        let q = map(PixelPoint::new(40.0, 50.0));
        assert!((p.u - q.u).abs() < 0.1 && (p.v - q.v).abs() < 0.1);
    }

    #[test]
    fn collinear_anchors_are_degenerate() {
        let pairs: Vec<_> = (0..4)
            .map(|i| {
                (
                    PixelPoint::new(i as f32 * 10.0, i as f32 * 10.0),
                    PixelPoint::new(i as f32, 0.0),
                )
            })
            .collect();
        assert!(fit_affine(&pairs).is_none());
    }
}
