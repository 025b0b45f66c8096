//! The object's appearance template: its colours inside its mask at full resolution, and the
//! sparse sample sets matched at each pyramid level.

use gaze2act_messages::PixelBox;
use image::RgbImage;

use super::pose::Pose;
use crate::Mask;

/// One template sample: a position relative to the template centre (full-resolution pixels) and
/// the colour there.
#[derive(Debug, Clone, Copy)]
pub(super) struct Sample {
    pub dx: f32,
    pub dy: f32,
    pub colour: [f32; 3],
}

/// Colours of the frame over the mask's box, and which of them are the object.
#[derive(Debug, Clone)]
pub(super) struct Template {
    pub bbox: PixelBox,
    /// Centre of `bbox`, full-resolution pixels: the origin of sample positions.
    pub centre: (f32, f32),
    colour: Vec<[f32; 3]>,
    inside: Vec<bool>,
    /// Mask pixels (how many samples level 0 would have).
    pub area: usize,
}

impl Template {
    /// From the frame under `mask` (non-empty, sized like the frame).
    pub fn cut(frame: &RgbImage, mask: &Mask, bbox: PixelBox) -> Self {
        let raw = frame.as_raw();
        let fw = frame.width() as usize;
        let mut colour = Vec::with_capacity(bbox.width() as usize * bbox.height() as usize);
        let mut inside = Vec::with_capacity(colour.capacity());
        for y in bbox.y0..bbox.y1 {
            for x in bbox.x0..bbox.x1 {
                let i = (y as usize * fw + x as usize) * 3;
                colour.push([
                    f32::from(raw[i]),
                    f32::from(raw[i + 1]),
                    f32::from(raw[i + 2]),
                ]);
                inside.push(mask.get(x, y));
            }
        }
        let area = inside.iter().filter(|&&b| b).count();
        Self {
            bbox,
            centre: (
                (bbox.x0 + bbox.x1) as f32 / 2.0,
                (bbox.y0 + bbox.y1) as f32 / 2.0,
            ),
            colour,
            inside,
            area,
        }
    }

    /// The template learnt from a new frame: the old one carried by `pose` (its placement in
    /// `frame`) into `mask`'s box and blended with the frame by `rate`; pixels the old one did
    /// not cover take the frame's colour.
    pub fn blended(
        &self,
        frame: &RgbImage,
        mask: &Mask,
        bbox: PixelBox,
        pose: Pose,
        rate: f32,
    ) -> Self {
        let mut next = Self::cut(frame, mask, bbox);
        if rate >= 1.0 {
            return next;
        }
        let tw = self.bbox.width() as i64;
        let th = self.bbox.height() as i64;
        let bw = bbox.width() as usize;
        for y in bbox.y0..bbox.y1 {
            for x in bbox.x0..bbox.x1 {
                let i = (y - bbox.y0) as usize * bw + (x - bbox.x0) as usize;
                if !next.inside[i] {
                    continue;
                }
                let (sx, sy) = pose.to_template(self.centre, x as f32 + 0.5, y as f32 + 0.5);
                let (ox, oy) = (
                    sx.floor() as i64 - i64::from(self.bbox.x0),
                    sy.floor() as i64 - i64::from(self.bbox.y0),
                );
                if ox < 0 || oy < 0 || ox >= tw || oy >= th {
                    continue;
                }
                let j = (oy * tw + ox) as usize;
                if self.inside[j] {
                    let (new, old) = (next.colour[i], self.colour[j]);
                    next.colour[i] = std::array::from_fn(|k| rate * new[k] + (1.0 - rate) * old[k]);
                }
            }
        }
        next
    }

    /// Samples for level factor `f`: the means of `f × f` blocks (aligned like the frame's
    /// pyramid) that the mask covers fully, or at least half when too few are full.
    pub fn samples(&self, f: u32) -> Vec<Sample> {
        let b = self.bbox;
        let (bx0, by0) = ((b.x0 / f) * f, (b.y0 / f) * f);
        let bw = b.width() as usize;
        let mut full = Vec::new();
        let mut half = Vec::new();
        let mut y = by0;
        while y < b.y1 {
            let mut x = bx0;
            while x < b.x1 {
                let (mut acc, mut n, mut ins) = ([0f32; 3], 0u32, 0u32);
                for py in y.max(b.y0)..(y + f).min(b.y1) {
                    for px in x.max(b.x0)..(x + f).min(b.x1) {
                        let i = (py - b.y0) as usize * bw + (px - b.x0) as usize;
                        let c = self.colour[i];
                        for k in 0..3 {
                            acc[k] += c[k];
                        }
                        n += 1;
                        ins += u32::from(self.inside[i]);
                    }
                }
                let cells = f * f;
                if ins * 2 >= cells && n > 0 {
                    let s = Sample {
                        dx: x as f32 + f as f32 / 2.0 - self.centre.0,
                        dy: y as f32 + f as f32 / 2.0 - self.centre.1,
                        colour: acc.map(|a| a / n as f32),
                    };
                    if ins == cells {
                        full.push(s);
                    }
                    half.push(s);
                }
                x += f;
            }
            y += f;
        }
        if full.len() >= 16 { full } else { half }
    }
}
