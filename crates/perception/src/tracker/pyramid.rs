//! Box-filtered pyramids of a window of the frame: what the template is matched against.

use gaze2act_messages::PixelBox;
use image::RgbImage;

/// A window of the frame averaged over `f × f` blocks aligned to multiples of `f`: pixel `(i, j)`
/// is the mean of full-resolution pixels `[(x0+i)·f, (x0+i+1)·f) × [(y0+j)·f, (y0+j+1)·f)` that
/// lie in the frame.
#[derive(Debug, Clone)]
pub(super) struct Level {
    pub f: u32,
    inv_f: f32,
    pub x0: i64,
    pub y0: i64,
    pub w: usize,
    pub h: usize,
    pub data: Vec<[f32; 3]>,
}

impl Level {
    /// The block holding full-resolution point `(x, y)`, if inside the window.
    #[inline]
    pub fn at(&self, x: f32, y: f32) -> Option<[f32; 3]> {
        // floor() through truncation of a positive value: much cheaper than libm's floorf.
        let i = (x * self.inv_f + FLOOR_BIAS) as i64 - FLOOR_BIAS as i64 - self.x0;
        let j = (y * self.inv_f + FLOOR_BIAS) as i64 - FLOOR_BIAS as i64 - self.y0;
        if i < 0 || j < 0 || i >= self.w as i64 || j >= self.h as i64 {
            return None;
        }
        Some(self.data[j as usize * self.w + i as usize])
    }
}

/// Added before truncating so that points left of or above the frame floor correctly too.
const FLOOR_BIAS: f32 = 4096.0;

/// Levels `0..levels` (factors 1, 2, 4, …) of `region` of `frame`, the region first grown to
/// the coarsest block grid and clipped to the frame.
pub(super) fn pyramid(frame: &RgbImage, region: PixelBox, levels: u32) -> Vec<Level> {
    let top = 1u32 << levels.saturating_sub(1);
    let (fw, fh) = frame.dimensions();
    let x0 = (region.x0.min(fw) / top) * top;
    let y0 = (region.y0.min(fh) / top) * top;
    let x1 = region.x1.div_ceil(top).saturating_mul(top).min(fw);
    let y1 = region.y1.div_ceil(top).saturating_mul(top).min(fh);
    let (w, h) = ((x1 - x0) as usize, (y1 - y0) as usize);
    let raw = frame.as_raw();
    let mut data = Vec::with_capacity(w * h);
    for y in y0..y1 {
        let row = (y as usize * fw as usize + x0 as usize) * 3;
        data.extend(
            raw[row..row + w * 3]
                .chunks_exact(3)
                .map(|p| [f32::from(p[0]), f32::from(p[1]), f32::from(p[2])]),
        );
    }
    let mut out = vec![Level {
        f: 1,
        inv_f: 1.0,
        x0: i64::from(x0),
        y0: i64::from(y0),
        w,
        h,
        data,
    }];
    for _ in 1..levels.max(1) {
        let Some(prev) = out.last() else { break };
        out.push(halve(prev));
    }
    out
}

/// The next level: 2×2 means of the blocks that exist (fewer at the frame's right/bottom edge).
fn halve(prev: &Level) -> Level {
    let (w, h) = (prev.w.div_ceil(2), prev.h.div_ceil(2));
    let mut data = Vec::with_capacity(w * h);
    for j in 0..h {
        for i in 0..w {
            let mut acc = [0f32; 3];
            let mut n = 0f32;
            for (di, dj) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
                let (pi, pj) = (2 * i + di, 2 * j + dj);
                if pi < prev.w && pj < prev.h {
                    let p = prev.data[pj * prev.w + pi];
                    for k in 0..3 {
                        acc[k] += p[k];
                    }
                    n += 1.0;
                }
            }
            data.push(acc.map(|a| a / n));
        }
    }
    Level {
        f: prev.f * 2,
        inv_f: 1.0 / (prev.f * 2) as f32,
        x0: prev.x0 / 2,
        y0: prev.y0 / 2,
        w,
        h,
        data,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn levels_average_aligned_blocks() {
        let frame = RgbImage::from_fn(20, 12, |x, y| image::Rgb([(x * 10) as u8, y as u8, 0]));
        let levels = pyramid(
            &frame,
            PixelBox {
                x0: 5,
                y0: 3,
                x1: 15,
                y1: 9,
            },
            3,
        );
        assert_eq!(levels.len(), 3);
        assert_eq!((levels[0].x0, levels[0].y0, levels[0].w), (4, 0, 12));
        assert_eq!(levels[0].at(6.5, 2.0), Some([60.0, 2.0, 0.0]));
        assert_eq!(levels[0].at(3.0, 2.0), None);
        // Level 2: block 4..8 × 0..4 → x mean 55, y mean 1.5.
        assert_eq!(levels[2].at(5.0, 1.0), Some([55.0, 1.5, 0.0]));
    }
}
