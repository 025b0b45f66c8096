//! Binary masks as plain bitmaps: what the algorithms work on. [`RleMask`] is the wire form.

use gaze2act_messages::{PixelBox, PixelPoint, RleMask};

use crate::PerceptionError;

/// A binary mask over an image, one byte per pixel (0 outside, 1 inside), row-major.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Mask {
    width: u32,
    height: u32,
    bits: Vec<u8>,
}

impl Mask {
    /// An all-outside mask.
    pub fn new(width: u32, height: u32) -> Self {
        Self {
            width,
            height,
            bits: vec![0; width as usize * height as usize],
        }
    }

    /// From per-pixel values, non-zero meaning inside.
    pub fn from_bitmap(width: u32, height: u32, pixels: &[u8]) -> Result<Self, PerceptionError> {
        let expected = width as usize * height as usize;
        if pixels.len() != expected {
            return Err(PerceptionError::MaskSize {
                what: "bitmap",
                expected: (width, height),
                got: format!("{} pixels", pixels.len()),
            });
        }
        Ok(Self {
            width,
            height,
            bits: pixels.iter().map(|&p| u8::from(p != 0)).collect(),
        })
    }

    /// From a predicate over pixel coordinates.
    pub fn from_fn(width: u32, height: u32, mut inside: impl FnMut(u32, u32) -> bool) -> Self {
        let mut bits = Vec::with_capacity(width as usize * height as usize);
        for y in 0..height {
            for x in 0..width {
                bits.push(u8::from(inside(x, y)));
            }
        }
        Self {
            width,
            height,
            bits,
        }
    }

    /// From an 8-bit image (e.g. a mask PNG), inside where the value is ≥ 128.
    pub fn from_gray(image: &image::GrayImage) -> Self {
        Self {
            width: image.width(),
            height: image.height(),
            bits: image.as_raw().iter().map(|&p| u8::from(p >= 128)).collect(),
        }
    }

    pub fn from_rle(rle: &RleMask) -> Self {
        let bits = rle
            .to_bitmap()
            .into_iter()
            .map(|p| u8::from(p != 0))
            .collect();
        Self {
            width: rle.width(),
            height: rle.height(),
            bits,
        }
    }

    /// The wire form; fails only for a zero-sized mask.
    pub fn to_rle(&self) -> Result<RleMask, PerceptionError> {
        RleMask::from_bitmap(self.width, self.height, &self.bits).map_err(|e| {
            PerceptionError::MaskSize {
                what: "mask",
                expected: (self.width, self.height),
                got: e.to_string(),
            }
        })
    }

    /// 8-bit image, 255 inside: the format of `--out-mask` files.
    pub fn to_gray(&self) -> image::GrayImage {
        image::GrayImage::from_raw(
            self.width,
            self.height,
            self.bits.iter().map(|&b| b * 255).collect(),
        )
        .unwrap_or_else(|| image::GrayImage::new(self.width, self.height))
    }

    pub fn width(&self) -> u32 {
        self.width
    }

    pub fn height(&self) -> u32 {
        self.height
    }

    /// One byte per pixel, 1 inside.
    pub fn bits(&self) -> &[u8] {
        &self.bits
    }

    pub fn get(&self, x: u32, y: u32) -> bool {
        x < self.width && y < self.height && self.bits[self.index(x, y)] != 0
    }

    pub fn set(&mut self, x: u32, y: u32, inside: bool) {
        if x < self.width && y < self.height {
            let i = self.index(x, y);
            self.bits[i] = u8::from(inside);
        }
    }

    /// Whether a sub-pixel point falls on an inside pixel.
    pub fn contains_point(&self, p: PixelPoint) -> bool {
        p.pixel_in(self.width, self.height)
            .is_some_and(|(x, y)| self.get(x, y))
    }

    fn index(&self, x: u32, y: u32) -> usize {
        y as usize * self.width as usize + x as usize
    }

    pub fn area(&self) -> usize {
        self.bits.iter().filter(|&&b| b != 0).count()
    }

    pub fn is_empty(&self) -> bool {
        self.bits.iter().all(|&b| b == 0)
    }

    /// Tight box, exclusive max corner; `None` when empty.
    pub fn bbox(&self) -> Option<PixelBox> {
        let w = self.width as usize;
        let (mut x0, mut y0, mut x1, mut y1) = (usize::MAX, usize::MAX, 0, 0);
        for (y, row) in self.bits.chunks_exact(w.max(1)).enumerate() {
            let Some(first) = row.iter().position(|&b| b != 0) else {
                continue;
            };
            let last = row.iter().rposition(|&b| b != 0).unwrap_or(first);
            x0 = x0.min(first);
            x1 = x1.max(last + 1);
            y0 = y0.min(y);
            y1 = y + 1;
        }
        (x0 != usize::MAX).then(|| PixelBox {
            x0: x0 as u32,
            y0: y0 as u32,
            x1: x1 as u32,
            y1: y1 as u32,
        })
    }

    /// Mean pixel position (pixel centres); `None` when empty.
    pub fn centroid(&self) -> Option<PixelPoint> {
        let w = self.width as usize;
        let (mut sx, mut sy, mut n) = (0f64, 0f64, 0usize);
        for (i, &b) in self.bits.iter().enumerate() {
            if b != 0 {
                sx += (i % w) as f64;
                sy += (i / w) as f64;
                n += 1;
            }
        }
        (n > 0).then(|| PixelPoint::new((sx / n as f64 + 0.5) as f32, (sy / n as f64 + 0.5) as f32))
    }

    /// Intersection over union; 0 for two empty masks or masks of different sizes.
    pub fn iou(&self, other: &Mask) -> f32 {
        if self.width != other.width || self.height != other.height {
            return 0.0;
        }
        let (mut inter, mut union) = (0usize, 0usize);
        for (&a, &b) in self.bits.iter().zip(&other.bits) {
            inter += usize::from(a & b);
            union += usize::from(a | b);
        }
        if union == 0 {
            0.0
        } else {
            inter as f32 / union as f32
        }
    }

    /// Fraction of `self` that lies inside `other`.
    pub fn fraction_inside(&self, other: &Mask) -> f32 {
        let area = self.area();
        if area == 0 || self.width != other.width || self.height != other.height {
            return 0.0;
        }
        let inter: usize = self
            .bits
            .iter()
            .zip(&other.bits)
            .map(|(&a, &b)| usize::from(a & b))
            .sum();
        inter as f32 / area as f32
    }

    /// The inside pixel nearest to `p` (itself when inside); `None` when the mask is empty.
    pub fn nearest_inside(&self, p: PixelPoint) -> Option<(u32, u32)> {
        if let Some((x, y)) = p
            .pixel_in(self.width, self.height)
            .filter(|&(x, y)| self.get(x, y))
        {
            return Some((x, y));
        }
        let w = self.width as usize;
        self.bits
            .iter()
            .enumerate()
            .filter(|(_, b)| **b != 0)
            .map(|(i, _)| ((i % w) as u32, (i / w) as u32))
            .min_by(|a, b| {
                let d = |q: &(u32, u32)| {
                    let (dx, dy) = (q.0 as f32 + 0.5 - p.u, q.1 as f32 + 0.5 - p.v);
                    dx * dx + dy * dy
                };
                d(a).total_cmp(&d(b))
            })
    }

    /// The mask moved by whole pixels; what leaves the image is dropped.
    pub fn translated(&self, dx: i32, dy: i32) -> Mask {
        let (w, h) = (self.width as i64, self.height as i64);
        Mask::from_fn(self.width, self.height, |x, y| {
            let (sx, sy) = (x as i64 - dx as i64, y as i64 - dy as i64);
            sx >= 0 && sy >= 0 && sx < w && sy < h && self.bits[(sy * w + sx) as usize] != 0
        })
    }

    /// Nearest-neighbour resampling to another size (e.g. labels computed at a lower resolution).
    pub fn resized(&self, width: u32, height: u32) -> Mask {
        let (sw, sh) = (self.width as u64, self.height as u64);
        Mask::from_fn(width, height, |x, y| {
            let sx = ((x as u64 * 2 + 1) * sw / (width as u64 * 2)).min(sw - 1);
            let sy = ((y as u64 * 2 + 1) * sh / (height as u64 * 2)).min(sh - 1);
            self.bits[(sy * sw + sx) as usize] != 0
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rle_round_trip_and_geometry() {
        let m = Mask::from_fn(10, 8, |x, y| (2..5).contains(&x) && (3..7).contains(&y));
        assert_eq!(m.area(), 12);
        assert_eq!(Mask::from_rle(&m.to_rle().unwrap()), m);
        let b = m.bbox().unwrap();
        assert_eq!((b.x0, b.y0, b.x1, b.y1), (2, 3, 5, 7));
        let c = m.centroid().unwrap();
        assert!((c.u - 3.5).abs() < 1e-4 && (c.v - 5.0).abs() < 1e-4);
        assert!(m.contains_point(PixelPoint::new(2.5, 3.1)));
        assert!(!m.contains_point(PixelPoint::new(f32::NAN, 3.1)));
        assert_eq!(m.iou(&m), 1.0);
        assert_eq!(m.translated(1, 0).iou(&m), 8.0 / 16.0);
        assert_eq!(m.nearest_inside(PixelPoint::new(0.2, 0.2)), Some((2, 3)));
        assert_eq!(m.resized(20, 16).area(), 48);
    }

    #[test]
    fn empty_mask_has_no_box() {
        let m = Mask::new(4, 4);
        assert!(m.is_empty() && m.bbox().is_none() && m.centroid().is_none());
    }
}
