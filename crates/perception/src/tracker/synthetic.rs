//! Synthetic motion from one real frame, for the tracker's tests and benchmark.

use image::{Rgb, RgbImage};

use crate::Mask;

/// The frame without the object (a "clean plate" to move the object over): its pixels (and a 2-px border) filled along each row between
/// the nearest pixels outside.
pub fn clean_plate(frame: &RgbImage, mask: &Mask) -> RgbImage {
    let (w, h) = frame.dimensions();
    let hole = |x: u32, y: u32| {
        (x.saturating_sub(2)..(x + 3).min(w))
            .any(|xx| (y.saturating_sub(2)..(y + 3).min(h)).any(|yy| mask.get(xx, yy)))
    };
    let mut out = frame.clone();
    for y in 0..h {
        let mut x = 0;
        while x < w {
            if !hole(x, y) {
                x += 1;
                continue;
            }
            let start = x;
            while x < w && hole(x, y) {
                x += 1;
            }
            let left = frame.get_pixel(start.saturating_sub(1), y).0.map(f32::from);
            let right = frame.get_pixel(x.min(w - 1), y).0.map(f32::from);
            let n = (x - start + 1) as f32;
            for (i, xx) in (start..x).enumerate() {
                let t = (i + 1) as f32 / n;
                let c = std::array::from_fn(|k| (left[k] + t * (right[k] - left[k])).round() as u8);
                out.put_pixel(xx, y, Rgb(c));
            }
        }
    }
    out
}

/// The colour at sub-pixel position `(x, y)` (pixel centres at +0.5), bilinear, clamped to
/// the image: for moving and scaling a real frame.
pub fn bilinear(img: &RgbImage, x: f32, y: f32) -> Rgb<u8> {
    let (w, h) = (img.width() as f32, img.height() as f32);
    let (x, y) = ((x - 0.5).clamp(0.0, w - 1.0), (y - 0.5).clamp(0.0, h - 1.0));
    let (x0, y0) = (x.floor(), y.floor());
    let (fx, fy) = (x - x0, y - y0);
    let (x0, y0) = (x0 as u32, y0 as u32);
    let (x1, y1) = (
        (x0 + 1).min(img.width() - 1),
        (y0 + 1).min(img.height() - 1),
    );
    let p = |x, y| img.get_pixel(x, y).0.map(f32::from);
    let (a, b, c, d) = (p(x0, y0), p(x1, y0), p(x0, y1), p(x1, y1));
    Rgb(std::array::from_fn(|k| {
        let top = a[k] + fx * (b[k] - a[k]);
        let bottom = c[k] + fx * (d[k] - c[k]);
        (top + fy * (bottom - top)).round() as u8
    }))
}
