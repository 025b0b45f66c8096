//! Coarse-to-fine search for the template's pose in a frame: exhaustive shifts at a coarse
//! pyramid level, then ±1 block per finer level, then a few scales at the finest level used.
//!
//! The cost is the mean over template samples of the mean absolute RGB difference, truncated at
//! `tolerance` so that an occluded part adds a bounded cost; the score is the fraction of samples
//! under the tolerance (1 = all of the object matches, ~0 = it is covered or gone).

use super::pose::Pose;
use super::pyramid::Level;
use super::template::{Sample, Template};

/// The best pose found and its score.
#[derive(Debug, Clone, Copy)]
pub(super) struct Match {
    pub pose: Pose,
    pub score: f32,
}

/// Levels to search and the samples of each.
pub(super) struct Plan {
    /// Finest level matched (0 = full resolution).
    pub fine: u32,
    /// Level of the exhaustive search.
    pub coarse: u32,
    /// Samples per level, index = level (only `fine..=coarse` are filled).
    pub samples: Vec<Vec<Sample>>,
}

/// Coarse level: the first at which the radius spans ≤ 4 blocks, as long as the template keeps
/// at least 12 samples there.
pub(super) fn plan(template: &Template, radius: f32, max_template_px: u32) -> Plan {
    let mut fine = 0u32;
    while (template.area >> (2 * fine)) > max_template_px as usize && fine < 6 {
        fine += 1;
    }
    let mut samples: Vec<Vec<Sample>> = (0..fine).map(|_| Vec::new()).collect();
    samples.push(template.samples(1 << fine));
    let mut coarse = fine;
    while radius / (1u32 << coarse) as f32 > 4.0 && coarse < 6 {
        let next = template.samples(1 << (coarse + 1));
        if next.len() < 12 {
            break;
        }
        samples.push(next);
        coarse += 1;
    }
    Plan {
        fine,
        coarse,
        samples,
    }
}

/// Truncated cost and inlier fraction of `samples` placed by `pose` on `level`.
pub(super) fn evaluate(
    level: &Level,
    samples: &[Sample],
    pose: Pose,
    tolerance: f32,
) -> (f32, f32) {
    if samples.is_empty() {
        return (tolerance, 0.0);
    }
    let (mut cost, mut inliers) = (0f32, 0usize);
    for s in samples {
        let (x, y) = (pose.cx + pose.s * s.dx, pose.cy + pose.s * s.dy);
        let d = level.at(x, y).map_or(tolerance, |c| {
            ((c[0] - s.colour[0]).abs() + (c[1] - s.colour[1]).abs() + (c[2] - s.colour[2]).abs())
                / 3.0
        });
        if d < tolerance {
            cost += d;
            inliers += 1;
        } else {
            cost += tolerance;
        }
    }
    let n = samples.len() as f32;
    (cost / n, inliers as f32 / n)
}

/// Fraction of the samples within `radius` (template pixels) of template point `(px, py)` that
/// match; `None` when no sample lies that close.
pub(super) fn visible_near(
    level: &Level,
    samples: &[Sample],
    pose: Pose,
    (px, py): (f32, f32),
    radius: f32,
    tolerance: f32,
) -> Option<f32> {
    let near: Vec<Sample> = samples
        .iter()
        .filter(|s| (s.dx - px).powi(2) + (s.dy - py).powi(2) <= radius * radius)
        .copied()
        .collect();
    (!near.is_empty()).then(|| evaluate(level, &near, pose, tolerance).1)
}

/// What a search looks for.
pub(super) struct Query<'a> {
    /// Where the template's centre is expected, and at which scale.
    pub start: Pose,
    /// Largest distance of the centre from `start`, pixels.
    pub radius: f32,
    /// Relative scale step tried at the finest level (0: none).
    pub scale_step: f32,
    pub tolerance: f32,
    /// Coarse places refined to the finest level; the best of them wins.
    pub seeds: usize,
    /// Places that must not be returned (look-alikes), within `exclude_radius`.
    pub exclude: &'a [(f32, f32)],
    pub exclude_radius: f32,
}

impl Query<'_> {
    fn excluded(&self, p: Pose) -> bool {
        self.exclude
            .iter()
            .any(|&(x, y)| (p.cx - x).hypot(p.cy - y) <= self.exclude_radius)
    }
}

/// The best pose for the template within the query's radius (`None` only when every place is
/// excluded).
pub(super) fn search(
    levels: &[Level],
    plan: &Plan,
    centre: (f32, f32),
    q: &Query,
) -> Option<Match> {
    search_all(levels, plan, centre, q).into_iter().next()
}

/// Up to `q.seeds` poses at separate places, best (lowest cost) first, from an exhaustive search
/// at the coarse level refined down to the finest level. `levels` is a pyramid from level 0.
pub(super) fn search_all(
    levels: &[Level],
    plan: &Plan,
    centre: (f32, f32),
    q: &Query,
) -> Vec<Match> {
    let (start, radius, tolerance) = (q.start, q.radius, q.tolerance);
    // A slight preference for the predicted place breaks ties on uniform objects.
    let penalty = |p: Pose| {
        let d = ((p.cx - start.cx).powi(2) + (p.cy - start.cy).powi(2)).sqrt();
        0.01 * tolerance * d / radius.max(1.0)
    };
    let coarse = plan.coarse as usize;
    let f = (1u32 << coarse) as f32;
    // Shifts of the template centre that are whole blocks put samples on block centres.
    let t0x = ((start.cx - centre.0) / f).round() * f + centre.0;
    let t0y = ((start.cy - centre.1) / f).round() * f + centre.1;
    let k = (radius / f).ceil() as i32;
    let mut found: Vec<(f32, Pose)> = Vec::with_capacity(((2 * k + 1) * (2 * k + 1)) as usize);
    for ky in -k..=k {
        for kx in -k..=k {
            let pose = Pose {
                cx: t0x + kx as f32 * f,
                cy: t0y + ky as f32 * f,
                s: start.s,
            };
            if q.excluded(pose) {
                continue;
            }
            let (cost, _) = evaluate(&levels[coarse], &plan.samples[coarse], pose, tolerance);
            found.push((cost + penalty(pose), pose));
        }
    }
    found.sort_by(|a, b| a.0.total_cmp(&b.0));
    // Refine the best coarse places that are not neighbours of a better one.
    let mut seeds: Vec<Pose> = Vec::new();
    for (_, p) in &found {
        if seeds
            .iter()
            .all(|o| (o.cx - p.cx).abs() > f * 1.5 || (o.cy - p.cy).abs() > f * 1.5)
        {
            seeds.push(*p);
        }
        if seeds.len() >= q.seeds.max(1) {
            break;
        }
    }
    let fine = plan.fine as usize;
    let mut out: Vec<(f32, Pose)> = Vec::with_capacity(seeds.len());
    for seed in seeds {
        let mut pose = seed;
        for level in (fine..coarse).rev() {
            pose = refine_shift(
                &levels[level],
                &plan.samples[level],
                pose,
                tolerance,
                &penalty,
            )
            .1;
        }
        let result = refine_shift(
            &levels[fine],
            &plan.samples[fine],
            pose,
            tolerance,
            &penalty,
        );
        if !q.excluded(result.1) {
            out.push(result);
        }
    }
    out.sort_by(|a, b| a.0.total_cmp(&b.0));
    // Scales around the start's for the winner only: the cheapest first, then its shifts.
    if q.scale_step > 0.0
        && let Some(first) = out.first_mut()
    {
        let base = first.1;
        let mut best = *first;
        for k in [-2.0f32, -1.0, 1.0, 2.0] {
            let p = Pose {
                s: start.s * (1.0 + q.scale_step / 2.0).powf(k),
                ..base
            };
            let c = evaluate(&levels[fine], &plan.samples[fine], p, tolerance).0 + penalty(p);
            if c < best.0 {
                best = (c, p);
            }
        }
        if best.1.s != base.s {
            best = refine_shift(
                &levels[fine],
                &plan.samples[fine],
                best.1,
                tolerance,
                &penalty,
            );
        }
        if best.0 < first.0 && !q.excluded(best.1) {
            *first = best;
        }
    }
    out.into_iter()
        .map(|(_, pose)| Match {
            pose,
            score: evaluate(&levels[fine], &plan.samples[fine], pose, tolerance).1,
        })
        .collect()
}

/// Best of the 3×3 shifts by one block of `level` around `pose`, with its penalised cost.
fn refine_shift(
    level: &Level,
    samples: &[Sample],
    pose: Pose,
    tolerance: f32,
    penalty: &impl Fn(Pose) -> f32,
) -> (f32, Pose) {
    let f = level.f as f32;
    let mut best = (f32::INFINITY, pose);
    for dy in [0.0, -1.0, 1.0] {
        for dx in [0.0, -1.0, 1.0] {
            let p = Pose {
                cx: pose.cx + dx * f,
                cy: pose.cy + dy * f,
                ..pose
            };
            let c = evaluate(level, samples, p, tolerance).0 + penalty(p);
            if c < best.0 {
                best = (c, p);
            }
        }
    }
    best
}
