//! Correspondence grounding: sparse matches between the two views, a robust view-to-view
//! homography fitted to them under each candidate in-plane rotation of the ego image, and the
//! gaze carried over by the matches nearest it.
//!
//! The operator often stands across the table from the robot, so the views may differ by up
//! to 180° of in-plane rotation; learned descriptors are not rotation-invariant. The ego image
//! is matched at every rotation in `correspondence.rotations` (exact 90° turns) and the
//! rotation whose matches one homography explains best (confidence-weighted inliers) wins.

use gaze2act_messages::PixelPoint;
use image::RgbImage;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::transfer::{Affine, Homography, PlaneMap};
use crate::PerceptionError;
use crate::matching::{Correspondence, Detail, Matcher, PreparedImage};

/// `correspondence:` in the grounding config. Every key has a default; the thresholds are in
/// image-relative units, the confidences on the matcher's own scale.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CorrespondenceConfig {
    /// In-plane rotations (degrees, multiples of 90) of the ego image tried. Default
    /// [0, 90, 180, 270].
    pub rotations: Vec<u32>,
    /// A match is a homography inlier within this fraction of the robot image diagonal.
    /// Default 0.012 (≈ 10 px at 640×480).
    pub inlier_tol_frac: f32,
    /// RANSAC samples per rotation. Default 300.
    pub ransac_iters: usize,
    /// Fewest inliers for the view-to-view map to count. Default 30: four rotations times
    /// RANSAC find a chance homography through 10–20 of a few dozen loose matches (seen on the
    /// simulator's low-texture views), while real views that match give 100 or more.
    pub min_inliers: usize,
    /// … and fewest as a fraction of the matches. Default 0.3.
    pub min_inlier_ratio: f32,
    /// `p_t` from the inliers nearest the gaze: at most this many … Default 12.
    pub local_matches: usize,
    /// … within this fraction of the ego image's longer side. Default 0.15.
    pub local_radius_frac: f32,
    /// Fewest local inliers for a local map (else the global homography carries the gaze).
    /// Default 4.
    pub min_local_matches: usize,
    /// The carried point is refined by correlating the ego patch, warped into the robot
    /// view's geometry, within this many robot pixels of it (0: no refinement). Default 24:
    /// off the matches' plane (a depth step near the gaze) the local map is off by tens of
    /// pixels, and the patch still finds the point (Middlebury: 70 → 78 of 100 within 5 px
    /// against a radius of 6).
    pub refine_radius_px: u32,
}

impl Default for CorrespondenceConfig {
    fn default() -> Self {
        Self {
            rotations: vec![0, 90, 180, 270],
            inlier_tol_frac: 0.012,
            ransac_iters: 300,
            min_inliers: 30,
            min_inlier_ratio: 0.3,
            local_matches: 12,
            local_radius_frac: 0.15,
            min_local_matches: 4,
            refine_radius_px: 24,
        }
    }
}

impl CorrespondenceConfig {
    pub(crate) fn validate(&self) -> Result<(), PerceptionError> {
        let bad = |what: &str| {
            Err(PerceptionError::Config(format!(
                "grounding.correspondence: {what}"
            )))
        };
        if self.rotations.is_empty() || self.rotations.iter().any(|r| r % 90 != 0 || *r >= 360) {
            return bad("rotations must be a non-empty list of 0, 90, 180, 270");
        }
        if !(self.inlier_tol_frac > 0.0 && self.inlier_tol_frac < 0.5) {
            return bad("inlier_tol_frac must be in (0, 0.5)");
        }
        if self.ransac_iters == 0 || self.min_inliers < 4 || self.min_local_matches < 3 {
            return bad("need ransac_iters ≥ 1, min_inliers ≥ 4, min_local_matches ≥ 3");
        }
        Ok(())
    }
}

/// The matches of one grounding, at the rotation that won.
#[derive(Debug, Clone)]
pub struct ViewMatches {
    /// Ego rotation (degrees) under which the matches were found.
    pub rotation_deg: u32,
    /// Ego pixels are the unrotated ego image's.
    pub matches: Vec<Correspondence>,
    /// Per match: explained by `homography`.
    pub inliers: Vec<bool>,
    /// The ego → robot map, when enough matches agree on one.
    pub(crate) homography: Option<Homography>,
    /// Confidence-weighted inlier count of each rotation tried, for the log.
    pub rotation_scores: Vec<(u32, f32)>,
}

impl ViewMatches {
    pub fn inlier_count(&self) -> usize {
        self.inliers.iter().filter(|&&i| i).count()
    }

    /// Inliers whose ego end is on `ego_mask` and robot end on `robot_mask`: the support the
    /// gazed object's matches give a robot region.
    pub fn support(&self, ego_mask: &crate::Mask, robot_mask: &crate::Mask) -> usize {
        self.matches
            .iter()
            .zip(&self.inliers)
            .filter(|(m, i)| {
                **i && ego_mask.contains_point(m.ego) && robot_mask.contains_point(m.robot)
            })
            .count()
    }

    /// Whether one view-to-view map explains enough of the matches to be trusted.
    pub fn reliable(&self, config: &CorrespondenceConfig) -> bool {
        let n = self.inlier_count();
        self.homography.is_some()
            && n >= config.min_inliers
            && n as f32 >= config.min_inlier_ratio * self.matches.len() as f32
    }

    /// The gaze carried into the robot view: a local map of the matches nearest it, else the
    /// global homography. `None` without a trusted map.
    ///
    /// The local map is fitted robustly to every match near the gaze, not only the global map's
    /// inliers: where the scene is not one plane (depth steps in a stereo pair, objects standing
    /// on a table) the global map's inliers lie on its dominant plane, and the matches that
    /// carry the gaze are its outliers.
    pub fn transfer(
        &self,
        gaze: PixelPoint,
        ego_side: f32,
        robot_diagonal: f32,
        config: &CorrespondenceConfig,
    ) -> Option<Transferred> {
        let global = self.homography.as_ref()?;
        let radius = config.local_radius_frac * ego_side;
        let mut near: Vec<(f32, &Correspondence)> = self
            .matches
            .iter()
            .map(|m| (dist(m.ego, gaze), m))
            .filter(|(d, _)| *d <= radius)
            .collect();
        near.sort_by(|a, b| a.0.total_cmp(&b.0));
        near.truncate(LOCAL_POOL * config.local_matches);
        let tol = LOCAL_TOL * config.inlier_tol_frac * robot_diagonal;
        let global_point = global.apply(gaze);
        let (point, jacobian, local_matches) = match local_map(&near, gaze, tol, config) {
            Some(m) if m.point.u.is_finite() && m.point.v.is_finite() => {
                (m.point, m.jacobian, m.matches)
            }
            _ => (global_point, global.jacobian(gaze), 0),
        };
        (point.u.is_finite() && point.v.is_finite()).then_some(Transferred {
            point,
            global: global_point,
            local_matches,
            jacobian,
        })
    }
}

/// The local pool holds at most this many times `local_matches` matches nearest the gaze.
const LOCAL_POOL: usize = 3;
/// Local inliers are within this fraction of the global inlier tolerance: a local map is
/// close to exact.
const LOCAL_TOL: f32 = 0.5;
/// Minimal samples are drawn among this many matches nearest the gaze (all their triples).
const LOCAL_SAMPLE_FROM: usize = 14;

/// The gaze under a local map.
struct LocalMap {
    point: PixelPoint,
    /// The map's linear part at the gaze.
    jacobian: Option<[[f32; 2]; 2]>,
    /// Matches that fixed it.
    matches: usize,
}

/// A robust local map around `gaze` from `near` (distance to the gaze, match; nearest first).
/// Every affine map through three of the nearest matches is scored by the confidence of the
/// matches it explains to `tol`, each weighted by its closeness to the gaze (near a depth step
/// the layer nearer the gaze wins). The winner's inliers nearest the gaze are refitted
/// (affine). `None` with fewer than `min_local_matches` agreeing.
fn local_map(
    near: &[(f32, &Correspondence)],
    gaze: PixelPoint,
    tol: f32,
    config: &CorrespondenceConfig,
) -> Option<LocalMap> {
    if near.len() < config.min_local_matches {
        return None;
    }
    // Closeness weights on the scale of the neighbourhood itself.
    let scale = near[config.min_local_matches - 1].0.max(1.0);
    let weight: Vec<f32> = near
        .iter()
        .map(|(d, m)| m.confidence / (1.0 + (d / scale).powi(2)))
        .collect();
    let k = near.len().min(LOCAL_SAMPLE_FROM);
    let mut best: Option<(f32, Vec<bool>)> = None;
    for a in 0..k {
        for b in a + 1..k {
            for c in b + 1..k {
                let sample = [a, b, c].map(|i| (near[i].1.ego, near[i].1.robot));
                let Some(map) = Affine::fit(&sample, &()) else {
                    continue;
                };
                // Views of one surface keep its orientation; a degenerate sample gives a
                // near-singular map.
                let Some([[ja, jb], [jc, jd]]) = map.jacobian(gaze) else {
                    continue;
                };
                if ja * jd - jb * jc <= 1e-3 {
                    continue;
                }
                let inliers: Vec<bool> = near
                    .iter()
                    .map(|(_, m)| dist(map.apply(m.ego), m.robot) <= tol)
                    .collect();
                let score: f32 = weight
                    .iter()
                    .zip(&inliers)
                    .filter(|(_, i)| **i)
                    .map(|(w, _)| w)
                    .sum();
                if best.as_ref().is_none_or(|(s, _)| score > *s) {
                    best = Some((score, inliers));
                }
            }
        }
    }
    let (_, inliers) = best?;
    let pairs: Vec<(PixelPoint, PixelPoint)> = near
        .iter()
        .zip(&inliers)
        .filter(|(_, i)| **i)
        .map(|((_, m), _)| (m.ego, m.robot))
        .take(config.local_matches)
        .collect();
    if pairs.len() < config.min_local_matches {
        return None;
    }
    // Affine, also with many matches: a homography fixed by a dozen matches close together is
    // poorly conditioned (on real photos under a homography, 169 → 178 of 180 within 5 px
    // with affine local maps).
    Affine::fit(&pairs, &())
        .map(|a| (a.apply(gaze), a.jacobian(gaze)))
        .map(|(point, jacobian)| LocalMap {
            point,
            jacobian,
            matches: pairs.len(),
        })
}

/// Where the gaze lands in the robot view.
#[derive(Debug, Clone, Copy)]
pub struct Transferred {
    pub point: PixelPoint,
    /// Under the global homography alone.
    pub global: PixelPoint,
    /// Matches the local map used (0: the global one carried it).
    pub local_matches: usize,
    /// The map's linear part at the gaze (ego → robot pixels), for the pixel refinement.
    pub jacobian: Option<[[f32; 2]; 2]>,
}

/// The ego patch around the gaze, warped by a map's linear part into the robot view's geometry
/// (rotation and scale included), zero-mean and unit-norm: what ZNCC compares robot patches
/// with.
pub(crate) struct Template {
    values: Vec<f32>,
}

/// Half the template's side (robot pixels).
const HALF: i32 = 8;

impl Template {
    /// `None` where the map is singular or the patch leaves the ego image or is uniform.
    pub fn warped(
        ego: &image::GrayImage,
        gaze: PixelPoint,
        jacobian: [[f32; 2]; 2],
    ) -> Option<Self> {
        let [[a, b], [c, d]] = jacobian;
        let det = a * d - b * c;
        if det.abs() < 1e-6 || !det.is_finite() {
            return None;
        }
        // Robot offset → ego offset.
        let inv = [[d / det, -b / det], [-c / det, a / det]];
        let side = (2 * HALF + 1) as usize;
        let mut values = Vec::with_capacity(side * side);
        for dy in -HALF..=HALF {
            for dx in -HALF..=HALF {
                let (dx, dy) = (dx as f32, dy as f32);
                let u = gaze.u + inv[0][0] * dx + inv[0][1] * dy;
                let v = gaze.v + inv[1][0] * dx + inv[1][1] * dy;
                values.push(sample(ego, u, v)?);
            }
        }
        Some(Self {
            values: unit_zero_mean(&values)?,
        })
    }
}

/// `p_t` refined to the pixel: the ego patch around the gaze ([`Template`]) correlated (ZNCC)
/// with the robot image within `radius` px of the transferred point. `None` when nothing
/// correlates to `min_zncc` (a uniform or changed surface): the transferred point stands. The
/// point comes with its ZNCC.
pub(crate) fn refine_point(
    template: &Template,
    robot: &image::GrayImage,
    prior: PixelPoint,
    radius: i32,
    min_zncc: f32,
) -> Option<(PixelPoint, f32)> {
    let side = (2 * HALF + 1) as usize;
    let (w, h) = (robot.width() as i32, robot.height() as i32);
    let (pu, pv) = (prior.u.floor() as i32, prior.v.floor() as i32);
    let mut scores = std::collections::HashMap::new();
    let mut best: Option<((i32, i32), f32)> = None;
    let mut patch = Vec::with_capacity(side * side);
    for y in (pv - radius)..=(pv + radius) {
        for x in (pu - radius)..=(pu + radius) {
            if x - HALF < 0 || y - HALF < 0 || x + HALF >= w || y + HALF >= h {
                continue;
            }
            patch.clear();
            for yy in (y - HALF)..=(y + HALF) {
                for xx in (x - HALF)..=(x + HALF) {
                    patch.push(f32::from(robot.get_pixel(xx as u32, yy as u32)[0]));
                }
            }
            let Some(p) = unit_zero_mean(&patch) else {
                continue;
            };
            let z: f32 = template.values.iter().zip(&p).map(|(t, p)| t * p).sum();
            scores.insert((x, y), z);
            if best.is_none_or(|(_, b)| z > b) {
                best = Some(((x, y), z));
            }
        }
    }
    let ((x, y), z) = best.filter(|(_, z)| *z >= min_zncc)?;
    // Sub-pixel: a parabola through each axis's neighbours.
    let offset = |lo: Option<&f32>, hi: Option<&f32>| match (lo, hi) {
        (Some(l), Some(h)) if (l + h - 2.0 * z).abs() > 1e-6 => {
            (0.5 * (l - h) / (l + h - 2.0 * z)).clamp(-0.5, 0.5)
        }
        _ => 0.0,
    };
    let ox = offset(scores.get(&(x - 1, y)), scores.get(&(x + 1, y)));
    let oy = offset(scores.get(&(x, y - 1)), scores.get(&(x, y + 1)));
    Some((PixelPoint::new(x as f32 + 0.5 + ox, y as f32 + 0.5 + oy), z))
}

/// Bilinear sample at pixel-centre coordinates; `None` outside the image.
fn sample(image: &image::GrayImage, u: f32, v: f32) -> Option<f32> {
    let (x, y) = (u - 0.5, v - 0.5);
    let (x0, y0) = (x.floor(), y.floor());
    if x0 < 0.0 || y0 < 0.0 || x0 + 1.0 >= image.width() as f32 || y0 + 1.0 >= image.height() as f32
    {
        return None;
    }
    let (fx, fy) = (x - x0, y - y0);
    let (x0, y0) = (x0 as u32, y0 as u32);
    let p = |dx, dy| f32::from(image.get_pixel(x0 + dx, y0 + dy)[0]);
    Some(
        (p(0, 0) * (1.0 - fx) + p(1, 0) * fx) * (1.0 - fy)
            + (p(0, 1) * (1.0 - fx) + p(1, 1) * fx) * fy,
    )
}

/// Zero mean, unit norm; `None` for a flat patch.
fn unit_zero_mean(values: &[f32]) -> Option<Vec<f32>> {
    let mean = values.iter().sum::<f32>() / values.len() as f32;
    let centred: Vec<f32> = values.iter().map(|v| v - mean).collect();
    let norm = centred.iter().map(|v| v * v).sum::<f32>().sqrt();
    (norm > 1e-3).then(|| centred.iter().map(|v| v / norm).collect())
}

fn dist(a: PixelPoint, b: PixelPoint) -> f32 {
    ((a.u - b.u).powi(2) + (a.v - b.v).powi(2)).sqrt()
}

/// Matches `ego` against a prepared robot image. `first` (the last trusted rotation) is
/// matched at full detail first and ends the search when its map is trusted. Otherwise every
/// configured rotation is matched at coarse detail, scored by how much of it one homography
/// explains, and the winner (and the runner-up if need be) at full detail.
pub fn match_views(
    matcher: &dyn Matcher,
    ego: &RgbImage,
    robot: &PreparedImage,
    config: &CorrespondenceConfig,
    first: Option<u32>,
) -> Result<ViewMatches, PerceptionError> {
    let diagonal = (robot.width as f32).hypot(robot.height as f32);
    let tol = config.inlier_tol_frac * diagonal;
    let full = |rotation: u32, scores: &[(u32, f32)]| -> Result<ViewMatches, PerceptionError> {
        let matches: Vec<Correspondence> =
            rotated_matches(matcher, ego, robot, rotation, Detail::Full)?
                .into_iter()
                .filter(|m| m.confidence >= matcher.min_confidence())
                .collect();
        let (homography, inliers, _) = robust_homography(&matches, tol, config.ransac_iters);
        Ok(ViewMatches {
            rotation_deg: rotation,
            matches,
            inliers,
            homography,
            rotation_scores: scores.to_vec(),
        })
    };
    // The operator stands where they stood: the last trusted rotation at full detail first,
    // and no search when it still gives a trusted map.
    let mut tried: Option<ViewMatches> = None;
    if let Some(r) = first.filter(|r| config.rotations.contains(r)) {
        let view = full(r, &[])?;
        if view.reliable(config) {
            return Ok(view);
        }
        tried = Some(view);
    }
    // Rotations by their coarse score, best first (one rotation: no search). `first` (the
    // last grounding's rotation: an operator stays where they stand) is tried first, and a
    // coarse score that alone clears `min_inliers` ends the search.
    let mut scores: Vec<(u32, f32)> = Vec::with_capacity(config.rotations.len());
    if config.rotations.len() > 1 {
        let mut rotations = config.rotations.clone();
        if let Some(i) = rotations.iter().position(|&r| Some(r) == first) {
            rotations[..=i].rotate_right(1);
        }
        // The coarse ego side (fewer keypoints, half the resolution) against the full robot
        // side, matched by LightGlue: its confidences keep the wrong rotations' chance matches
        // low, which mutual nearest neighbours do not. A looser tolerance, so the right
        // rotation is not lost to the coarse keypoints' spread.
        for r in rotations {
            let matches: Vec<Correspondence> =
                rotated_matches(matcher, ego, robot, r, Detail::Coarse)?;
            let (_, _, score) = robust_homography(&matches, 2.0 * tol, config.ransac_iters);
            tracing::debug!(
                "{}: rotation {r}°: {} coarse matches, inlier weight {score:.1}",
                matcher.name(),
                matches.len()
            );
            scores.push((r, score));
            if score >= config.min_inliers as f32 {
                break;
            }
        }
    } else {
        scores.push((config.rotations[0], 0.0));
    }
    let mut order = scores.clone();
    order.sort_by(|a, b| b.1.total_cmp(&a.1));
    // The best rotation at full detail; the runner-up too when the best gives no trusted map
    // (a close coarse call), keeping whichever explains more.
    let mut best: Option<ViewMatches> = None;
    for &(rotation, _) in order.iter().take(2) {
        let view = match tried.take_if(|v| v.rotation_deg == rotation) {
            Some(v) => ViewMatches {
                rotation_scores: scores.clone(),
                ..v
            },
            None => full(rotation, &scores)?,
        };
        let reliable = view.reliable(config);
        if best
            .as_ref()
            .is_none_or(|b| view.inlier_count() > b.inlier_count())
        {
            best = Some(view);
        }
        if reliable {
            break;
        }
    }
    Ok(best.expect("at least one rotation is tried"))
}

/// `ego` turned by `rotation` and matched against `robot` at `detail`, in the unrotated ego
/// image's pixels.
fn rotated_matches(
    matcher: &dyn Matcher,
    ego: &RgbImage,
    robot: &PreparedImage,
    rotation: u32,
    detail: Detail,
) -> Result<Vec<Correspondence>, PerceptionError> {
    let prepared = matcher.prepare(&rotate(ego, rotation), detail)?;
    Ok(matcher
        .correspond(&prepared, robot)?
        .into_iter()
        .map(|m| Correspondence {
            ego: unrotate(m.ego, rotation, ego.width(), ego.height()),
            ..m
        })
        .collect())
}

/// The ego image turned clockwise by `degrees` (a multiple of 90).
fn rotate(image: &RgbImage, degrees: u32) -> RgbImage {
    match degrees % 360 {
        90 => image::imageops::rotate90(image),
        180 => image::imageops::rotate180(image),
        270 => image::imageops::rotate270(image),
        _ => image.clone(),
    }
}

/// A point of the image turned clockwise by `degrees` back in the original `w`×`h` image
/// (pixel-centre coordinates, so corners map to corners).
fn unrotate(p: PixelPoint, degrees: u32, w: u32, h: u32) -> PixelPoint {
    let (w, h) = (w as f32, h as f32);
    match degrees % 360 {
        // rotate90: original (x, y) → (h - y, x).
        90 => PixelPoint { u: p.v, v: h - p.u },
        180 => PixelPoint {
            u: w - p.u,
            v: h - p.v,
        },
        // rotate270: original (x, y) → (y, w - x).
        270 => PixelPoint { u: w - p.v, v: p.u },
        _ => p,
    }
}

/// RANSAC homography (seeded, so a grounding is repeatable), scored by the inliers'
/// confidence, refitted on its inliers. Maps that mirror the view (no camera pair of one plane
/// does) are skipped.
fn robust_homography(
    matches: &[Correspondence],
    tol: f32,
    iters: usize,
) -> (Option<Homography>, Vec<bool>, f32) {
    let none = (None, vec![false; matches.len()], 0.0);
    if matches.len() < Homography::SAMPLE {
        return none;
    }
    let mut rng = ChaCha8Rng::seed_from_u64(0x6a7e);
    let score_of = |h: &Homography| -> (Vec<bool>, f32) {
        let inliers: Vec<bool> = matches
            .iter()
            .map(|m| dist(h.apply(m.ego), m.robot) <= tol)
            .collect();
        let score = matches
            .iter()
            .zip(&inliers)
            .filter(|(_, i)| **i)
            .map(|(m, _)| m.confidence)
            .sum();
        (inliers, score)
    };
    let mut best: Option<(Homography, Vec<bool>, f32)> = None;
    for _ in 0..iters {
        let mut idx = [0usize; 4];
        for k in 0..4 {
            loop {
                let i = rng.random_range(0..matches.len());
                if !idx[..k].contains(&i) {
                    idx[k] = i;
                    break;
                }
            }
        }
        let sample: Vec<(PixelPoint, PixelPoint)> = idx
            .iter()
            .map(|&i| (matches[i].ego, matches[i].robot))
            .collect();
        let Some(h) = Homography::fit(&sample, &()) else {
            continue;
        };
        if !orientation_kept(&h, &sample) {
            continue;
        }
        let (inliers, score) = score_of(&h);
        if best.as_ref().is_none_or(|b| score > b.2) {
            best = Some((h, inliers, score));
        }
    }
    let Some((h, inliers, score)) = best else {
        return none;
    };
    // Least squares on the inliers, kept only if it explains at least as much.
    let pairs: Vec<(PixelPoint, PixelPoint)> = matches
        .iter()
        .zip(&inliers)
        .filter(|(_, i)| **i)
        .map(|(m, _)| (m.ego, m.robot))
        .collect();
    if let Some(refit) = Homography::fit(&pairs, &()).filter(|r| orientation_kept(r, &pairs)) {
        let (refit_inliers, refit_score) = score_of(&refit);
        if refit_score >= score {
            return (Some(refit), refit_inliers, refit_score);
        }
    }
    (Some(h), inliers, score)
}

/// The map keeps orientation (positive Jacobian determinant) at every sample point.
fn orientation_kept(h: &Homography, pairs: &[(PixelPoint, PixelPoint)]) -> bool {
    pairs.iter().all(|(e, _)| {
        h.jacobian(*e)
            .is_some_and(|[[a, b], [c, d]]| a * d - b * c > 0.0)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p(u: f32, v: f32) -> PixelPoint {
        PixelPoint { u, v }
    }

    #[test]
    fn unrotate_inverts_each_rotation() {
        let img = RgbImage::from_fn(6, 4, |x, y| image::Rgb([x as u8, y as u8, 0]));
        for deg in [0, 90, 180, 270] {
            let r = rotate(&img, deg);
            // Every pixel centre of the rotated image maps back to the pixel it came from.
            for (x, y, px) in r.enumerate_pixels() {
                let q = unrotate(p(x as f32 + 0.5, y as f32 + 0.5), deg, 6, 4);
                let (ox, oy) = (q.u.floor() as u32, q.v.floor() as u32);
                assert_eq!(*img.get_pixel(ox, oy), *px, "{deg}° at ({x}, {y})");
            }
        }
    }

    #[test]
    fn ransac_recovers_a_homography_among_outliers() {
        let truth = |e: PixelPoint| {
            let w = 1.0 + 0.0004 * e.u;
            p(
                (0.8 * e.u - 0.1 * e.v + 40.0) / w,
                (0.15 * e.u + 0.7 * e.v + 25.0) / w,
            )
        };
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let mut matches: Vec<Correspondence> = (0..60)
            .map(|_| {
                let e = p(rng.random_range(0.0..500.0), rng.random_range(0.0..500.0));
                Correspondence {
                    ego: e,
                    robot: truth(e),
                    confidence: 0.9,
                }
            })
            .collect();
        for _ in 0..40 {
            matches.push(Correspondence {
                ego: p(rng.random_range(0.0..500.0), rng.random_range(0.0..500.0)),
                robot: p(rng.random_range(0.0..640.0), rng.random_range(0.0..480.0)),
                confidence: 0.9,
            });
        }
        let (h, inliers, _) = robust_homography(&matches, 3.0, 300);
        let h = h.expect("a map");
        assert!(
            inliers[..60].iter().all(|&i| i),
            "every true match is an inlier"
        );
        assert!(inliers[60..].iter().filter(|&&i| i).count() <= 2);
        let q = h.apply(p(250.0, 250.0));
        let t = truth(p(250.0, 250.0));
        assert!(dist(q, t) < 0.5, "{q:?} vs {t:?}");
    }

    #[test]
    fn the_gaze_off_the_dominant_plane_follows_the_matches_near_it() {
        // A rectified stereo pair: the background (disparity 20) holds most matches and fixes
        // the global map; a foreground object (disparity 45, 60 × 60 px around the gaze) holds
        // a few. The local map must follow the foreground's matches, not the global map's.
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let mut matches = Vec::new();
        let in_front = |e: PixelPoint| (e.u - 300.0).abs() < 30.0 && (e.v - 200.0).abs() < 30.0;
        while matches.len() < 200 {
            let e = p(rng.random_range(60.0..700.0), rng.random_range(20.0..480.0));
            let d = if in_front(e) { 45.0 } else { 20.0 };
            matches.push(Correspondence {
                ego: e,
                robot: p(e.u - d, e.v),
                confidence: 0.9,
            });
        }
        for _ in 0..12 {
            let e = p(
                rng.random_range(275.0..325.0),
                rng.random_range(175.0..225.0),
            );
            matches.push(Correspondence {
                ego: e,
                robot: p(e.u - 45.0, e.v),
                confidence: 0.9,
            });
        }
        let config = CorrespondenceConfig::default();
        let (homography, inliers, _) = robust_homography(&matches, 10.0, 300);
        let view = ViewMatches {
            rotation_deg: 0,
            matches,
            inliers,
            homography,
            rotation_scores: Vec::new(),
        };
        let gaze = p(301.5, 203.5);
        let t = view.transfer(gaze, 741.0, 894.0, &config).expect("a map");
        assert!(
            dist(t.global, p(281.5, 203.5)) < 1.0,
            "the global map is the background's: {:?}",
            t.global
        );
        assert!(t.local_matches >= config.min_local_matches);
        assert!(
            dist(t.point, p(256.5, 203.5)) < 0.5,
            "carried to {:?}",
            t.point
        );
    }
}
