//! The mask tracker (paper §3.2; docs/ARCHITECTURE.md, "Segmentation"): after a trigger, follows each slot's
//! mask `m_t` and fixation point `p_t` through the robot frames until the slot is re-triggered.
//!
//! Per slot and frame, only a window around the target is touched:
//! 1. **Motion**: the object's colour template (the pixels under its mask) is searched for
//!    around the constant-velocity prediction, coarse to fine over a box-filtered pyramid of the
//!    window, with a truncated colour difference that an occluder cannot dominate, and a few
//!    scales at the finest level. The score is the fraction of template pixels that match.
//! 2. **Shape**: with a promptable segmenter configured (`tracker.segmenter`), the moved mask
//!    prompts it ([`Segmenter::at_mask`]) and its answer is the new mask when the two agree.
//!    Otherwise the moved mask is snapped to a graph segmentation of the window around it:
//!    segments mostly inside it whose colours are more like the object's than the surrounding
//!    ring's (colour histograms) make the new mask.
//! 3. **Point**: `p_t` is carried by the motion, then re-found within a few pixels by matching
//!    the patch around it at grounding time; `point_in_mask` needs it inside the new mask and
//!    its neighbourhood visible.
//! 4. **Occlusion**: a score under `track_min_score` (e.g. the hand covers the object) holds
//!    the last mask as [`TargetStatus::Held`] for `hold_s`, then reports
//!    [`TargetStatus::Lost`], searching a wider window until the object matches again. The
//!    appearance model learns only from frames that match well, so it does not learn the hand.

mod synthetic;
pub use synthetic::{bilinear, clean_plate};
mod colour;
mod config;
mod matcher;
mod pose;
mod pyramid;
mod refine;
mod template;

use std::collections::BTreeMap;

pub use config::TrackerConfig;
use gaze2act_messages::{PixelBox, PixelPoint, TargetStatus};
use image::RgbImage;

use self::colour::ColourModel;
use self::matcher::{Match, Query};
use self::pose::Pose;
use self::template::{Sample, Template};
use crate::segment::{GraphSegmenter, GraphSegmenterConfig, Segmenter};
use crate::{Mask, PerceptionError};

/// One slot's target in a frame, as [`MaskTracker::update`] reports it.
#[derive(Debug, Clone, PartialEq)]
pub struct TrackedTarget {
    pub slot: u8,
    /// `Tracked` (found in this frame), `Held` (not seen for at most `hold_s`; the last mask) or
    /// `Lost` (not seen for longer; the last mask).
    pub status: TargetStatus,
    /// `m_t`, sized like the frame.
    pub mask: Mask,
    pub bbox: PixelBox,
    /// `p_t`, when the slot was given one.
    pub point: Option<PixelPoint>,
    /// `p_t` lies on an inside pixel of `mask` and the object is visible there (false while a
    /// hand covers it, and always false when `Lost`): the heatmap and gaze token may use it.
    pub point_in_mask: bool,
    /// Fraction of the object's template that matched in this frame, 0–1 (for `Held`/`Lost`,
    /// the best match found, which was too weak).
    pub score: f32,
    /// Stamp of the last frame the object was seen in (or of its grounding).
    pub last_seen_ns: u64,
}

/// Follows the masks of any number of target slots through frames of one camera.
pub struct MaskTracker {
    config: TrackerConfig,
    segmenter: GraphSegmenter,
    /// `tracker.segmenter`, when configured.
    prompted: Option<Box<dyn Segmenter>>,
    slots: BTreeMap<u8, Slot>,
}

/// What the tracker keeps of one slot.
struct Slot {
    size: (u32, u32),
    mask: Mask,
    bbox: PixelBox,
    template: Template,
    colour: ColourModel,
    /// The template's pose in the last frame.
    pose: Pose,
    /// Motion of the template centre in the last frame, pixels per frame.
    velocity: (f32, f32),
    point: Option<PointTrack>,
    /// Template-centre places of look-alikes near the target, found when it was grounded and
    /// when it was last covered: re-acquisition does not take them.
    lookalikes: Vec<(f32, f32)>,
    /// The object's scale now relative to grounding time.
    scale: f32,
    /// The mask's area at grounding time, pixels: a prompted segmenter's answer must stay near
    /// it (times `scale`²), which bounds how far its errors compound from frame to frame.
    grounded_area: f32,
    seen: bool,
    score: f32,
    last_seen_ns: u64,
}

/// `p_t` and the patch around it at grounding time.
struct PointTrack {
    at: PixelPoint,
    in_mask: bool,
    /// Object pixels within `ANCHOR_RADIUS` of the grounded point, relative to it.
    anchor: Vec<Sample>,
}

/// Radius of the patch `p_t` is re-found with, pixels at grounding scale.
const ANCHOR_RADIUS: f32 = 5.0;

impl MaskTracker {
    pub fn new(config: TrackerConfig) -> Result<Self, PerceptionError> {
        config.validate()?;
        let segmenter = GraphSegmenter::new(GraphSegmenterConfig {
            max_side: 256,
            thresholds: vec![config.refine_threshold],
            min_segment_px: 6,
            ..GraphSegmenterConfig::default()
        })?;
        let prompted = config.segmenter.as_ref().map(|c| c.build()).transpose()?;
        Ok(Self {
            config,
            segmenter,
            prompted,
            slots: BTreeMap::new(),
        })
    }

    pub fn config(&self) -> &TrackerConfig {
        &self.config
    }

    /// Slots being tracked, ascending.
    pub fn slots(&self) -> impl Iterator<Item = u8> + '_ {
        self.slots.keys().copied()
    }

    /// Starts or replaces `slot` from a grounding (`mask`, `point`) made on `frame`. Fails, and
    /// leaves the slot as it was, when the mask is empty or not sized like the frame, or the
    /// point is not a finite point of the frame.
    pub fn set_target(
        &mut self,
        slot: u8,
        frame: &RgbImage,
        mask: Mask,
        point: Option<PixelPoint>,
        stamp_ns: u64,
    ) -> Result<(), PerceptionError> {
        let size = frame.dimensions();
        if size.0 == 0 || size.1 == 0 {
            return Err(PerceptionError::EmptyImage {
                what: "tracker frame",
                width: size.0,
                height: size.1,
            });
        }
        if (mask.width(), mask.height()) != size {
            return Err(PerceptionError::MaskSize {
                what: "tracker target mask",
                expected: size,
                got: format!("{}×{} (slot {slot})", mask.width(), mask.height()),
            });
        }
        let Some(bbox) = mask.bbox() else {
            return Err(PerceptionError::Invalid {
                what: "tracker target",
                reason: format!("slot {slot}: the mask is empty; there is nothing to track"),
            });
        };
        if let Some(p) = point
            && p.pixel_in(size.0, size.1).is_none()
        {
            return Err(PerceptionError::Invalid {
                what: "tracker target",
                reason: format!(
                    "slot {slot}: point ({}, {}) is not a finite point of the {}×{} frame",
                    p.u, p.v, size.0, size.1
                ),
            });
        }
        let template = Template::cut(frame, &mask, bbox);
        let colour = ColourModel::measure(frame, &mask, ring(bbox, size));
        let grounded_area = mask.area() as f32;
        let point = point.map(|at| PointTrack {
            at,
            in_mask: mask.contains_point(at),
            anchor: anchor_patch(frame, &mask, at),
        });
        let pose = Pose::identity(template.centre);
        let lookalikes = scan_lookalikes(&self.config, &template, pose, frame);
        self.slots.insert(
            slot,
            Slot {
                size,
                mask,
                bbox,
                template,
                colour,
                pose,
                velocity: (0.0, 0.0),
                point,
                lookalikes,
                scale: 1.0,
                grounded_area,
                seen: true,
                score: 1.0,
                last_seen_ns: stamp_ns,
            },
        );
        Ok(())
    }

    /// Stops tracking `slot` (nothing happens when it is not tracked).
    pub fn clear(&mut self, slot: u8) {
        self.slots.remove(&slot);
    }

    /// Follows every slot into `frame`, in slot order. Fails, changing no slot, when the frame's
    /// size differs from a slot's.
    pub fn update(
        &mut self,
        frame: &RgbImage,
        stamp_ns: u64,
    ) -> Result<Vec<TrackedTarget>, PerceptionError> {
        let size = frame.dimensions();
        if let Some((id, slot)) = self.slots.iter().find(|(_, s)| s.size != size) {
            return Err(PerceptionError::Invalid {
                what: "tracker frame",
                reason: format!(
                    "the frame is {}×{} but slot {id} was set on {}×{} frames; re-trigger the slot \
                     on frames of the new size (or clear it)",
                    size.0, size.1, slot.size.0, slot.size.1
                ),
            });
        }
        let mut out = Vec::with_capacity(self.slots.len());
        for (&id, slot) in &mut self.slots {
            out.push(step(
                &self.config,
                &self.segmenter,
                self.prompted.as_deref(),
                id,
                slot,
                frame,
                stamp_ns,
            )?);
        }
        Ok(out)
    }
}

/// Follows one slot into `frame`.
fn step(
    config: &TrackerConfig,
    segmenter: &GraphSegmenter,
    prompted: Option<&dyn Segmenter>,
    id: u8,
    slot: &mut Slot,
    frame: &RgbImage,
    stamp_ns: u64,
) -> Result<TrackedTarget, PerceptionError> {
    let hold_ns = (f64::from(config.hold_s) * 1e9) as u64;
    let lost = !slot.seen && stamp_ns.saturating_sub(slot.last_seen_ns) > hold_ns;
    let radius = config.search_radius_px * if lost { config.lost_search_scale } else { 1.0 };
    let start = if slot.seen {
        Pose {
            cx: slot.pose.cx + slot.velocity.0,
            cy: slot.pose.cy + slot.velocity.1,
            ..slot.pose
        }
    } else {
        slot.pose
    };
    let plan = matcher::plan(&slot.template, radius, config.max_template_px);
    let region = search_window(&slot.template, start, radius, 2 << plan.coarse, slot.size);
    let levels = pyramid::pyramid(frame, region, plan.coarse + 1);
    let query = Query {
        start,
        radius,
        scale_step: config.scale_step,
        tolerance: config.match_tolerance,
        seeds: if slot.seen { 3 } else { 5 },
        exclude: if slot.seen { &[] } else { &slot.lookalikes },
        exclude_radius: exclusion_radius(&slot.template, start.s),
    };
    let found = matcher::search(&levels, &plan, slot.template.centre, &query).unwrap_or(Match {
        pose: start,
        score: 0.0,
    });
    let threshold = if slot.seen {
        config.track_min_score
    } else {
        config.reacquire_min_score
    };
    let moved = (found.score >= threshold)
        .then(|| carry_mask(&slot.mask, slot.pose, found.pose))
        .filter(|m| !m.is_empty());
    let fine = &levels[plan.fine as usize];
    let fine_samples = &plan.samples[plan.fine as usize];
    let Some(moved) = moved else {
        // Not seen: hold the last mask where it was.
        if slot.seen {
            slot.lookalikes = scan_lookalikes(config, &slot.template, slot.pose, frame);
        }
        slot.seen = false;
        slot.velocity = (0.0, 0.0);
        slot.score = found.score;
        let held = stamp_ns.saturating_sub(slot.last_seen_ns) <= hold_ns;
        let status = if held {
            TargetStatus::Held
        } else {
            TargetStatus::Lost
        };
        if let Some(p) = &slot.point {
            let visible = held
                && point_visible(config, &slot.template, slot.pose, fine, fine_samples, p.at)
                && slot.mask.contains_point(p.at);
            if let Some(p) = &mut slot.point {
                p.in_mask = visible;
            }
        }
        return Ok(report(id, status, slot));
    };

    let scale = slot.scale * found.pose.s / slot.pose.s;
    let reshaped = match prompted {
        Some(p) => p.at_mask(frame, &moved)?.filter(|m| {
            let expected = slot.grounded_area * scale * scale;
            m.iou(&moved) >= config.segmenter_min_iou
                && within_ratio(m.area() as f32, expected, config.segmenter_max_area_change)
        }),
        None => None,
    };
    let mask = if let Some(mask) = reshaped {
        mask
    } else if config.refine {
        let rules = refine::Rules {
            motion_weight: config.refine_motion_weight,
            max_area_change: config.refine_max_area_change,
        };
        refine::snap(segmenter, frame, &moved, &slot.colour, &rules)?.unwrap_or(moved)
    } else {
        moved
    };
    let Some(bbox) = mask.bbox() else {
        return Ok(report(id, TargetStatus::Tracked, slot));
    };
    if let Some(p) = &mut slot.point {
        follow_point(config, p, scale, slot.pose, &found, &levels[0], &mask);
    }
    slot.scale = scale;
    if let Some(p) = &slot.point {
        let visible = point_visible(config, &slot.template, found.pose, fine, fine_samples, p.at);
        if let Some(p) = &mut slot.point {
            p.in_mask &= visible;
        }
    }
    slot.velocity = if slot.seen {
        (found.pose.cx - slot.pose.cx, found.pose.cy - slot.pose.cy)
    } else {
        (0.0, 0.0)
    };
    if found.score >= config.update_min_score
        && (found.score < config.refresh_below_score || config.refresh_below_score >= 1.0)
    {
        let rate = config.appearance_rate;
        slot.template = slot.template.blended(frame, &mask, bbox, found.pose, rate);
        let colour = ColourModel::measure(frame, &mask, ring(bbox, slot.size));
        slot.colour.blend(&colour, rate);
        slot.pose = Pose::identity(slot.template.centre);
    } else {
        slot.pose = found.pose;
    }
    slot.mask = mask;
    slot.bbox = bbox;
    slot.seen = true;
    slot.score = found.score;
    slot.last_seen_ns = stamp_ns;
    Ok(report(id, TargetStatus::Tracked, slot))
}

/// Whether `value` is within a factor `1 + change` of `expected`, either way.
fn within_ratio(value: f32, expected: f32, change: f32) -> bool {
    let limit = 1.0 + change;
    expected > 0.0 && value <= expected * limit && value * limit >= expected
}

fn report(id: u8, status: TargetStatus, slot: &Slot) -> TrackedTarget {
    TrackedTarget {
        slot: id,
        status,
        mask: slot.mask.clone(),
        bbox: slot.bbox,
        point: slot.point.as_ref().map(|p| p.at),
        point_in_mask: status != TargetStatus::Lost
            && slot.point.as_ref().is_some_and(|p| p.in_mask),
        score: slot.score,
        last_seen_ns: slot.last_seen_ns,
    }
}

/// The frame region the search may look at: the template's box placed by `start`, grown by the
/// radius and `pad` pixels, clipped to the frame.
fn search_window(
    template: &Template,
    start: Pose,
    radius: f32,
    pad: u32,
    size: (u32, u32),
) -> PixelBox {
    let b = template.bbox;
    let (x0, y0) = start.to_frame(template.centre, b.x0 as f32, b.y0 as f32);
    let (x1, y1) = start.to_frame(template.centre, b.x1 as f32, b.y1 as f32);
    let grow = radius * (1.0 + 0.2) + pad as f32;
    let clamp = |v: f32, hi: u32| v.max(0.0).min(hi as f32) as u32;
    PixelBox {
        x0: clamp((x0 - grow).floor(), size.0),
        y0: clamp((y0 - grow).floor(), size.1),
        x1: clamp((x1 + grow).ceil(), size.0),
        y1: clamp((y1 + grow).ceil(), size.1),
    }
}

/// How close to a look-alike's place a candidate counts as that look-alike: half the
/// template's size.
fn exclusion_radius(template: &Template, scale: f32) -> f32 {
    let b = template.bbox;
    (0.5 * b.width().max(b.height()) as f32 * scale).max(4.0)
}

/// Places in `frame`, within the lost-search radius of `target` but away from it, where the
/// template matches well enough to be re-acquired: look-alikes.
fn scan_lookalikes(
    config: &TrackerConfig,
    template: &Template,
    target: Pose,
    frame: &RgbImage,
) -> Vec<(f32, f32)> {
    let radius = config.search_radius_px * config.lost_search_scale;
    let plan = matcher::plan(template, radius, config.max_template_px);
    let region = search_window(
        template,
        target,
        radius,
        2 << plan.coarse,
        frame.dimensions(),
    );
    let levels = pyramid::pyramid(frame, region, plan.coarse + 1);
    let exclude = [(target.cx, target.cy)];
    let query = Query {
        start: target,
        radius,
        scale_step: 0.0,
        tolerance: config.match_tolerance,
        seeds: 6,
        exclude: &exclude,
        exclude_radius: exclusion_radius(template, target.s),
    };
    matcher::search_all(&levels, &plan, template.centre, &query)
        .into_iter()
        .filter(|m| m.score >= config.reacquire_min_score)
        .map(|m| (m.pose.cx, m.pose.cy))
        .collect()
}

/// The background ring the colour model compares the object with: the box grown by half its
/// size (at least 8 px), clipped to the frame.
fn ring(b: PixelBox, size: (u32, u32)) -> PixelBox {
    let m = (b.width().max(b.height()) / 2).max(8);
    PixelBox {
        x0: b.x0.saturating_sub(m),
        y0: b.y0.saturating_sub(m),
        x1: (b.x1 + m).min(size.0),
        y1: (b.y1 + m).min(size.1),
    }
}

/// `mask`, placed by `from`, carried to where `to` places the template (nearest neighbour).
fn carry_mask(mask: &Mask, from: Pose, to: Pose) -> Mask {
    let (w, h) = (mask.width(), mask.height());
    let mut out = Mask::new(w, h);
    let Some(b) = mask.bbox() else {
        return out;
    };
    let (x0, y0) = to.carry(from, b.x0 as f32, b.y0 as f32);
    let (x1, y1) = to.carry(from, b.x1 as f32, b.y1 as f32);
    let clamp = |v: f32, hi: u32| v.max(0.0).min(hi as f32) as u32;
    for y in clamp(y0.floor() - 1.0, h)..clamp(y1.ceil() + 1.0, h) {
        for x in clamp(x0.floor() - 1.0, w)..clamp(x1.ceil() + 1.0, w) {
            let (sx, sy) = from.carry(to, x as f32 + 0.5, y as f32 + 0.5);
            if sx >= 0.0 && sy >= 0.0 && mask.get(sx as u32, sy as u32) {
                out.set(x, y, true);
            }
        }
    }
    out
}

/// The object's pixels around `p` on the grounding frame, relative to `p`.
fn anchor_patch(frame: &RgbImage, mask: &Mask, p: PixelPoint) -> Vec<Sample> {
    let r = ANCHOR_RADIUS;
    let raw = frame.as_raw();
    let w = frame.width() as usize;
    let mut out = Vec::new();
    let (x0, y0) = (
        (p.u - r).floor().max(0.0) as u32,
        (p.v - r).floor().max(0.0) as u32,
    );
    for y in y0..((p.v + r).ceil() as u32).min(frame.height()) {
        for x in x0..((p.u + r).ceil() as u32).min(frame.width()) {
            let (dx, dy) = (x as f32 + 0.5 - p.u, y as f32 + 0.5 - p.v);
            if dx * dx + dy * dy > r * r || !mask.get(x, y) {
                continue;
            }
            let i = (y as usize * w + x as usize) * 3;
            out.push(Sample {
                dx,
                dy,
                colour: [
                    f32::from(raw[i]),
                    f32::from(raw[i + 1]),
                    f32::from(raw[i + 2]),
                ],
            });
        }
    }
    out
}

/// Moves `p_t` with the object from `from` to `found`, re-finds it against its grounding patch
/// within `point_search_px`, and keeps it on the mask.
fn follow_point(
    config: &TrackerConfig,
    p: &mut PointTrack,
    scale: f32,
    from: Pose,
    found: &Match,
    full: &pyramid::Level,
    mask: &Mask,
) {
    let (u, v) = found.pose.carry(from, p.at.u, p.at.v);
    let mut at = PixelPoint::new(u, v);
    let r = config.point_search_px as i32;
    if r > 0 && p.anchor.len() >= 8 {
        let tol = config.match_tolerance;
        let cost = |q: PixelPoint| {
            let pose = Pose {
                cx: q.u,
                cy: q.v,
                s: scale,
            };
            matcher::evaluate(full, &p.anchor, pose, tol).0
        };
        let here = cost(at);
        let mut best = (here, at);
        for dy in -r..=r {
            for dx in -r..=r {
                let q = PixelPoint::new(at.u + dx as f32, at.v + dy as f32);
                let c = cost(q);
                if c < best.0 {
                    best = (c, q);
                }
            }
        }
        // Only a clear improvement moves it: on uniform parts every shift costs the same.
        if best.0 < 0.8 * here && here - best.0 > 1.0 {
            at = best.1;
        }
    }
    p.in_mask = mask.contains_point(at);
    if !p.in_mask
        && let Some((x, y)) = mask.nearest_inside(at)
    {
        let q = PixelPoint::new(x as f32 + 0.5, y as f32 + 0.5);
        if (q.u - at.u).hypot(q.v - at.v) <= 2.5 {
            at = q;
            p.in_mask = true;
        }
    }
    p.at = at;
}

/// Whether the object is visible around frame point `at` (the template placed by `pose`
/// matches there), i.e. not covered by a hand.
fn point_visible(
    config: &TrackerConfig,
    template: &Template,
    pose: Pose,
    level: &pyramid::Level,
    samples: &[Sample],
    at: PixelPoint,
) -> bool {
    let (tx, ty) = pose.to_template(template.centre, at.u, at.v);
    let rel = (tx - template.centre.0, ty - template.centre.1);
    let radius = (config.point_patch_px as f32).max(level.f as f32);
    matcher::visible_near(level, samples, pose, rel, radius, config.match_tolerance)
        .is_some_and(|f| f >= 0.5)
}
