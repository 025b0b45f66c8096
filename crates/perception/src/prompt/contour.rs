//! The contour band: pixels within a Chebyshev distance of the mask boundary, painted one colour.
//!
//! With `d_out(q)` the Chebyshev distance from an inside pixel to the nearest outside pixel and
//! `d_in(q)` that from an outside pixel to the nearest inside pixel (pixels beyond the image edge
//! count as outside), the band is `{inside q : d_out(q) ≤ r_in} ∪ {outside q : d_in(q) ≤ r_out}`.
//! Boundary pixels are the inside pixels with `d_out = 1` (an 8-neighbour outside).
//!
//! Membership is decided with window counts from a summed-area table over the mask's bounding box
//! grown by the band, so the cost is a few lookups per pixel of that box and nothing elsewhere.

use gaze2act_messages::PixelBox;
use image::RgbImage;

use crate::Mask;

/// Paints the band around `mask` (whose tight box is `bbox`) and returns how many pixels it painted.
pub(crate) fn draw_contour(
    image: &mut RgbImage,
    mask: &Mask,
    bbox: PixelBox,
    (r_in, r_out): (u32, u32),
    colour: [u8; 3],
) -> usize {
    let (w, h) = (mask.width(), mask.height());
    // Where band pixels can be: the box grown by the outer width.
    let dx0 = bbox.x0.saturating_sub(r_out);
    let dy0 = bbox.y0.saturating_sub(r_out);
    let dx1 = bbox.x1.saturating_add(r_out).min(w);
    let dy1 = bbox.y1.saturating_add(r_out).min(h);
    let r = r_in.max(r_out) as i64;
    let sat = WindowCounts::new(mask, bbox, (dx0, dy0, dx1, dy1), r);
    let full_in = ((2 * r_in + 1) * (2 * r_in + 1)) as u32;

    let bits = mask.bits();
    let buf: &mut [u8] = image;
    let mut painted = 0;
    for y in dy0..dy1 {
        let row = y as usize * w as usize;
        for x in dx0..dx1 {
            let i = row + x as usize;
            let on_band = if bits[i] != 0 {
                r_in > 0 && sat.count(x, y, r_in) < full_in
            } else {
                r_out > 0 && sat.count(x, y, r_out) > 0
            };
            if on_band {
                buf[3 * i..3 * i + 3].copy_from_slice(&colour);
                painted += 1;
            }
        }
    }
    painted
}

/// Summed-area table of the mask over a window grown by `r` around the drawing region; cells
/// beyond the image read as outside.
struct WindowCounts {
    /// Image coordinates of the table's first cell.
    x0: i64,
    y0: i64,
    stride: usize,
    table: Vec<u32>,
}

impl WindowCounts {
    fn new(
        mask: &Mask,
        bbox: PixelBox,
        (dx0, dy0, dx1, dy1): (u32, u32, u32, u32),
        r: i64,
    ) -> Self {
        let (x0, y0) = (dx0 as i64 - r, dy0 as i64 - r);
        let (sw, sh) = (
            (dx1 - dx0) as usize + 2 * r as usize,
            (dy1 - dy0) as usize + 2 * r as usize,
        );
        let stride = sw + 1;
        let mut table = vec![0u32; stride * (sh + 1)];
        let (w, bits) = (mask.width() as usize, mask.bits());
        // Only the box holds inside pixels: copy its overlap with the table, row by row.
        let (cx0, cx1) = (x0.max(bbox.x0 as i64), (x0 + sw as i64).min(bbox.x1 as i64));
        for j in 0..sh {
            let y = y0 + j as i64;
            let (above, this) = table.split_at_mut((j + 1) * stride);
            let above = &above[j * stride..];
            let mut run = 0u32;
            let inside_rows = y >= bbox.y0 as i64 && y < bbox.y1 as i64;
            for i in 0..sw {
                let x = x0 + i as i64;
                if inside_rows && x >= cx0 && x < cx1 {
                    run += u32::from(bits[y as usize * w + x as usize]);
                }
                this[i + 1] = above[i + 1] + run;
            }
        }
        Self {
            x0,
            y0,
            stride,
            table,
        }
    }

    /// Inside pixels in the `(2r+1)²` window centred on image pixel `(x, y)`.
    #[inline]
    fn count(&self, x: u32, y: u32, r: u32) -> u32 {
        let (i, j) = ((x as i64 - self.x0) as usize, (y as i64 - self.y0) as usize);
        let r = r as usize;
        let (a0, a1, b0, b1) = (i - r, i + r + 1, j - r, j + r + 1);
        let t = &self.table;
        t[b1 * self.stride + a1] + t[b0 * self.stride + a0]
            - t[b0 * self.stride + a1]
            - t[b1 * self.stride + a0]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// Brute-force band membership straight from the definition.
    fn in_band(mask: &Mask, x: u32, y: u32, r_in: u32, r_out: u32) -> bool {
        let inside = mask.get(x, y);
        let r = if inside { r_in } else { r_out } as i64;
        if r == 0 {
            return false;
        }
        for dy in -r..=r {
            for dx in -r..=r {
                let (qx, qy) = (x as i64 + dx, y as i64 + dy);
                // `get` reads beyond the right and bottom edges as outside.
                let q_inside = qx >= 0 && qy >= 0 && mask.get(qx as u32, qy as u32);
                if q_inside != inside {
                    return true;
                }
            }
        }
        false
    }

    fn check(mask: &Mask, split: (u32, u32)) {
        let bg = [7, 8, 9];
        let colour = [200, 10, 100];
        let mut img = RgbImage::from_pixel(mask.width(), mask.height(), image::Rgb(bg));
        let Some(bbox) = mask.bbox() else { return };
        let painted = draw_contour(&mut img, mask, bbox, split, colour);
        let mut expected = 0;
        for (x, y, p) in img.enumerate_pixels() {
            let want = in_band(mask, x, y, split.0, split.1);
            expected += usize::from(want);
            assert_eq!(
                p.0,
                if want { colour } else { bg },
                "pixel ({x}, {y}) split {split:?}"
            );
        }
        assert_eq!(painted, expected);
    }

    #[test]
    fn band_matches_definition_on_a_rectangle() {
        let mask = Mask::from_fn(20, 16, |x, y| (5..14).contains(&x) && (4..11).contains(&y));
        for split in [(1, 0), (2, 1), (3, 0), (0, 3), (2, 2)] {
            check(&mask, split);
        }
        // Centred thickness 3 on a rectangle: one ring outside, two rings inside.
        let mut img = RgbImage::new(20, 16);
        let painted = draw_contour(&mut img, &mask, mask.bbox().unwrap(), (2, 1), [1, 1, 1]);
        assert_eq!(painted, 11 * 9 - 5 * 3);
    }

    #[test]
    fn band_matches_definition_on_random_blobs_and_at_the_image_edge() {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        for _ in 0..30 {
            let (w, h) = (rng.random_range(8..40), rng.random_range(8..40));
            let (cx, cy) = (
                rng.random_range(0.0..w as f32),
                rng.random_range(0.0..h as f32),
            );
            let (ax, ay) = (
                rng.random_range(2.0..15.0f32),
                rng.random_range(2.0..15.0f32),
            );
            let holes = rng.random_bool(0.5);
            let mask = Mask::from_fn(w, h, |x, y| {
                let (dx, dy) = ((x as f32 - cx) / ax, (y as f32 - cy) / ay);
                let d = dx * dx + dy * dy;
                d <= 1.0 && !(holes && (x * 7 + y * 3) % 11 == 0)
            });
            let split = (rng.random_range(0..4), rng.random_range(0..4));
            check(&mask, split);
        }
    }

    #[test]
    fn single_pixel_mask() {
        let mask = Mask::from_fn(5, 5, |x, y| x == 2 && y == 2);
        check(&mask, (1, 1));
        check(&mask, (2, 1));
    }
}
