//! Binary masks as plain bitmaps: what the algorithms work on. [`RleMask`] is the wire form.

use gaze2act_messages::{PixelBox, PixelPoint, RleMask};

use crate::PerceptionError;

/// A binary mask over an image, one byte per pixel (0 outside, 1 inside), row-major.
#[derive(Debug, Clone)]
pub struct Mask {
    width: u32,
    height: u32,
    bits: Vec<u8>,
    /// A box (x0, y0, x1, y1, exclusive) that contains every inside pixel, possibly loosely:
    /// the geometry below only visits it, which keeps small masks in big frames cheap.
    bounds: [u32; 4],
    /// Inside pixel count, kept up to date by every constructor and [`Mask::set`]: the
    /// matching asks for it constantly.
    area: usize,
}

impl PartialEq for Mask {
    fn eq(&self, other: &Self) -> bool {
        self.width == other.width && self.height == other.height && self.bits == other.bits
    }
}

impl Eq for Mask {}

impl Mask {
    /// An all-outside mask.
    pub fn new(width: u32, height: u32) -> Self {
        Self {
            width,
            height,
            bits: vec![0; width as usize * height as usize],
            bounds: [0; 4],
            area: 0,
        }
    }

    fn with_bits(width: u32, height: u32, bits: Vec<u8>) -> Self {
        Self::with_bits_within(width, height, bits, [0, 0, width, height])
    }

    /// A mask from its bitmap when every inside pixel is known to lie within `bounds`
    /// (x0, y0, x1, y1, exclusive): only that box is counted.
    fn with_bits_within(width: u32, height: u32, bits: Vec<u8>, bounds: [u32; 4]) -> Self {
        let bounds = [
            bounds[0].min(width),
            bounds[1].min(height),
            bounds[2].min(width),
            bounds[3].min(height),
        ];
        let mut m = Self {
            width,
            height,
            bits,
            bounds,
            area: 0,
        };
        let (_, y0, _, y1) = m.span();
        m.area = (y0..y1)
            .map(|y| m.row(y).iter().filter(|&&b| b != 0).count())
            .sum();
        m.bounds = m.bbox().map_or([0; 4], |b| [b.x0, b.y0, b.x1, b.y1]);
        m
    }

    /// Rows `y0..y1` and columns `x0..x1` that can hold inside pixels.
    fn span(&self) -> (usize, usize, usize, usize) {
        let [x0, y0, x1, y1] = self.bounds;
        (x0 as usize, y0 as usize, x1 as usize, y1 as usize)
    }

    /// Inside pixels of row `y` within the bounds, as a slice starting at column `x0`.
    fn row(&self, y: usize) -> &[u8] {
        let (x0, _, x1, _) = self.span();
        let w = self.width as usize;
        &self.bits[y * w + x0..y * w + x1.max(x0)]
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
        Ok(Self::with_bits(
            width,
            height,
            pixels.iter().map(|&p| u8::from(p != 0)).collect(),
        ))
    }

    /// From a predicate over pixel coordinates.
    pub fn from_fn(width: u32, height: u32, mut inside: impl FnMut(u32, u32) -> bool) -> Self {
        let mut bits = Vec::with_capacity(width as usize * height as usize);
        for y in 0..height {
            for x in 0..width {
                bits.push(u8::from(inside(x, y)));
            }
        }
        Self::with_bits(width, height, bits)
    }

    /// From an 8-bit image (e.g. a mask PNG), inside where the value is ≥ 128.
    pub fn from_gray(image: &image::GrayImage) -> Self {
        Self::with_bits(
            image.width(),
            image.height(),
            image.as_raw().iter().map(|&p| u8::from(p >= 128)).collect(),
        )
    }

    pub fn from_rle(rle: &RleMask) -> Self {
        let bits = rle
            .to_bitmap()
            .into_iter()
            .map(|p| u8::from(p != 0))
            .collect();
        Self::with_bits(rle.width(), rle.height(), bits)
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
            let was = self.bits[i] != 0;
            self.bits[i] = u8::from(inside);
            match (was, inside) {
                (false, true) => self.area += 1,
                (true, false) => self.area -= 1,
                _ => {}
            }
            if inside {
                let b = &mut self.bounds;
                if b[0] >= b[2] || b[1] >= b[3] {
                    *b = [x, y, x + 1, y + 1];
                } else {
                    *b = [b[0].min(x), b[1].min(y), b[2].max(x + 1), b[3].max(y + 1)];
                }
            }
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
        self.area
    }

    pub fn is_empty(&self) -> bool {
        self.area() == 0
    }

    /// Tight box, exclusive max corner; `None` when empty.
    pub fn bbox(&self) -> Option<PixelBox> {
        let (bx0, y0, _, y1) = self.span();
        let (mut x0, mut ys, mut x1, mut ye) = (usize::MAX, usize::MAX, 0, 0);
        for y in y0..y1 {
            let row = self.row(y);
            let Some(first) = row.iter().position(|&b| b != 0) else {
                continue;
            };
            let last = row.iter().rposition(|&b| b != 0).unwrap_or(first);
            x0 = x0.min(bx0 + first);
            x1 = x1.max(bx0 + last + 1);
            ys = ys.min(y);
            ye = y + 1;
        }
        (x0 != usize::MAX).then_some(PixelBox {
            x0: x0 as u32,
            y0: ys as u32,
            x1: x1 as u32,
            y1: ye as u32,
        })
    }

    /// Mean pixel position (pixel centres); `None` when empty.
    pub fn centroid(&self) -> Option<PixelPoint> {
        let (x0, y0, _, y1) = self.span();
        let (mut sx, mut sy, mut n) = (0f64, 0f64, 0usize);
        for y in y0..y1 {
            for (i, &b) in self.row(y).iter().enumerate() {
                if b != 0 {
                    sx += (x0 + i) as f64;
                    sy += y as f64;
                    n += 1;
                }
            }
        }
        (n > 0).then(|| PixelPoint::new((sx / n as f64 + 0.5) as f32, (sy / n as f64 + 0.5) as f32))
    }

    /// Inside pixels shared with `other` (0 for masks of different sizes).
    pub fn intersection(&self, other: &Mask) -> usize {
        if self.width != other.width || self.height != other.height {
            return 0;
        }
        let (a, b) = (self.bounds, other.bounds);
        let (x0, y0, x1, y1) = (
            a[0].max(b[0]),
            a[1].max(b[1]),
            a[2].min(b[2]),
            a[3].min(b[3]),
        );
        if x0 >= x1 || y0 >= y1 {
            return 0;
        }
        let w = self.width as usize;
        (y0 as usize..y1 as usize)
            .map(|y| {
                let r = y * w + x0 as usize..y * w + x1 as usize;
                self.bits[r.clone()]
                    .iter()
                    .zip(&other.bits[r])
                    .filter(|(p, q)| **p & **q != 0)
                    .count()
            })
            .sum()
    }

    /// Intersection over union; 0 for two empty masks or masks of different sizes.
    pub fn iou(&self, other: &Mask) -> f32 {
        let inter = self.intersection(other);
        let union = self.area() + other.area() - inter;
        if union == 0 || self.width != other.width || self.height != other.height {
            0.0
        } else {
            inter as f32 / union as f32
        }
    }

    /// Fraction of `self` that lies inside `other`.
    pub fn fraction_inside(&self, other: &Mask) -> f32 {
        let area = self.area();
        if area == 0 {
            return 0.0;
        }
        self.intersection(other) as f32 / area as f32
    }

    /// The most interior inside pixel (largest L1 distance to the outside), as a pixel centre:
    /// where a click on the mask is least ambiguous. Ties (a rectangle's middle line) go to the
    /// pixel nearest the centroid. `None` when the mask is empty.
    pub fn interior_point(&self) -> Option<PixelPoint> {
        use imageproc::distance_transform::{Norm, distance_transform};
        let outside = image::GrayImage::from_fn(self.width, self.height, |x, y| {
            image::Luma([if self.get(x, y) { 0 } else { 255 }])
        });
        let distance = distance_transform(&outside, Norm::L1);
        let centroid = self.centroid()?;
        let (x0, y0, x1, y1) = self.span();
        let mut best: Option<(u8, f32, u32, u32)> = None;
        for y in y0..y1 {
            for x in x0..x1 {
                let (x, y) = (x as u32, y as u32);
                if !self.get(x, y) {
                    continue;
                }
                let depth = distance.get_pixel(x, y).0[0];
                let off = (x as f32 + 0.5 - centroid.u).hypot(y as f32 + 0.5 - centroid.v);
                if best.is_none_or(|(d, o, _, _)| depth > d || (depth == d && off < o)) {
                    best = Some((depth, off, x, y));
                }
            }
        }
        best.map(|(_, _, x, y)| PixelPoint::new(x as f32 + 0.5, y as f32 + 0.5))
    }

    /// The inside pixel nearest to `p` (itself when inside); `None` when the mask is empty.
    pub fn nearest_inside(&self, p: PixelPoint) -> Option<(u32, u32)> {
        if let Some((x, y)) = p
            .pixel_in(self.width, self.height)
            .filter(|&(x, y)| self.get(x, y))
        {
            return Some((x, y));
        }
        let (x0, y0, _, y1) = self.span();
        (y0..y1)
            .flat_map(|y| {
                self.row(y)
                    .iter()
                    .enumerate()
                    .filter(|(_, b)| **b != 0)
                    .map(move |(i, _)| ((x0 + i) as u32, y as u32))
            })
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

    /// This mask (of a crop) placed at `(x0, y0)` in a `width × height` image; what falls outside
    /// is dropped.
    pub fn placed(&self, width: u32, height: u32, x0: u32, y0: u32) -> Mask {
        let mut bits = vec![0u8; width as usize * height as usize];
        let (sw, dw) = (self.width as usize, width as usize);
        let (bx0, by0, bx1, by1) = self.span();
        for y in by0..by1 {
            let ty = y + y0 as usize;
            if ty >= height as usize {
                break;
            }
            for x in bx0..bx1 {
                let tx = x + x0 as usize;
                if tx < dw {
                    bits[ty * dw + tx] = self.bits[y * sw + x];
                }
            }
        }
        let shift = |v: usize, o: u32| (v as u32).saturating_add(o);
        Self::with_bits_within(
            width,
            height,
            bits,
            [
                shift(bx0, x0),
                shift(by0, y0),
                shift(bx1, x0),
                shift(by1, y0),
            ],
        )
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

    /// The largest 8-connected piece (the first of equals): an object's body without the
    /// stray specks a segmenter leaves around it. Empty for an empty mask.
    pub fn largest_component(&self) -> Mask {
        let Some(b) = self.bbox() else {
            return self.clone();
        };
        let crop = image::GrayImage::from_fn(b.width(), b.height(), |x, y| {
            image::Luma([u8::from(self.get(b.x0 + x, b.y0 + y)) * 255])
        });
        let labels = imageproc::region_labelling::connected_components(
            &crop,
            imageproc::region_labelling::Connectivity::Eight,
            image::Luma([0u8]),
        );
        let mut area = vec![
            0usize;
            labels
                .pixels()
                .map(|l| l.0[0] as usize + 1)
                .max()
                .unwrap_or(1)
        ];
        labels.pixels().for_each(|l| area[l.0[0] as usize] += 1);
        // Label 0 is the background.
        let Some(keep) = (1..area.len()).max_by_key(|&l| (area[l], std::cmp::Reverse(l))) else {
            return self.clone();
        };
        Mask::from_fn(self.width, self.height, |x, y| {
            (b.x0..b.x1).contains(&x)
                && (b.y0..b.y1).contains(&y)
                && labels.get_pixel(x - b.x0, y - b.y0).0[0] as usize == keep
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_largest_piece_keeps_the_body_and_drops_the_specks() {
        let body = |x: u32, y: u32| (2..6).contains(&x) && (2..6).contains(&y);
        let speck = |x: u32, y: u32| (x, y) == (9, 9) || (x, y) == (0, 8);
        let m = Mask::from_fn(12, 12, |x, y| body(x, y) || speck(x, y));
        assert_eq!(m.largest_component(), Mask::from_fn(12, 12, body));
        // A diagonal neighbour is connected.
        let d = Mask::from_fn(12, 12, |x, y| body(x, y) || (x, y) == (6, 6));
        assert_eq!(d.largest_component(), d);
        assert!(Mask::new(4, 4).largest_component().is_empty());
    }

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
        let p = m.placed(20, 20, 5, 10);
        assert_eq!((p.area(), p.width()), (12, 20));
        assert!(p.get(7, 13) && !p.get(2, 3));
        assert_eq!(m.nearest_inside(PixelPoint::new(0.2, 0.2)), Some((2, 3)));
        let c = m.interior_point().unwrap();
        assert!(m.contains_point(c) && (3.0..=4.0).contains(&c.u), "{c:?}");
        assert_eq!(m.resized(20, 16).area(), 48);
    }

    #[test]
    fn empty_mask_has_no_box() {
        let m = Mask::new(4, 4);
        assert!(m.is_empty() && m.bbox().is_none() && m.centroid().is_none());
    }
}
