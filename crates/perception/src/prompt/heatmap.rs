//! The gaze heatmap (paper eq. "heatmap"): `H(x, y) = exp(-|c(x, y) - p_t|² / 2σ²) · 1[(x, y) ∈ m_t]`
//! with `c(x, y) = (x + ½, y + ½)` the pixel centre, colour-mapped and blended with weight
//! `α · H` so that it fades into the image. Only pixels of the mask whose centre lies within
//! `k·σ` of `p_t` are visited: one row span per image row, the Gaussian separated into a
//! precomputed column factor and a per-row factor.

use gaze2act_messages::{PixelBox, PixelPoint};
use image::RgbImage;

use super::colormap::Lut;
use crate::Mask;

/// Heatmap shape and blending.
#[derive(Debug, Clone, Copy)]
pub(crate) struct HeatmapParams<'a> {
    pub sigma: f32,
    pub cutoff_sigmas: f32,
    pub alpha: f32,
    pub lut: &'a Lut,
}

/// Blends the heatmap centred at `p` (finite, inside the mask) into `image`; returns how many
/// mask pixels it visited.
pub(crate) fn draw_heatmap(
    image: &mut RgbImage,
    mask: &Mask,
    bbox: PixelBox,
    p: PixelPoint,
    params: HeatmapParams<'_>,
) -> usize {
    let HeatmapParams {
        sigma,
        cutoff_sigmas,
        alpha,
        lut,
    } = params;
    let radius = cutoff_sigmas * sigma;
    let r2 = radius * radius;
    let inv_2s2 = 1.0 / (2.0 * sigma * sigma);
    let alpha_q16 = alpha * 65536.0;
    // Columns and rows whose centres can be within the radius, clipped to the mask's box.
    let (cx0, cx1) = span_within(p.u, radius, bbox.x0, bbox.x1);
    let (ry0, ry1) = span_within(p.v, radius, bbox.y0, bbox.y1);
    if cx0 >= cx1 || ry0 >= ry1 {
        return 0;
    }
    let gx: Vec<f32> = (cx0..cx1)
        .map(|x| {
            let d = x as f32 + 0.5 - p.u;
            (-d * d * inv_2s2).exp()
        })
        .collect();

    let w = mask.width() as usize;
    let bits = mask.bits();
    let buf: &mut [u8] = image;
    let mut visited = 0;
    for y in ry0..ry1 {
        let dy = y as f32 + 0.5 - p.v;
        let rem = r2 - dy * dy;
        if rem < 0.0 {
            continue;
        }
        let half = rem.sqrt();
        let (x0, x1) = span_within(p.u, half, cx0, cx1);
        if x0 >= x1 {
            continue;
        }
        let gy = (-dy * dy * inv_2s2).exp();
        let (a, b) = (y as usize * w + x0 as usize, y as usize * w + x1 as usize);
        let factors = &gx[(x0 - cx0) as usize..(x1 - cx0) as usize];
        let pixels = buf[3 * a..3 * b].chunks_exact_mut(3);
        for ((px, &inside), &fx) in pixels.zip(&bits[a..b]).zip(factors) {
            if inside == 0 {
                continue;
            }
            let h = fx * gy;
            // h ≤ 1, so the level is at most 255.
            let colour = lut[((h * 255.0 + 0.5) as usize).min(255)];
            // Blend weight α·h in 16-bit fixed point, v + w·(m − v) rounded; a convex combination
            // of two bytes, so it stays within 0–255.
            let wgt = (h * alpha_q16) as i32;
            for (c, &m) in px.iter_mut().zip(&colour) {
                let v = i32::from(*c);
                *c = (((v << 16) + (i32::from(m) - v) * wgt + (1 << 15)) >> 16) as u8;
            }
            visited += 1;
        }
    }
    visited
}

/// Pixels `x` (columns or rows) with `|x + ½ - c| ≤ half`, within `lo..hi`; half-open.
fn span_within(c: f32, half: f32, lo: u32, hi: u32) -> (u32, u32) {
    let a = (c - half - 0.5).ceil().max(lo as f32) as u32;
    let b = ((c + half - 0.5).floor() + 1.0)
        .min(hi as f32)
        .max(a as f32) as u32;
    (a, b)
}

#[cfg(test)]
mod tests {
    use super::super::colormap::lut;
    use super::super::config::ColourMap;
    use super::*;

    /// `bg` blended with weight `h` towards the jet colour of `h` (alpha 1).
    fn blended(bg: [u8; 3], h: f32) -> [u8; 3] {
        let c = lut(ColourMap::Jet)[(h * 255.0 + 0.5) as usize];
        std::array::from_fn(|k| (bg[k] as f32 + h * (c[k] as f32 - bg[k] as f32) + 0.5) as u8)
    }

    fn params(alpha: f32) -> HeatmapParams<'static> {
        HeatmapParams {
            sigma: 4.0,
            cutoff_sigmas: 3.0,
            alpha,
            lut: lut(ColourMap::Jet),
        }
    }

    #[test]
    fn peak_is_the_top_colour_and_values_follow_the_gaussian() {
        let mask = Mask::from_fn(60, 40, |x, y| (10..50).contains(&x) && (5..35).contains(&y));
        let mut img = RgbImage::from_pixel(60, 40, image::Rgb([50, 60, 70]));
        let p = PixelPoint::new(30.5, 20.5);
        let n = draw_heatmap(&mut img, &mask, mask.bbox().unwrap(), p, params(1.0));
        assert_eq!(img.get_pixel(30, 20).0, lut(ColourMap::Jet)[255]);
        // One σ to the right: H = e^{-1/2}, blended with weight H.
        assert_eq!(
            img.get_pixel(34, 20).0,
            blended([50, 60, 70], (-0.5f32).exp())
        );
        assert_ne!(img.get_pixel(34, 20).0, [50, 60, 70]);
        // The disc of radius 12 around a pixel centre, wholly inside the mask.
        let disc = (0..60)
            .flat_map(|x| (0..40).map(move |y| (x, y)))
            .filter(|&(x, y)| {
                let (dx, dy) = (x as f32 + 0.5 - p.u, y as f32 + 0.5 - p.v);
                dx * dx + dy * dy <= 144.0
            })
            .count();
        assert_eq!(n, disc);
    }

    #[test]
    fn touches_only_mask_pixels_within_the_cutoff() {
        // An L-shaped mask so that the disc crosses its boundary.
        let mask = Mask::from_fn(50, 50, |x, y| y < 40 && (x < 20 || y >= 30));
        let bg = [90, 91, 92];
        let mut img = RgbImage::from_pixel(50, 50, image::Rgb(bg));
        let p = PixelPoint::new(15.2, 33.7);
        assert!(mask.contains_point(p));
        let n = draw_heatmap(&mut img, &mask, mask.bbox().unwrap(), p, params(0.6));
        assert!(n > 0);
        let mut changed = 0;
        for (x, y, px) in img.enumerate_pixels() {
            let (dx, dy) = (x as f32 + 0.5 - p.u, y as f32 + 0.5 - p.v);
            let in_disc = dx * dx + dy * dy <= 144.0 + 1e-3;
            if px.0 != bg {
                changed += 1;
                assert!(
                    mask.get(x, y) && in_disc,
                    "({x}, {y}) changed outside the heatmap"
                );
            }
        }
        assert!(changed > 0 && changed <= n);
    }

    #[test]
    fn disc_clipped_by_the_image_edge() {
        let mask = Mask::from_fn(10, 10, |_, _| true);
        let mut img = RgbImage::new(10, 10);
        let n = draw_heatmap(
            &mut img,
            &mask,
            mask.bbox().unwrap(),
            PixelPoint::new(0.1, 9.9),
            params(1.0),
        );
        assert!(n > 0 && n <= 100);
        // Pixel (0, 9) has its centre at (0.5, 9.5), 0.32 px² from the point.
        let h = (-0.32f32 / 32.0).exp();
        assert_eq!(img.get_pixel(0, 9).0, blended([0, 0, 0], h));
    }
}
