//! The built-in, weight-free dense features: colour statistics in CIELAB plus histograms of
//! gradient orientation, pooled over several neighbourhood sizes that stand in for DINO's layers.
//!
//! Why these: look-alike objects differ in hue, lightness or surface pattern (a checkered vs a
//! dotted cup); Lab makes colour distances roughly perceptual, and the orientation histogram
//! separates patterns of the same colour. Pooling over 1×1, 3×3 and 5×5 cells mixes local detail
//! with context, as DINO's shallow and deep layers do.

use image::RgbImage;
use serde::{Deserialize, Serialize};

use super::{FeatureExtractor, FeatureMap};
use crate::PerceptionError;

/// Configuration of [`HandcraftedFeatures`] (`features: { backend: handcrafted, … }`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct HandcraftedConfig {
    /// Cell ("patch") side in pixels of the image as extracted. Default 8.
    pub patch_px: u32,
    /// Pooling radii in cells, one descriptor "layer" each (0 = the cell alone). Each layer is
    /// L2-normalised, then the layers are averaged. Default `[0, 1, 2]`.
    pub scales: Vec<u32>,
    /// Input resolution: images whose longest side exceeds this are resized down first; 0 keeps
    /// every image as it is. Default 0.
    pub max_side: u32,
    /// Weight of the colour terms (Lab mean and spread). Default 1.
    pub colour_weight: f32,
    /// Weight of the texture terms (gradient energy and orientation histogram). Default 1.
    pub texture_weight: f32,
}

impl Default for HandcraftedConfig {
    fn default() -> Self {
        Self {
            patch_px: 8,
            scales: vec![0, 1, 2],
            max_side: 0,
            colour_weight: 1.0,
            texture_weight: 1.0,
        }
    }
}

/// Colour + gradient-orientation descriptors per cell.
pub struct HandcraftedFeatures {
    config: HandcraftedConfig,
}

const BINS: usize = 8;
/// Per-cell sums: L, a, b, L², a², b², |∇L|, orientation histogram, pixel count.
const SUMS: usize = 7 + BINS + 1;
/// Descriptor: bias, Lab mean (3), Lab spread (3), gradient energy, orientation histogram.
pub const DIM: usize = 8 + BINS;

impl HandcraftedFeatures {
    pub fn new(config: HandcraftedConfig) -> Result<Self, PerceptionError> {
        if config.patch_px == 0 || config.patch_px > 256 {
            return Err(PerceptionError::Config(format!(
                "features.patch_px = {} must be in 1..=256",
                config.patch_px
            )));
        }
        if config.scales.is_empty() || config.scales.iter().any(|&s| s > 16) {
            return Err(PerceptionError::Config(format!(
                "features.scales = {:?} must list 1 or more radii ≤ 16",
                config.scales
            )));
        }
        Ok(Self { config })
    }

    pub fn config(&self) -> &HandcraftedConfig {
        &self.config
    }

    /// Extracts one map, `cell_px` in the given image's pixels.
    pub fn extract_one(&self, image: &RgbImage) -> Result<FeatureMap, PerceptionError> {
        let (w0, h0) = image.dimensions();
        if w0 == 0 || h0 == 0 {
            return Err(PerceptionError::EmptyImage {
                what: "feature input",
                width: w0,
                height: h0,
            });
        }
        let max_side = self.config.max_side;
        let resized;
        let img = if max_side > 0 && w0.max(h0) > max_side {
            let s = max_side as f32 / w0.max(h0) as f32;
            let (w, h) = (
                ((w0 as f32 * s).round() as u32).max(1),
                ((h0 as f32 * s).round() as u32).max(1),
            );
            resized = crate::resample::resize_rgb(image, w, h);
            &resized
        } else {
            image
        };
        let (w, h) = (img.width() as usize, img.height() as usize);
        let lab = self.to_lab(img);
        let p = self.config.patch_px as usize;
        let (gw, gh) = (w.div_ceil(p), h.div_ceil(p));
        let sums = cell_sums(&lab, w, h, p, gw, gh);
        let integral = integral(&sums, gw, gh);
        let mut data = vec![0f32; gw * gh * DIM];
        let layers = self.config.scales.len() as f32;
        let mut block = [0f32; SUMS];
        let mut desc = [0f32; DIM];
        for gy in 0..gh {
            for gx in 0..gw {
                let out = &mut data[(gy * gw + gx) * DIM..(gy * gw + gx + 1) * DIM];
                for &r in &self.config.scales {
                    let r = r as usize;
                    block_sum(
                        &integral,
                        gw,
                        (gx.saturating_sub(r), gy.saturating_sub(r)),
                        ((gx + r + 1).min(gw), (gy + r + 1).min(gh)),
                        &mut block,
                    );
                    self.describe(&block, &mut desc);
                    let n = desc.iter().map(|v| v * v).sum::<f32>().sqrt();
                    if n > 0.0 {
                        for (o, d) in out.iter_mut().zip(&desc) {
                            *o += d / (n * layers);
                        }
                    }
                }
            }
        }
        let (sx, sy) = (w0 as f32 / w as f32, h0 as f32 / h as f32);
        Ok(FeatureMap {
            grid_w: gw,
            grid_h: gh,
            dim: DIM,
            cell_px: (p as f32 * sx, p as f32 * sy),
            origin: (0.0, 0.0),
            data,
        })
    }

    /// sRGB → CIELAB (D65), interleaved L, a, b per pixel.
    fn to_lab(&self, img: &RgbImage) -> Vec<f32> {
        let tables = super::lab::LabTables::get();
        let mut lab = Vec::with_capacity(img.as_raw().len());
        for px in img.as_raw().chunks_exact(3) {
            lab.extend_from_slice(&tables.convert([px[0], px[1], px[2]]));
        }
        lab
    }

    /// Turns pooled sums into a descriptor. The offsets centre each term near typical values so
    /// that cosine similarity reacts to differences, not to the shared positive part.
    fn describe(&self, s: &[f32; SUMS], d: &mut [f32; DIM]) {
        let n = s[SUMS - 1].max(1.0);
        let (cw, tw) = (self.config.colour_weight, self.config.texture_weight);
        let mean = [s[0] / n, s[1] / n, s[2] / n];
        let spread = |i: usize| (s[3 + i] / n - mean[i] * mean[i]).max(0.0).sqrt();
        d[0] = 0.35;
        d[1] = (mean[0] - 50.0) / 50.0 * cw;
        d[2] = mean[1] / 30.0 * cw;
        d[3] = mean[2] / 30.0 * cw;
        d[4] = (spread(0) - 6.0) / 15.0 * cw;
        d[5] = (spread(1) - 2.0) / 10.0 * cw;
        d[6] = (spread(2) - 2.0) / 10.0 * cw;
        let energy = s[6] / n;
        d[7] = ((1.0 + energy).ln() - 1.5) / 1.5 * tw;
        let hist = &s[7..7 + BINS];
        let total: f32 = hist.iter().sum();
        // Weak gradients give a noisy histogram shape: scale it by how much gradient there is.
        let confidence = total / (total + 2.0 * n);
        for (o, &v) in d[8..].iter_mut().zip(hist) {
            *o = if total > 0.0 {
                (v / total - 1.0 / BINS as f32) * 2.5 * tw * confidence
            } else {
                0.0
            };
        }
    }
}

impl FeatureExtractor for HandcraftedFeatures {
    fn name(&self) -> &str {
        "handcrafted"
    }

    fn patch_px(&self) -> u32 {
        self.config.patch_px
    }

    fn extract(&self, images: &[&RgbImage]) -> Result<Vec<FeatureMap>, PerceptionError> {
        images.iter().map(|img| self.extract_one(img)).collect()
    }
}

/// Per-cell sums of Lab, Lab², gradient magnitude and its orientation histogram.
fn cell_sums(lab: &[f32], w: usize, h: usize, p: usize, gw: usize, gh: usize) -> Vec<f32> {
    let mut sums = vec![0f32; gw * gh * SUMS];
    let l = |x: usize, y: usize| lab[(y * w + x) * 3];
    for y in 0..h {
        let (ym, yp) = (y.saturating_sub(1), (y + 1).min(h - 1));
        let row = (y / p) * gw;
        for x in 0..w {
            let (xm, xp) = (x.saturating_sub(1), (x + 1).min(w - 1));
            let gx = l(xp, y) - l(xm, y);
            let gy = l(x, yp) - l(x, ym);
            let mag = (gx * gx + gy * gy).sqrt();
            let c = &mut sums[(row + x / p) * SUMS..(row + x / p + 1) * SUMS];
            let px = &lab[(y * w + x) * 3..(y * w + x) * 3 + 3];
            for i in 0..3 {
                c[i] += px[i];
                c[3 + i] += px[i] * px[i];
            }
            c[6] += mag;
            if mag > 1e-3 {
                // Unsigned orientation in [0, π), split linearly between the two nearest bins.
                let mut theta = gy.atan2(gx);
                if theta < 0.0 {
                    theta += std::f32::consts::PI;
                }
                let pos = theta / std::f32::consts::PI * BINS as f32 - 0.5;
                let lo = pos.floor();
                let frac = pos - lo;
                let b0 = (lo as i32).rem_euclid(BINS as i32) as usize;
                let b1 = (b0 + 1) % BINS;
                c[7 + b0] += mag * (1.0 - frac);
                c[7 + b1] += mag * frac;
            }
            c[SUMS - 1] += 1.0;
        }
    }
    sums
}

/// Summed-area table over the cell grid, `(gh+1) × (gw+1) × SUMS`.
fn integral(sums: &[f32], gw: usize, gh: usize) -> Vec<f32> {
    let stride = (gw + 1) * SUMS;
    let mut t = vec![0f32; (gh + 1) * stride];
    for gy in 0..gh {
        let mut row = [0f32; SUMS];
        for gx in 0..gw {
            let cell = &sums[(gy * gw + gx) * SUMS..(gy * gw + gx + 1) * SUMS];
            for k in 0..SUMS {
                row[k] += cell[k];
                t[(gy + 1) * stride + (gx + 1) * SUMS + k] =
                    t[gy * stride + (gx + 1) * SUMS + k] + row[k];
            }
        }
    }
    t
}

/// Sum of cells `[x0, x1) × [y0, y1)` from the summed-area table.
fn block_sum(
    t: &[f32],
    gw: usize,
    (x0, y0): (usize, usize),
    (x1, y1): (usize, usize),
    out: &mut [f32; SUMS],
) {
    let stride = (gw + 1) * SUMS;
    for (k, o) in out.iter_mut().enumerate() {
        *o = t[y1 * stride + x1 * SUMS + k]
            - t[y0 * stride + x1 * SUMS + k]
            - t[y1 * stride + x0 * SUMS + k]
            + t[y0 * stride + x0 * SUMS + k];
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::features::cosine;

    fn two_patterns(w: u32, h: u32) -> RgbImage {
        // Left half: blue with vertical stripes; right half: blue with dots.
        RgbImage::from_fn(w, h, |x, y| {
            let blue = image::Rgb([40, 80, 200]);
            let white = image::Rgb([240, 240, 240]);
            if x < w / 2 {
                if (x / 3) % 2 == 0 { blue } else { white }
            } else if x % 6 < 2 && y % 6 < 2 {
                white
            } else {
                blue
            }
        })
    }

    #[test]
    fn map_geometry_and_normalisation() {
        let f = HandcraftedFeatures::new(HandcraftedConfig::default()).unwrap();
        let m = f.extract_one(&two_patterns(100, 60)).unwrap();
        assert_eq!((m.grid_w, m.grid_h, m.dim), (13, 8, DIM));
        assert_eq!(m.cell_px, (8.0, 8.0));
        for c in m.data.chunks_exact(DIM) {
            let n = c.iter().map(|v| v * v).sum::<f32>().sqrt();
            assert!(n > 0.5 && n <= 1.0 + 1e-4, "norm {n}");
        }
    }

    #[test]
    fn separates_patterns_of_the_same_colour() {
        let f = HandcraftedFeatures::new(HandcraftedConfig::default()).unwrap();
        let m = f.extract_one(&two_patterns(160, 80)).unwrap();
        let (l1, l2, r1) = (m.cell(2, 4), m.cell(4, 5), m.cell(16, 4));
        assert!(
            cosine(l1, l2) > cosine(l1, r1) + 0.1,
            "{} vs {}",
            cosine(l1, l2),
            cosine(l1, r1)
        );
    }

    #[test]
    fn resizing_keeps_image_coordinates() {
        let config = HandcraftedConfig {
            max_side: 80,
            ..HandcraftedConfig::default()
        };
        let f = HandcraftedFeatures::new(config).unwrap();
        let m = f.extract_one(&two_patterns(160, 80)).unwrap();
        assert_eq!((m.grid_w, m.grid_h), (10, 5));
        assert_eq!(m.cell_px, (16.0, 16.0));
    }

    #[test]
    fn rejects_bad_config_and_empty_images() {
        let bad = HandcraftedConfig {
            patch_px: 0,
            ..HandcraftedConfig::default()
        };
        assert!(HandcraftedFeatures::new(bad).is_err());
        let f = HandcraftedFeatures::new(HandcraftedConfig::default()).unwrap();
        assert!(f.extract_one(&RgbImage::new(0, 5)).is_err());
    }
}
