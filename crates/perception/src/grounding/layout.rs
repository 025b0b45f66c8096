//! The layout tie-break for look-alikes ("identical twins"): appearance cannot tell two identical
//! cups apart, but where they stand relative to the rest of the scene can.
//!
//! Other objects matched confidently between the views (mutual best matches with a clear margin)
//! are anchors. Each hypothesis assigns the gazed object and its ego look-alikes to the robot
//! look-alikes; a robust similarity transform fitted to those pairs and the anchors scores how
//! well the hypothesis explains the scene. The gazed object's assignment in a clearly best
//! hypothesis wins.

use gaze2act_messages::{PixelBox, PixelPoint};
use image::RgbImage;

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
    /// Scene matching weighed look-alikes (appearance within `twin_margin`) by how well the rest
    /// of the scene agrees with each: `context` other objects matched consistently with
    /// `chosen`, whose hypothesis beat the next by `margin`.
    Scene {
        chosen: usize,
        context: usize,
        margin: f32,
        /// Appearance alone ranked another look-alike first.
        overruled_appearance: bool,
    },
    /// The sparse matches carried the gaze onto `chosen`, another whole object than
    /// appearance picked: `inliers` matches fit one view-to-view map (ego rotated by
    /// `rotation_deg`), `local_matches` of them near the gaze.
    Correspondence {
        chosen: usize,
        inliers: usize,
        local_matches: usize,
        rotation_deg: u32,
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
            Self::Scene {
                context,
                margin,
                overruled_appearance,
                ..
            } => format!(
                "scene: {context} other objects agree, margin {margin:.3}{}",
                if *overruled_appearance {
                    " (over the appearance ranking)"
                } else {
                    ""
                }
            ),
            Self::Correspondence {
                inliers,
                local_matches,
                rotation_deg,
                ..
            } => format!(
                "correspondences: {inliers} matches fit one view-to-view map (ego turned {rotation_deg}°), {local_matches} near the gaze carried it"
            ),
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
                        cosine(f, view.feature(r))
                    } else {
                        f32::NEG_INFINITY
                    }
                })
                .collect()
        })
        .collect();
    // Ego look-alikes of the gazed object: they are the ones the layout must tell apart, so
    // they are not anchors.
    let ref_feature = ego_map.masked_mean(&crop_ref, g.config().min_cell_coverage);
    let ref_area = crop_ref.area().max(1) as f32;
    let mut ego_twins: Vec<usize> = Vec::new();
    if let Some(rf) = &ref_feature {
        let mut by_score: Vec<(usize, f32)> = ego_objects
            .iter()
            .enumerate()
            .filter(|(_, (_, _, m))| (0.4..=2.5).contains(&(m.area() as f32 / ref_area)))
            .map(|(i, (_, f, _))| (i, cosine(rf, f)))
            .filter(|&(_, c)| c >= config.twin_min_cosine)
            .collect();
        by_score.sort_by(|a, b| b.1.total_cmp(&a.1));
        for (i, _) in by_score {
            if ego_twins.len() < MAX_LOOK_ALIKES - 1
                && ego_twins
                    .iter()
                    .all(|&j| !same_object(ego_objects[i].2, ego_objects[j].2, same_iou))
            {
                ego_twins.push(i);
            }
        }
    }
    let mut pairs: Vec<(PixelPoint, PixelPoint)> = Vec::new();
    for (e, row) in sims.iter().enumerate() {
        if ego_twins
            .iter()
            .any(|&t| same_object(ego_objects[t].2, ego_objects[e].2, same_iou))
        {
            continue;
        }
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
    let anchors = pairs;
    tracing::debug!(
        "layout anchors (ego → robot): {:?}",
        anchors
            .iter()
            .map(|(e, r)| format!("({:.0},{:.0})→({:.0},{:.0})", e.u, e.v, r.u, r.v))
            .collect::<Vec<_>>()
    );
    let diagonal = ((view.width as f32).powi(2) + (view.height as f32).powi(2)).sqrt();
    // Each hypothesis assigns the gazed object, and its ego look-alikes, to distinct robot
    // look-alikes; the view-to-view similarity fitted to those pairs plus the anchors must
    // then explain every pair. The layout decides when one assignment of the gazed object
    // explains the scene clearly better than any other.
    let group: Vec<PixelPoint> = std::iter::once(ref_centroid)
        .chain(ego_twins.iter().map(|&i| ego_objects[i].0))
        .collect();
    let targets: Vec<(usize, PixelPoint)> = choice
        .look_alikes
        .iter()
        .take(MAX_LOOK_ALIKES)
        .map(|&k| (k, view.candidates[k].centroid))
        .collect();
    let tau = config.inlier_frac * diagonal;
    let mut best_by_target: Vec<(usize, f32, usize)> = Vec::new();
    for (t_index, &(k, robot_point)) in targets.iter().enumerate() {
        let mut best = f32::INFINITY;
        let mut best_points = 0;
        let mut used = vec![false; targets.len()];
        used[t_index] = true;
        let mut assigned = vec![(ref_centroid, robot_point)];
        assign_twins(
            &group[1..],
            &targets,
            &mut used,
            &mut assigned,
            &mut |pairs: &[(PixelPoint, PixelPoint)], unassigned: usize| {
                let all: Vec<_> = pairs.iter().chain(&anchors).copied().collect();
                if all.len() < 2 {
                    return;
                }
                let Some(cost) = similarity_cost(&all, tau) else {
                    return;
                };
                let cost = cost + unassigned as f32 * tau * tau;
                if cost < best {
                    best = cost;
                    best_points = all.len();
                }
            },
        );
        if best.is_finite() {
            best_by_target.push((k, best, best_points));
        }
    }
    best_by_target.sort_by(|a, b| a.1.total_cmp(&b.1));
    let Some(&(chosen, cost, points)) = best_by_target.first() else {
        return TieBreak::Failed(format!(
            "{} anchors and {} ego look-alikes give fewer than 2 points to fit",
            anchors.len(),
            ego_twins.len()
        ));
    };
    let runner_up = best_by_target.get(1).map_or(f32::INFINITY, |b| b.1);
    let rms = |c: f32| (c / points.max(1) as f32).sqrt();
    tracing::debug!(
        "layout: {} anchors, ego group {:?}, robot look-alikes {:?}, costs {:?}",
        anchors.len(),
        group
            .iter()
            .map(|p| (p.u as i32, p.v as i32))
            .collect::<Vec<_>>(),
        targets
            .iter()
            .map(|(_, p)| (p.u as i32, p.v as i32))
            .collect::<Vec<_>>(),
        best_by_target
            .iter()
            .map(|b| (b.0, rms(b.1)))
            .collect::<Vec<_>>()
    );
    if points < config.min_anchors {
        return TieBreak::Failed(format!(
            "only {points} points (anchors + look-alikes) to fit the layout (need {})",
            config.min_anchors
        ));
    }
    if !(cost <= config.decisive_ratio * runner_up && runner_up - cost >= 0.5 * tau * tau) {
        return TieBreak::Failed(format!(
            "the best assignment fits with {:.0} px rms and the next with {:.0} px: not decisive",
            rms(cost),
            rms(runner_up)
        ));
    }
    TieBreak::Layout {
        chosen,
        anchors: points,
        error_px: rms(cost),
        runner_up_px: rms(runner_up),
    }
}

/// Most robot look-alikes and ego look-alikes a layout hypothesis enumerates.
const MAX_LOOK_ALIKES: usize = 5;

/// An (ego point, robot point) correspondence.
type Pair = (PixelPoint, PixelPoint);
/// Called with the pairs of one assignment and how many twins it left unassigned.
type Visit<'a> = dyn FnMut(&[Pair], usize) + 'a;

/// Calls `visit` with every assignment of `twins` to unused `targets` (or to none), with the
/// pairs assigned so far and how many twins were left unassigned.
fn assign_twins(
    twins: &[PixelPoint],
    targets: &[(usize, PixelPoint)],
    used: &mut [bool],
    assigned: &mut Vec<Pair>,
    visit: &mut Visit<'_>,
) {
    fn go(
        twins: &[PixelPoint],
        targets: &[(usize, PixelPoint)],
        used: &mut [bool],
        assigned: &mut Vec<Pair>,
        unassigned: usize,
        visit: &mut Visit<'_>,
    ) {
        let Some((&twin, rest)) = twins.split_first() else {
            visit(assigned, unassigned);
            return;
        };
        go(rest, targets, used, assigned, unassigned + 1, visit);
        for i in 0..targets.len() {
            if used[i] {
                continue;
            }
            used[i] = true;
            assigned.push((twin, targets[i].1));
            go(rest, targets, used, assigned, unassigned, visit);
            assigned.pop();
            used[i] = false;
        }
    }
    go(twins, targets, used, assigned, 0, visit);
}

/// Fitting cost of the best similarity (rotation, uniform scale, translation) from the first
/// points to the second: the sum of residuals² truncated at `tau`², minimised over the exact
/// fits to every two pairs and the least-squares fit to all (a robust fit: a wrong anchor
/// costs `tau`² and cannot bend the transform). `None` when no two first points differ.
fn similarity_cost(pairs: &[(PixelPoint, PixelPoint)], tau: f32) -> Option<f32> {
    let tau2 = f64::from(tau) * f64::from(tau);
    let cost_of = |fit: Similarity| -> f64 {
        pairs
            .iter()
            .map(|(e, r)| {
                let (px, py) = fit.apply(e);
                ((px - f64::from(r.u)).powi(2) + (py - f64::from(r.v)).powi(2)).min(tau2)
            })
            .sum()
    };
    let mut best: Option<f64> = Similarity::fit(pairs).map(cost_of);
    for i in 0..pairs.len() {
        for j in i + 1..pairs.len() {
            if let Some(fit) = Similarity::fit(&[pairs[i], pairs[j]]) {
                let c = cost_of(fit);
                if best.is_none_or(|b| c < b) {
                    best = Some(c);
                }
            }
        }
    }
    best.map(|c| c as f32)
}

/// `z' = a·(z − me) + mr` on points as complex numbers.
#[derive(Debug, Clone, Copy)]
struct Similarity {
    a: (f64, f64),
    me: (f64, f64),
    mr: (f64, f64),
}

impl Similarity {
    /// Least squares; `None` when the first points coincide.
    fn fit(pairs: &[(PixelPoint, PixelPoint)]) -> Option<Self> {
        let n = pairs.len() as f64;
        let (mut me, mut mr) = ((0.0, 0.0), (0.0, 0.0));
        for (e, r) in pairs {
            me = (me.0 + f64::from(e.u) / n, me.1 + f64::from(e.v) / n);
            mr = (mr.0 + f64::from(r.u) / n, mr.1 + f64::from(r.v) / n);
        }
        let (mut num, mut den) = ((0.0f64, 0.0f64), 0.0f64);
        for (e, r) in pairs {
            let (ex, ey) = (f64::from(e.u) - me.0, f64::from(e.v) - me.1);
            let (rx, ry) = (f64::from(r.u) - mr.0, f64::from(r.v) - mr.1);
            // conj(e) · r
            num = (num.0 + ex * rx + ey * ry, num.1 + ex * ry - ey * rx);
            den += ex * ex + ey * ey;
        }
        (den >= 1.0).then(|| Self {
            a: (num.0 / den, num.1 / den),
            me,
            mr,
        })
    }

    fn apply(&self, p: &PixelPoint) -> (f64, f64) {
        let (ex, ey) = (f64::from(p.u) - self.me.0, f64::from(p.v) - self.me.1);
        (
            self.a.0 * ex - self.a.1 * ey + self.mr.0,
            self.a.0 * ey + self.a.1 * ex + self.mr.1,
        )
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn similarity_explains_a_rotated_constellation_and_not_a_swap() {
        // 180° rotation plus shift and scale, as between facing views.
        let map = |u: f32, v: f32| PixelPoint::new(400.0 - 1.5 * u, 300.0 - 1.5 * v);
        let ego = [(10.0, 20.0), (60.0, 25.0), (110.0, 20.0), (60.0, 90.0)];
        let right: Vec<_> = ego
            .iter()
            .map(|&(u, v)| (PixelPoint::new(u, v), map(u, v)))
            .collect();
        assert!(similarity_cost(&right, 30.0).unwrap() < 1e-3);
        let mut swapped = right.clone();
        swapped.swap(0, 2);
        let (a, b) = (swapped[0].1, swapped[2].1);
        swapped[0].1 = b;
        swapped[2].1 = a;
        assert!(similarity_cost(&swapped, 30.0).unwrap() > 100.0);
    }

    #[test]
    fn enumerates_every_assignment() {
        let twins = [PixelPoint::new(0.0, 0.0), PixelPoint::new(1.0, 0.0)];
        let targets = [
            (7, PixelPoint::new(0.0, 0.0)),
            (8, PixelPoint::new(1.0, 1.0)),
        ];
        let mut count = 0;
        assign_twins(
            &twins,
            &targets,
            &mut [false, false],
            &mut Vec::new(),
            &mut |_, _| count += 1,
        );
        // Each twin: unassigned or one of the free targets → 1 + 2 + 2 + 2 (both assigned).
        assert_eq!(count, 7);
    }
}
