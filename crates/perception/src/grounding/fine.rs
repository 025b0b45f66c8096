//! Fine matching: where on the chosen object the gaze falls (`p_t`).

use gaze2act_messages::PixelPoint;
use image::{GrayImage, RgbImage};

use super::coarse::{Reference, grow};
use super::{Candidate, Grounder, RobotView};
use crate::PerceptionError;
use crate::features::extract_region;

/// `p_t`: argmax of the neighbourhood feature's similarity inside the candidate, sub-cell
/// interpolated, optionally refined by ZNCC, and kept inside the mask.
pub(crate) fn locate(
    g: &Grounder,
    ego: &RgbImage,
    gaze: PixelPoint,
    reference: &Reference,
    robot: &RgbImage,
    view: &RobotView,
    cand: &Candidate,
) -> Result<PixelPoint, PerceptionError> {
    let config = g.config();
    let robot_map = &view.features;
    // Robot pixels per ego pixel on this object: zoom the ego so its cells cover what a robot
    // cell covers.
    let scale = (cand.area as f32 / reference.mask.area().max(1) as f32).sqrt();
    let patch = g.features().patch_px() as f32;
    let zoom = (scale * patch / robot_map.cell_px.0).clamp(0.1, 16.0);
    let ego_map = extract_region(g.features(), ego, reference.region, zoom)?;
    let (gx, gy) = ego_map.cell_of(gaze);
    let query = ego_map.neighbourhood_mean(gx, gy, config.fine_radius as usize);
    let sims = robot_map.similarity(&query);
    let coverage = robot_map.coverage(&cand.mask);
    let threshold = if coverage.iter().any(|&c| c >= 0.5) {
        0.5
    } else {
        f32::MIN_POSITIVE
    };
    let Some(best) = (0..sims.len())
        .filter(|&i| coverage[i] >= threshold)
        .max_by(|&a, &b| sims[a].total_cmp(&sims[b]))
    else {
        return cand
            .mask
            .centroid()
            .ok_or_else(|| PerceptionError::Invalid {
                what: "candidate",
                reason: "empty mask".into(),
            });
    };
    let (w, h) = (robot_map.grid_w, robot_map.grid_h);
    let (bx, by) = (best % w, best / w);
    let valid = |x: i64, y: i64| {
        x >= 0
            && y >= 0
            && (x as usize) < w
            && (y as usize) < h
            && coverage[y as usize * w + x as usize] > 0.0
    };
    let at = |x: i64, y: i64| sims[y as usize * w + x as usize];
    let offset = |d: (i64, i64)| -> f32 {
        let (x, y) = (bx as i64, by as i64);
        if !valid(x - d.0, y - d.1) || !valid(x + d.0, y + d.1) {
            return 0.0;
        }
        let (l, c, r) = (at(x - d.0, y - d.1), at(x, y), at(x + d.0, y + d.1));
        let denom = l - 2.0 * c + r;
        if denom < -1e-6 {
            (0.5 * (l - r) / denom).clamp(-0.5, 0.5)
        } else {
            0.0
        }
    };
    let mut point = robot_map.cell_centre(bx as f32 + offset((1, 0)), by as f32 + offset((0, 1)));
    if config.refine_pixels {
        let radius = robot_map.cell_px.0.max(robot_map.cell_px.1);
        if let Some(p) = refine_zncc(
            ego,
            gaze,
            scale,
            robot,
            point,
            radius,
            config.refine_min_zncc,
        ) {
            point = p;
        }
    }
    if !cand.mask.contains_point(point) {
        if let Some((x, y)) = cand.mask.nearest_inside(point) {
            point = PixelPoint::new(x as f32 + 0.5, y as f32 + 0.5);
        }
    }
    Ok(point)
}

/// Searches ±`radius` robot pixels around `around` for the patch that best matches (zero-mean
/// normalised cross-correlation) the ego patch at the gaze, resampled by `scale`. Accepted only
/// above `min_zncc`: across very different viewpoints the patches don't correlate and the
/// feature match stands.
fn refine_zncc(
    ego: &RgbImage,
    gaze: PixelPoint,
    scale: f32,
    robot: &RgbImage,
    around: PixelPoint,
    radius: f32,
    min_zncc: f32,
) -> Option<PixelPoint> {
    let half = radius.ceil().max(4.0) as i64;
    let side = (2 * half + 1) as u32;
    // Template: ego pixels around the gaze covering `side` robot pixels.
    let ego_half = (half as f32 + 0.5) / scale;
    let region = gaze2act_messages::PixelBox {
        x0: (gaze.u - ego_half).floor().max(0.0) as u32,
        y0: (gaze.v - ego_half).floor().max(0.0) as u32,
        x1: ((gaze.u + ego_half).ceil() as u32).min(ego.width()),
        y1: ((gaze.v + ego_half).ceil() as u32).min(ego.height()),
    };
    let expected = (2.0 * ego_half).ceil() as u32;
    if region.width() + 1 < expected || region.height() + 1 < expected {
        return None; // too close to the ego border for a full template
    }
    let crop =
        image::imageops::crop_imm(ego, region.x0, region.y0, region.width(), region.height())
            .to_image();
    let gray = image::imageops::grayscale(&crop);
    let template =
        image::imageops::resize(&gray, side, side, image::imageops::FilterType::Triangle);
    let robot_gray = image::imageops::grayscale(robot);
    let window = grow(
        gaze2act_messages::PixelBox {
            x0: around.u.max(0.0) as u32,
            y0: around.v.max(0.0) as u32,
            x1: around.u.max(0.0) as u32 + 1,
            y1: around.v.max(0.0) as u32 + 1,
        },
        0.0,
        robot.width(),
        robot.height(),
    );
    let (best, score) = zncc_search(
        &template,
        &robot_gray,
        (window.x0 as i64, window.y0 as i64),
        half,
    )?;
    (score >= min_zncc).then(|| PixelPoint::new(best.0 as f32 + 0.5, best.1 as f32 + 0.5))
}

/// Best ZNCC of `template` (odd side) centred at pixels within ±`radius` of `centre`.
fn zncc_search(
    template: &GrayImage,
    image: &GrayImage,
    centre: (i64, i64),
    radius: i64,
) -> Option<((i64, i64), f32)> {
    let t_half = (template.width() / 2) as i64;
    let t: Vec<f32> = template.as_raw().iter().map(|&v| f32::from(v)).collect();
    let t_mean = t.iter().sum::<f32>() / t.len() as f32;
    let t_dev: Vec<f32> = t.iter().map(|v| v - t_mean).collect();
    let t_norm = t_dev.iter().map(|v| v * v).sum::<f32>().sqrt();
    if t_norm < 1e-3 * t.len() as f32 {
        return None; // flat template: nothing to correlate
    }
    let (w, h) = (image.width() as i64, image.height() as i64);
    let px = image.as_raw();
    let side = template.width() as i64;
    let mut best: Option<((i64, i64), f32)> = None;
    let mut patch = vec![0f32; t.len()];
    for cy in centre.1 - radius..=centre.1 + radius {
        for cx in centre.0 - radius..=centre.0 + radius {
            let (x0, y0) = (cx - t_half, cy - t_half);
            if x0 < 0 || y0 < 0 || x0 + side > w || y0 + side > h {
                continue;
            }
            for ty in 0..side {
                let row = ((y0 + ty) * w + x0) as usize;
                for tx in 0..side as usize {
                    patch[ty as usize * side as usize + tx] = f32::from(px[row + tx]);
                }
            }
            let mean = patch.iter().sum::<f32>() / patch.len() as f32;
            let (mut dot, mut norm) = (0f32, 0f32);
            for (p, td) in patch.iter().zip(&t_dev) {
                let d = p - mean;
                dot += d * td;
                norm += d * d;
            }
            if norm <= 0.0 {
                continue;
            }
            let score = dot / (norm.sqrt() * t_norm);
            if best.is_none_or(|(_, s)| score > s) {
                best = Some(((cx, cy), score));
            }
        }
    }
    best
}
