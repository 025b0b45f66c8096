//! Fine matching: where on the chosen object the gaze falls (`p_t`).

use gaze2act_messages::PixelPoint;
use image::{GrayImage, RgbImage};

use super::coarse::Reference;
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
    if config.refine_pixels
        && let Some((p, _)) =
            patch_match(ego, gaze, scale, view, &cand.mask, config.refine_min_zncc)
    {
        point = p;
    }
    if !cand.mask.contains_point(point)
        && let Some((x, y)) = cand.mask.nearest_inside(point)
    {
        point = PixelPoint::new(x as f32 + 0.5, y as f32 + 0.5);
    }
    Ok(point)
}

/// Half-side of the ZNCC template, robot pixels.
const TEMPLATE_HALF: u32 = 8;

/// Where inside `mask` the image patch at the gaze reappears: zero-mean normalised
/// cross-correlation of the ego patch (resampled at scale 1 and at the object's `scale`) at
/// every mask pixel. `None` below `min_zncc` — across very different viewpoints patches don't
/// correlate and the feature match stands — or when the ego patch is flat.
pub(crate) fn patch_match(
    ego: &RgbImage,
    gaze: PixelPoint,
    scale: f32,
    view: &RobotView,
    mask: &crate::Mask,
    min_zncc: f32,
) -> Option<(PixelPoint, f32)> {
    let mut scales = vec![1.0];
    if (scale - 1.0).abs() > 0.15 && scale.is_finite() && scale > 0.0 {
        scales.push(scale);
    }
    let bbox = mask.bbox()?;
    let mut best: Option<(PixelPoint, f32)> = None;
    for s in scales {
        let Some(template) = ego_template(ego, gaze, s) else {
            continue;
        };
        let Some(((x, y), z)) = zncc_search(&template, &view.gray, bbox, Some(mask)) else {
            continue;
        };
        if best.is_none_or(|(_, b)| z > b) {
            best = Some((PixelPoint::new(x as f32 + 0.5, y as f32 + 0.5), z));
        }
    }
    best.filter(|&(_, z)| z >= min_zncc)
}

/// The gaze patch found anywhere in the robot image at scale 1, when the match is strong and
/// unique (the next best peak at least `distinct` lower, outside the template's reach). For
/// views that look alike (stereo rigs, a wearer standing beside the robot) this pins down which
/// candidate holds the gaze; across different viewpoints it finds nothing and changes nothing.
pub(crate) fn global_patch(
    ego: &RgbImage,
    gaze: PixelPoint,
    robot_gray: &GrayImage,
    min_zncc: f32,
    distinct: f32,
) -> Option<(PixelPoint, f32)> {
    let template = ego_template(ego, gaze, 1.0)?;
    let full = gaze2act_messages::PixelBox {
        x0: 0,
        y0: 0,
        x1: robot_gray.width(),
        y1: robot_gray.height(),
    };
    let peaks = zncc_peaks(&template, robot_gray, full)?;
    let ((x, y), z) = peaks.first;
    (z >= min_zncc && z - peaks.second >= distinct)
        .then(|| (PixelPoint::new(x as f32 + 0.5, y as f32 + 0.5), z))
}

/// The best ZNCC position and the best score outside a template's reach of it, from one
/// stride-2 scan, both refined at full resolution.
struct Peaks {
    first: ((i64, i64), f32),
    second: f32,
}

fn zncc_peaks(
    template: &GrayImage,
    image: &GrayImage,
    region: gaze2act_messages::PixelBox,
) -> Option<Peaks> {
    let mut scores: Vec<((i64, i64), f32)> = Vec::new();
    zncc_scan(template, image, region, None, 2, &mut |p, z| {
        scores.push((p, z))
    });
    let &coarse = scores.iter().max_by(|a, b| a.1.total_cmp(&b.1))?;
    let best = refine_peak(template, image, coarse, None);
    let reach = 2 * (template.width() as i64 / 2);
    let second = scores
        .iter()
        .filter(|(p, _)| (p.0 - best.0.0).abs() > reach || (p.1 - best.0.1).abs() > reach)
        .max_by(|a, b| a.1.total_cmp(&b.1))
        // Refined like the first, so that the two compare fairly.
        .map_or(f32::NEG_INFINITY, |&peak| {
            refine_peak(template, image, peak, None).1
        });
    Some(Peaks {
        first: best,
        second,
    })
}

/// The ego patch around the gaze covering `2·TEMPLATE_HALF + 1` robot pixels at `scale`
/// robot pixels per ego pixel; `None` near the ego border.
fn ego_template(ego: &RgbImage, gaze: PixelPoint, scale: f32) -> Option<GrayImage> {
    let side = 2 * TEMPLATE_HALF + 1;
    let ego_half = (TEMPLATE_HALF as f32 + 0.5) / scale;
    if gaze.u - ego_half < 0.0
        || gaze.v - ego_half < 0.0
        || gaze.u + ego_half > ego.width() as f32
        || gaze.v + ego_half > ego.height() as f32
    {
        return None;
    }
    let x0 = (gaze.u - ego_half).floor() as u32;
    let y0 = (gaze.v - ego_half).floor() as u32;
    let n = ((2.0 * ego_half).round() as u32).max(3);
    let (n_w, n_h) = (n.min(ego.width() - x0), n.min(ego.height() - y0));
    let crop = image::imageops::crop_imm(ego, x0, y0, n_w, n_h).to_image();
    let gray = image::imageops::grayscale(&crop);
    Some(image::imageops::resize(
        &gray,
        side,
        side,
        image::imageops::FilterType::Triangle,
    ))
}

/// Best ZNCC of `template` (odd side) centred at pixels of `region` (inside `mask` when
/// given): a stride-2 scan, then the neighbours of the best.
fn zncc_search(
    template: &GrayImage,
    image: &GrayImage,
    region: gaze2act_messages::PixelBox,
    mask: Option<&crate::Mask>,
) -> Option<((i64, i64), f32)> {
    let coarse = best_of(template, image, region, mask, 2)?;
    Some(refine_peak(template, image, coarse, mask))
}

/// A stride-2 peak moved to the best of its full-resolution neighbours (itself if none is
/// better).
fn refine_peak(
    template: &GrayImage,
    image: &GrayImage,
    peak: ((i64, i64), f32),
    mask: Option<&crate::Mask>,
) -> ((i64, i64), f32) {
    let ((x, y), _) = peak;
    let around = gaze2act_messages::PixelBox {
        x0: (x - 1).max(0) as u32,
        y0: (y - 1).max(0) as u32,
        x1: (x + 2).max(0) as u32,
        y1: (y + 2).max(0) as u32,
    };
    match best_of(template, image, around, mask, 1) {
        Some(fine) if fine.1 > peak.1 => fine,
        _ => peak,
    }
}

/// The best-scoring position of one scan.
fn best_of(
    template: &GrayImage,
    image: &GrayImage,
    region: gaze2act_messages::PixelBox,
    mask: Option<&crate::Mask>,
    step: usize,
) -> Option<((i64, i64), f32)> {
    let mut best: Option<((i64, i64), f32)> = None;
    zncc_scan(template, image, region, mask, step, &mut |p, z| {
        if best.is_none_or(|(_, b)| z > b) {
            best = Some((p, z));
        }
    });
    best
}

/// `a · b`, in eight independent lanes so that it vectorises.
fn dot_product(a: &[f32], b: &[f32]) -> f32 {
    let mut lanes = [0f32; 8];
    let (ca, cb) = (a.chunks_exact(8), b.chunks_exact(8));
    let tail: f32 = ca
        .remainder()
        .iter()
        .zip(cb.remainder())
        .map(|(x, y)| x * y)
        .sum();
    for (x, y) in ca.zip(cb) {
        for k in 0..8 {
            lanes[k] += x[k] * y[k];
        }
    }
    lanes.iter().sum::<f32>() + tail
}

/// Calls `visit` with the ZNCC of `template` centred at every `step`-th pixel of `region`
/// (inside `mask` when given) where it fits in the image and the patch is not flat.
fn zncc_scan(
    template: &GrayImage,
    image: &GrayImage,
    region: gaze2act_messages::PixelBox,
    mask: Option<&crate::Mask>,
    step: usize,
    visit: &mut dyn FnMut((i64, i64), f32),
) {
    let t: Vec<f32> = template.as_raw().iter().map(|&v| f32::from(v)).collect();
    let n = t.len() as f32;
    let t_mean = t.iter().sum::<f32>() / n;
    let t_dev: Vec<f32> = t.iter().map(|v| v - t_mean).collect();
    let t_norm = t_dev.iter().map(|v| v * v).sum::<f32>().sqrt();
    if t_norm < 2.0 * n.sqrt() {
        return; // flat template (std < 2 grey levels): nothing to correlate
    }
    let side = template.width() as i64;
    let half = side / 2;
    let (w, h) = (image.width() as i64, image.height() as i64);
    // Window positions whose template fits in the image.
    let (cx0, cy0) = ((region.x0 as i64).max(half), (region.y0 as i64).max(half));
    let (cx1, cy1) = (
        (region.x1 as i64).min(w - side + half + 1),
        (region.y1 as i64).min(h - side + half + 1),
    );
    if cx0 >= cx1 || cy0 >= cy1 {
        return;
    }
    // The pixels the windows cover, as f32 (the dot product then vectorises), with integral
    // images of p and p² so each window's mean and variance cost four lookups.
    let (ox, oy) = (cx0 - half, cy0 - half);
    let (pw, ph) = (
        (cx1 - 1 - half + side - ox) as usize,
        (cy1 - 1 - half + side - oy) as usize,
    );
    let raw = image.as_raw();
    let mut px = vec![0f32; pw * ph];
    let mut integral = vec![(0f64, 0f64); (pw + 1) * (ph + 1)];
    for y in 0..ph {
        let src = &raw[((oy as usize + y) * w as usize + ox as usize)..][..pw];
        let (mut run, mut run2) = (0f64, 0f64);
        for x in 0..pw {
            let p = f32::from(src[x]);
            px[y * pw + x] = p;
            run += f64::from(p);
            run2 += f64::from(p) * f64::from(p);
            let above = integral[y * (pw + 1) + x + 1];
            integral[(y + 1) * (pw + 1) + x + 1] = (above.0 + run, above.1 + run2);
        }
    }
    let s = side as usize;
    let box_sum = |x: usize, y: usize| {
        let at = |xx: usize, yy: usize| integral[yy * (pw + 1) + xx];
        let (a, b, c, d) = (at(x, y), at(x + s, y), at(x, y + s), at(x + s, y + s));
        (d.0 - b.0 - c.0 + a.0, d.1 - b.1 - c.1 + a.1)
    };
    for cy in (cy0..cy1).step_by(step) {
        for cx in (cx0..cx1).step_by(step) {
            if mask.is_some_and(|m| !m.get(cx as u32, cy as u32)) {
                continue;
            }
            let (x0, y0) = ((cx - half - ox) as usize, (cy - half - oy) as usize);
            let mut dot = 0f32;
            for ty in 0..s {
                let row = &px[(y0 + ty) * pw + x0..][..s];
                let trow = &t_dev[ty * s..(ty + 1) * s];
                dot += dot_product(row, trow);
            }
            let (sum, sum2) = box_sum(x0, y0);
            let var = (sum2 - sum * sum / f64::from(n)) as f32;
            if var > 1e-3 {
                visit((cx, cy), dot / (var.sqrt() * t_norm));
            }
        }
    }
}
