//! A label image (one component id per pixel) at a working resolution, and the masks it yields
//! at the full image resolution.

use crate::Mask;

/// Component ids per pixel of a `width × height` working image that stands for a
/// `full_width × full_height` original.
#[derive(Debug, Clone)]
pub struct LabelMap {
    pub width: usize,
    pub height: usize,
    pub full_width: u32,
    pub full_height: u32,
    /// Top-left of the labelled region in the original image (non-zero for crops).
    pub offset: (u32, u32),
    /// Size of the labelled region in original pixels.
    pub region: (u32, u32),
    pub labels: Vec<u32>,
    pub count: usize,
    /// A label that is not a region of its own (the background of a blob map).
    pub background: Option<u32>,
    /// Mean working-image colour per label (segmentations only; empty for derived maps).
    pub mean_rgb: Vec<[f32; 3]>,
}

/// One component's statistics at working resolution.
#[derive(Debug, Clone, Copy)]
pub struct Component {
    pub label: u32,
    pub area: usize,
    /// Working-resolution box, exclusive max.
    pub bbox: (usize, usize, usize, usize),
}

impl LabelMap {
    pub fn components(&self) -> Vec<Component> {
        let mut comps: Vec<Component> = (0..self.count as u32)
            .map(|label| Component {
                label,
                area: 0,
                bbox: (usize::MAX, usize::MAX, 0, 0),
            })
            .collect();
        for y in 0..self.height {
            for x in 0..self.width {
                let c = &mut comps[self.labels[y * self.width + x] as usize];
                c.area += 1;
                c.bbox.0 = c.bbox.0.min(x);
                c.bbox.1 = c.bbox.1.min(y);
                c.bbox.2 = c.bbox.2.max(x + 1);
                c.bbox.3 = c.bbox.3.max(y + 1);
            }
        }
        comps
    }

    pub fn label_at(&self, x: u32, y: u32) -> Option<u32> {
        let (ox, oy) = self.offset;
        if x < ox || y < oy || x >= ox + self.region.0 || y >= oy + self.region.1 {
            return None;
        }
        let wx = ((x - ox) as usize * self.width / self.region.0 as usize).min(self.width - 1);
        let wy = ((y - oy) as usize * self.height / self.region.1 as usize).min(self.height - 1);
        Some(self.labels[wy * self.width + wx])
    }

    /// The component as a full-resolution mask (nearest-neighbour), visiting only its box.
    pub fn mask(&self, c: &Component) -> Mask {
        let mut mask = Mask::new(self.full_width, self.full_height);
        let (ox, oy) = self.offset;
        let (rw, rh) = (self.region.0 as usize, self.region.1 as usize);
        // Original pixels whose working pixel lies in the component's box.
        let x0 = (c.bbox.0 * rw).div_ceil(self.width);
        let x1 = (c.bbox.2 * rw).div_ceil(self.width).min(rw);
        let y0 = (c.bbox.1 * rh).div_ceil(self.height);
        let y1 = (c.bbox.3 * rh).div_ceil(self.height).min(rh);
        for y in y0..y1 {
            let wy = (y * self.height / rh).min(self.height - 1);
            let row = &self.labels[wy * self.width..(wy + 1) * self.width];
            for x in x0..x1 {
                let wx = (x * self.width / rw).min(self.width - 1);
                if row[wx] == c.label {
                    mask.set(ox + x as u32, oy + y as u32, true);
                }
            }
        }
        mask
    }
}
