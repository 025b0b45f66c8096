//! Shape refinement: the moved mask snapped to the segments of a window around it. Each pixel
//! votes with three cues: whether the moved mask holds it, how much of its segment the moved
//! mask holds, and how object-like its colour is; pixels with a vote ≥ ½ make the new mask.
//!
//! Segments alone would add the table seen through a cup's handle (a hole too small to be its
//! own segment) and drop anti-aliased rims merged with the table; colour alone would add the
//! look-alike next door; the moved mask alone never changes shape.

use gaze2act_messages::PixelBox;
use image::RgbImage;

use super::colour::ColourModel;
use crate::segment::GraphSegmenter;
use crate::{Mask, PerceptionError};

/// What a refinement may keep.
pub(super) struct Rules {
    /// Weight of the moved mask in the vote; the segment and colour cues share the rest.
    pub motion_weight: f32,
    pub max_area_change: f32,
}

/// The moved mask snapped to segments, or `None` when the snapped shape disagrees too much with
/// it (an under-segmented window, an occluder) and the moved mask should be used as it is.
pub(super) fn snap(
    segmenter: &GraphSegmenter,
    frame: &RgbImage,
    moved: &Mask,
    colour: &ColourModel,
    rules: &Rules,
) -> Result<Option<Mask>, PerceptionError> {
    let Some(b) = moved.bbox() else {
        return Ok(None);
    };
    let (fw, fh) = frame.dimensions();
    let margin = (b.width().max(b.height()) / 4).max(6);
    let region = PixelBox {
        x0: b.x0.saturating_sub(margin),
        y0: b.y0.saturating_sub(margin),
        x1: (b.x1 + margin).min(fw),
        y1: (b.y1 + margin).min(fh),
    };
    let (rw, rh) = (region.width(), region.height());
    let maps = segmenter.label_maps(frame, (region.x0, region.y0), (rw, rh))?;
    let Some(map) = maps.first() else {
        return Ok(None);
    };
    // Per label: pixels, pixels inside the moved mask.
    let mut stats = vec![(0u32, 0u32); map.count];
    let label_of = |x: u32, y: u32| {
        let wx = ((x - region.x0) as usize * map.width / rw as usize).min(map.width - 1);
        let wy = ((y - region.y0) as usize * map.height / rh as usize).min(map.height - 1);
        map.labels[wy * map.width + wx] as usize
    };
    let raw = frame.as_raw();
    for y in region.y0..region.y1 {
        for x in region.x0..region.x1 {
            let s = &mut stats[label_of(x, y)];
            s.0 += 1;
            s.1 += u32::from(moved.get(x, y));
        }
    }
    let inside: Vec<f32> = stats
        .iter()
        .map(|&(n, inside)| if n > 0 { inside as f32 / n as f32 } else { 0.0 })
        .collect();
    let wm = rules.motion_weight;
    let wo = (1.0 - wm) / 2.0;
    let mut snapped = Mask::new(fw, fh);
    for y in region.y0..region.y1 {
        for x in region.x0..region.x1 {
            let i = (y as usize * fw as usize + x as usize) * 3;
            let vote = wm * f32::from(u8::from(moved.get(x, y)))
                + wo * inside[label_of(x, y)]
                + wo * colour.object_probability(&raw[i..i + 3]);
            if vote >= 0.5 {
                snapped.set(x, y, true);
            }
        }
    }
    let (a, m) = (snapped.area() as f32, moved.area() as f32);
    let plausible =
        a > 0.0 && (a - m).abs() <= rules.max_area_change * m && snapped.iou(moved) >= 0.6;
    Ok(plausible.then_some(snapped))
}
