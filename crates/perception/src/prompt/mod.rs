//! The visual prompt (paper §3.3, App. "Gaze Prompt Design"): a contour along the boundary of each
//! target slot's mask `m_t` and a Gaussian heatmap inside `m_t` centred at `p_t`, drawn in place on
//! the robot frame before the policy sees it.
//!
//! Pixel contract of [`render_prompts`]:
//! - Only pixels covered by a prompt change: the contour band (see [`ContourPlacement`]) and the
//!   mask pixels whose centre lies within `heatmap_cutoff_sigmas · sigma_px` of `p_t`. Every other
//!   byte of the frame is left as it was; the work is confined to each mask's bounding box grown by
//!   the band, and the heatmap's disc.
//! - Per slot the heatmap is blended first and the contour painted over it, so the contour colour
//!   is exact. Slots are drawn in the order given; a later slot paints over an earlier one.
//! - The heatmap is drawn only when the mode asks for it, `point` is given and finite, the caller
//!   says `point_in_mask`, *and* the point really falls on an inside pixel; otherwise the slot's
//!   [`HeatmapStatus`] says why not. An empty mask draws nothing for its slot.
//! - A mask whose size differs from the frame's is an error, and nothing at all is drawn.

mod colormap;
mod config;
mod contour;
mod heatmap;

use gaze2act_messages::{PixelBox, PixelPoint};
use image::RgbImage;

pub use config::{ColourMap, ContourPlacement, PromptConfig, PromptMode};

use crate::{Mask, PerceptionError};

/// One target slot's prompt input: its mask `m_t` and, when grounded, its fixation `p_t`.
#[derive(Debug, Clone, Copy)]
pub struct SlotPrompt<'a> {
    /// Target slot; picks the contour colour from [`PromptConfig::slot_colours`].
    pub slot: u8,
    /// The slot's mask, the size of the frame.
    pub mask: &'a Mask,
    /// Fixation point in frame pixels, if any.
    pub point: Option<PixelPoint>,
    /// The producer's verdict that `p_t ∈ m_t` (e.g. the tracker's validity check). The renderer
    /// also checks the point against the mask itself and draws the heatmap only when both agree.
    pub point_in_mask: bool,
}

impl<'a> SlotPrompt<'a> {
    /// A prompt whose `point_in_mask` is computed from the mask.
    pub fn new(slot: u8, mask: &'a Mask, point: Option<PixelPoint>) -> Self {
        let point_in_mask = point.is_some_and(|p| mask.contains_point(p));
        Self {
            slot,
            mask,
            point,
            point_in_mask,
        }
    }
}

/// Whether a slot's heatmap was drawn, and if not, why.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HeatmapStatus {
    Drawn,
    /// The mode has no heatmap (`contour`, `none`).
    NotRequested,
    /// The mask is empty.
    EmptyMask,
    /// No fixation point was given.
    NoPoint,
    /// The point has a NaN or infinite coordinate.
    PointNotFinite,
    /// The caller flagged the point as not in the mask (`point_in_mask: false`).
    FlaggedOutside,
    /// The caller said `point_in_mask`, but the point does not fall on an inside pixel.
    PointOutsideMask,
}

/// What was drawn for one slot.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SlotOutcome {
    pub slot: u8,
    /// The mask had no inside pixel, so nothing was drawn for this slot.
    pub empty_mask: bool,
    /// Pixels painted with the contour colour.
    pub contour_pixels: usize,
    /// Mask pixels inside the heatmap's disc that were blended.
    pub heatmap_pixels: usize,
    pub heatmap: HeatmapStatus,
}

/// Per-slot outcomes of one [`render_prompts`] call, in input order.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct RenderStats {
    pub slots: Vec<SlotOutcome>,
}

impl RenderStats {
    /// Pixels written (a pixel in both contour and heatmap counts twice).
    pub fn pixels_written(&self) -> usize {
        self.slots
            .iter()
            .map(|s| s.contour_pixels + s.heatmap_pixels)
            .sum()
    }

    /// Slots whose mask was empty.
    pub fn empty_slots(&self) -> impl Iterator<Item = u8> + '_ {
        self.slots.iter().filter(|s| s.empty_mask).map(|s| s.slot)
    }
}

/// Draws each slot's prompt onto `image` in place, as `config` says (see the module docs for the
/// pixel contract). Fails, drawing nothing, when the config is invalid or a mask's size differs
/// from the image's.
pub fn render_prompts(
    image: &mut RgbImage,
    prompts: &[SlotPrompt<'_>],
    config: &PromptConfig,
) -> Result<RenderStats, PerceptionError> {
    config.validate()?;
    let size = image.dimensions();
    let mask_size = |m: &Mask| (m.width(), m.height());
    if let Some(p) = prompts.iter().find(|p| mask_size(p.mask) != size) {
        return Err(PerceptionError::PromptMaskSize {
            slot: p.slot,
            mask: mask_size(p.mask),
            image: size,
        });
    }
    let mode = config.mode;
    let lut = colormap::lut(config.colour_map);
    let split = config.contour_placement.split(config.thickness_px);
    let mut stats = RenderStats {
        slots: Vec::with_capacity(prompts.len()),
    };
    for prompt in prompts {
        let mut outcome = SlotOutcome {
            slot: prompt.slot,
            empty_mask: false,
            contour_pixels: 0,
            heatmap_pixels: 0,
            heatmap: HeatmapStatus::NotRequested,
        };
        let Some(bbox) = tight_box(prompt.mask) else {
            outcome.empty_mask = true;
            if mode.draws_heatmap() {
                outcome.heatmap = HeatmapStatus::EmptyMask;
            }
            tracing::trace!(slot = prompt.slot, "empty mask: no prompt drawn");
            stats.slots.push(outcome);
            continue;
        };
        if mode == PromptMode::None {
            stats.slots.push(outcome);
            continue;
        }
        if mode.draws_heatmap() {
            outcome.heatmap = heatmap_status(prompt);
            if let (HeatmapStatus::Drawn, Some(p)) = (outcome.heatmap, prompt.point) {
                let params = heatmap::HeatmapParams {
                    sigma: config.sigma_px,
                    cutoff_sigmas: config.heatmap_cutoff_sigmas,
                    alpha: config.heatmap_alpha,
                    lut,
                };
                outcome.heatmap_pixels = heatmap::draw_heatmap(image, prompt.mask, bbox, p, params);
            }
        }
        if mode.draws_contour() {
            let colour = config.slot_colour(prompt.slot);
            outcome.contour_pixels = contour::draw_contour(image, prompt.mask, bbox, split, colour);
        }
        stats.slots.push(outcome);
    }
    Ok(stats)
}

fn heatmap_status(prompt: &SlotPrompt<'_>) -> HeatmapStatus {
    match prompt.point {
        None => HeatmapStatus::NoPoint,
        Some(p) if !p.is_finite() => HeatmapStatus::PointNotFinite,
        Some(_) if !prompt.point_in_mask => HeatmapStatus::FlaggedOutside,
        Some(p) if !prompt.mask.contains_point(p) => {
            tracing::trace!(
                slot = prompt.slot,
                ?p,
                "point_in_mask set but the point is outside"
            );
            HeatmapStatus::PointOutsideMask
        }
        Some(_) => HeatmapStatus::Drawn,
    }
}

/// The mask's tight box (exclusive max), or `None` when empty. Rows are searched 16 bytes at a
/// time, which matters: this scan of the whole mask is most of a frame's cost.
fn tight_box(mask: &Mask) -> Option<PixelBox> {
    let w = mask.width() as usize;
    if w == 0 {
        return None;
    }
    let (mut x0, mut x1) = (usize::MAX, 0);
    let (mut y0, mut y1) = (None, 0);
    for (y, row) in mask.bits().chunks_exact(w).enumerate() {
        let Some(first) = first_nonzero(row) else {
            continue;
        };
        let last = last_nonzero(row).unwrap_or(first);
        x0 = x0.min(first);
        x1 = x1.max(last + 1);
        y0.get_or_insert(y);
        y1 = y + 1;
    }
    y0.map(|y0| PixelBox {
        x0: x0 as u32,
        y0: y0 as u32,
        x1: x1 as u32,
        y1: y1 as u32,
    })
}

const LANES: usize = 16;

fn lanes_zero(chunk: &[u8]) -> bool {
    let mut word = [0u8; LANES];
    word.copy_from_slice(chunk);
    u128::from_ne_bytes(word) == 0
}

fn first_nonzero(row: &[u8]) -> Option<usize> {
    let chunks = row.chunks_exact(LANES);
    let tail = chunks.remainder();
    for (k, chunk) in chunks.enumerate() {
        if !lanes_zero(chunk) {
            return chunk.iter().position(|&b| b != 0).map(|i| k * LANES + i);
        }
    }
    let start = row.len() - tail.len();
    tail.iter().position(|&b| b != 0).map(|i| start + i)
}

fn last_nonzero(row: &[u8]) -> Option<usize> {
    let chunks = row.rchunks_exact(LANES);
    let head = chunks.remainder();
    for (k, chunk) in chunks.enumerate() {
        if !lanes_zero(chunk) {
            let start = row.len() - (k + 1) * LANES;
            return chunk.iter().rposition(|&b| b != 0).map(|i| start + i);
        }
    }
    head.iter().rposition(|&b| b != 0)
}

#[cfg(test)]
mod tests;
