//! Colour histograms of the object and of the background ring around it: which segments of a
//! window look more like the object than like its surroundings.

use gaze2act_messages::PixelBox;
use image::RgbImage;

use crate::Mask;

/// 8 levels per RGB channel.
const BINS: usize = 512;
/// Added to every bin's probability, so that colours seen on neither side score ½.
const PRIOR: f32 = 1e-3;

#[inline]
fn bin(p: &[u8]) -> usize {
    (usize::from(p[0] >> 5) << 6) | (usize::from(p[1] >> 5) << 3) | usize::from(p[2] >> 5)
}

/// Normalised object and background histograms.
#[derive(Debug, Clone)]
pub(super) struct ColourModel {
    object: Vec<f32>,
    background: Vec<f32>,
}

impl ColourModel {
    /// Object from `mask`'s pixels, background from the other pixels of `ring` (a box around the
    /// mask, clipped to the frame).
    pub fn measure(frame: &RgbImage, mask: &Mask, ring: PixelBox) -> Self {
        let (mut object, mut background) = (vec![0f32; BINS], vec![0f32; BINS]);
        let raw = frame.as_raw();
        let w = frame.width() as usize;
        for y in ring.y0..ring.y1.min(frame.height()) {
            for x in ring.x0..ring.x1.min(frame.width()) {
                let i = (y as usize * w + x as usize) * 3;
                let b = bin(&raw[i..i + 3]);
                if mask.get(x, y) {
                    object[b] += 1.0;
                } else {
                    background[b] += 1.0;
                }
            }
        }
        for h in [&mut object, &mut background] {
            let total: f32 = h.iter().sum();
            if total > 0.0 {
                h.iter_mut().for_each(|v| *v /= total);
            }
        }
        Self { object, background }
    }

    /// `self` moved towards `other` by `rate`.
    pub fn blend(&mut self, other: &Self, rate: f32) {
        for (a, b) in self
            .object
            .iter_mut()
            .zip(&other.object)
            .chain(self.background.iter_mut().zip(&other.background))
        {
            *a = (1.0 - rate) * *a + rate * b;
        }
    }

    /// P(object | colour) with equal priors, from the histograms.
    #[inline]
    pub fn object_probability(&self, pixel: &[u8]) -> f32 {
        let b = bin(pixel);
        let (o, g) = (self.object[b] + PRIOR, self.background[b] + PRIOR);
        o / (o + g)
    }
}
