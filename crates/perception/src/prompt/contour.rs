//! The contour band: pixels within a Chebyshev distance of the mask boundary, painted one colour.
//!
//! With `d_out(q)` the Chebyshev distance from an inside pixel to the nearest outside pixel and
//! `d_in(q)` that from an outside pixel to the nearest inside pixel (pixels beyond the image edge
//! count as outside), the band is `{inside q : d_out(q) ≤ r_in} ∪ {outside q : d_in(q) ≤ r_out}`.
//! Boundary pixels are the inside pixels with `d_out = 1` (an 8-neighbour outside).
//!
//! Membership comes from an erosion (radius `r_in`) and a dilation (radius `r_out`) of the mask
//! with square windows, computed separably with AND/OR over shifted row slices on a copy of the
//! mask's bounding box grown by the band: a few vectorised byte operations per pixel of that box
//! and nothing elsewhere.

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
    let (dw, dh) = ((dx1 - dx0) as usize, (dy1 - dy0) as usize);
    // The drawing region grown by `pad` on every side, beyond-image cells outside.
    let pad = r_in.max(r_out) as usize;
    let padded = Padded::copy(mask, bbox, (dx0, dy0, dw, dh), pad);
    // `eroded` is 1 where the whole (2r_in+1)² window is inside; `dilated` 1 where any of the
    // (2r_out+1)² window is. Both cover exactly the drawing region.
    let eroded = (r_in > 0).then(|| padded.window(r_in as usize, dw, dh, |a, b| *a &= b));
    let dilated = (r_out > 0).then(|| padded.window(r_out as usize, dw, dh, |a, b| *a |= b));

    let buf: &mut [u8] = image;
    let mut painted = 0;
    let mut band = vec![0u8; dw];
    for j in 0..dh {
        let inside = &padded.row(j + pad)[pad..pad + dw];
        // Without an erosion (dilation) the inside (outside) part of the band is empty: using
        // the mask itself in its place makes that term zero.
        let eroded = eroded.as_ref().map_or(inside, |e| &e[j * dw..(j + 1) * dw]);
        let dilated = dilated
            .as_ref()
            .map_or(inside, |d| &d[j * dw..(j + 1) * dw]);
        for (((b, &m), &e), &d) in band.iter_mut().zip(inside).zip(eroded).zip(dilated) {
            *b = (m & (e ^ 1)) | ((m ^ 1) & d);
        }
        let start = 3 * ((dy0 as usize + j) * w as usize + dx0 as usize);
        let pixels = buf[start..start + 3 * dw].chunks_exact_mut(3);
        for (px, &on_band) in pixels.zip(&band) {
            if on_band != 0 {
                px.copy_from_slice(&colour);
                painted += 1;
            }
        }
    }
    painted
}

/// A 0/1 copy of the mask over a region grown by `pad`, reading beyond the image as outside.
struct Padded {
    width: usize,
    height: usize,
    pad: usize,
    cells: Vec<u8>,
}

impl Padded {
    fn copy(
        mask: &Mask,
        bbox: PixelBox,
        (dx0, dy0, dw, dh): (u32, u32, usize, usize),
        pad: usize,
    ) -> Self {
        let (width, height) = (dw + 2 * pad, dh + 2 * pad);
        let mut cells = vec![0u8; width * height];
        let (x0, y0) = (dx0 as i64 - pad as i64, dy0 as i64 - pad as i64);
        // Only the box holds inside pixels: copy its overlap with the region.
        let cx0 = x0.max(bbox.x0 as i64);
        let cx1 = (x0 + width as i64).min(bbox.x1 as i64);
        let cy0 = y0.max(bbox.y0 as i64);
        let cy1 = (y0 + height as i64).min(bbox.y1 as i64);
        let (mw, bits) = (mask.width() as usize, mask.bits());
        for y in cy0..cy1.max(cy0) {
            let src = y as usize * mw;
            let dst = (y - y0) as usize * width;
            let n = (cx1 - cx0).max(0) as usize;
            cells[dst + (cx0 - x0) as usize..][..n]
                .copy_from_slice(&bits[src + cx0 as usize..][..n]);
        }
        Self {
            width,
            height,
            pad,
            cells,
        }
    }

    fn row(&self, j: usize) -> &[u8] {
        &self.cells[j * self.width..(j + 1) * self.width]
    }

    /// `op` folded over the `(2r+1)²` window around each cell of the inner `dw × dh` region
    /// (`r ≤ pad`), row pass then column pass; row-major `dw × dh`.
    fn window(&self, r: usize, dw: usize, dh: usize, op: impl Fn(&mut u8, u8) + Copy) -> Vec<u8> {
        let off = self.pad - r;
        // Rows pass over the rows the column pass needs: dh + 2r of them.
        let rows = dh + 2 * r;
        let mut horizontal = vec![0u8; rows * dw];
        for (k, out) in horizontal.chunks_exact_mut(dw).enumerate() {
            let src = &self.row(off + k)[off..off + dw + 2 * r];
            out.copy_from_slice(&src[..dw]);
            for shift in 1..=2 * r {
                for (o, &v) in out.iter_mut().zip(&src[shift..shift + dw]) {
                    op(o, v);
                }
            }
        }
        let mut result = horizontal[..dh * dw].to_vec();
        for (j, out) in result.chunks_exact_mut(dw).enumerate() {
            for shift in 1..=2 * r {
                let src = &horizontal[(j + shift) * dw..(j + shift + 1) * dw];
                for (o, &v) in out.iter_mut().zip(src) {
                    op(o, v);
                }
            }
        }
        debug_assert!(self.height >= rows + 2 * off);
        result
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
