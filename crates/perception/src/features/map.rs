//! The grid of descriptors one backend returns for one image.

use gaze2act_messages::PixelPoint;

use crate::Mask;

/// `grid_h × grid_w` cells of `dim` values each, row-major, every cell L2-normalised (or zero).
///
/// Cell `(gx, gy)` covers image pixels `origin + [gx, gx+1) · cell_px` horizontally (and likewise
/// vertically), so a map of a crop still speaks the full image's pixel coordinates.
#[derive(Debug, Clone, PartialEq)]
pub struct FeatureMap {
    pub grid_w: usize,
    pub grid_h: usize,
    pub dim: usize,
    /// Image pixels per cell, x and y.
    pub cell_px: (f32, f32),
    /// Image pixel of the top-left corner of cell (0, 0).
    pub origin: (f32, f32),
    pub data: Vec<f32>,
}

impl FeatureMap {
    pub fn cell(&self, gx: usize, gy: usize) -> &[f32] {
        let i = (gy * self.grid_w + gx) * self.dim;
        &self.data[i..i + self.dim]
    }

    /// The cell holding an image point, clamped to the grid.
    pub fn cell_of(&self, p: PixelPoint) -> (usize, usize) {
        let gx = ((p.u - self.origin.0) / self.cell_px.0).floor();
        let gy = ((p.v - self.origin.1) / self.cell_px.1).floor();
        (
            (gx.max(0.0) as usize).min(self.grid_w - 1),
            (gy.max(0.0) as usize).min(self.grid_h - 1),
        )
    }

    /// Image point at a (fractional) grid position's centre.
    pub fn cell_centre(&self, gx: f32, gy: f32) -> PixelPoint {
        PixelPoint::new(
            self.origin.0 + (gx + 0.5) * self.cell_px.0,
            self.origin.1 + (gy + 0.5) * self.cell_px.1,
        )
    }

    /// Per cell, the fraction of its pixels inside `mask` (pixels outside the map are ignored).
    pub fn coverage(&self, mask: &Mask) -> Vec<f32> {
        let mut inside = vec![0u32; self.grid_w * self.grid_h];
        let mut total = vec![0u32; self.grid_w * self.grid_h];
        let bits = mask.bits();
        let w = mask.width() as usize;
        let Some(b) = mask.bbox() else {
            return vec![0.0; self.grid_w * self.grid_h];
        };
        // Only cells the box touches can be covered; count their pixels fully.
        let cell_range = |lo: u32, hi: u32, origin: f32, px: f32, limit: usize| {
            let c0 = ((lo as f32 - origin) / px).floor().max(0.0) as usize;
            let c1 = (((hi as f32 - origin) / px).ceil().max(0.0) as usize).min(limit);
            let p0 = (origin + c0 as f32 * px).floor().max(0.0) as usize;
            let p1 = (origin + c1 as f32 * px).ceil().max(0.0) as usize;
            (p0, p1)
        };
        let (px0, px1) = cell_range(b.x0, b.x1, self.origin.0, self.cell_px.0, self.grid_w);
        let (py0, py1) = cell_range(b.y0, b.y1, self.origin.1, self.cell_px.1, self.grid_h);
        let px1 = px1.min(w);
        for y in py0..py1.min(mask.height() as usize) {
            let gy = ((y as f32 + 0.5 - self.origin.1) / self.cell_px.1).floor();
            if gy < 0.0 || gy as usize >= self.grid_h {
                continue;
            }
            let row = gy as usize * self.grid_w;
            for (i, &b) in bits[y * w + px0.min(px1)..y * w + px1].iter().enumerate() {
                let x = px0 + i;
                let gx = ((x as f32 + 0.5 - self.origin.0) / self.cell_px.0).floor();
                if gx < 0.0 || gx as usize >= self.grid_w {
                    continue;
                }
                total[row + gx as usize] += 1;
                inside[row + gx as usize] += u32::from(b);
            }
        }
        inside
            .iter()
            .zip(&total)
            .map(|(&i, &t)| if t == 0 { 0.0 } else { i as f32 / t as f32 })
            .collect()
    }

    /// Weighted mean of the cells (weights per cell, e.g. [`Self::coverage`]); `None` when all
    /// weights are zero.
    pub fn weighted_mean(&self, weights: &[f32]) -> Option<Vec<f32>> {
        let mut acc = vec![0f32; self.dim];
        let mut sum = 0f32;
        for (i, &w) in weights.iter().enumerate() {
            if w <= 0.0 {
                continue;
            }
            sum += w;
            for (a, &v) in acc
                .iter_mut()
                .zip(&self.data[i * self.dim..(i + 1) * self.dim])
            {
                *a += w * v;
            }
        }
        (sum > 0.0).then(|| {
            acc.iter_mut().for_each(|a| *a /= sum);
            acc
        })
    }

    /// Masked mean feature: `f = 1/|M| Σ_{p∈M} φ[p]` with cells weighted by how much of them `M`
    /// covers. `min_coverage` drops cells mostly outside the mask (their descriptor is mostly
    /// background); when that leaves nothing, every touched cell counts.
    pub fn masked_mean(&self, mask: &Mask, min_coverage: f32) -> Option<Vec<f32>> {
        let mut cov = self.coverage(mask);
        let strong: Vec<f32> = cov
            .iter()
            .map(|&c| if c >= min_coverage { c } else { 0.0 })
            .collect();
        if strong.iter().any(|&c| c > 0.0) {
            cov = strong;
        }
        self.weighted_mean(&cov)
    }

    /// Mean of the `(2r+1)²` cells around `(gx, gy)` (clipped to the grid).
    pub fn neighbourhood_mean(&self, gx: usize, gy: usize, r: usize) -> Vec<f32> {
        let mut weights = vec![0f32; self.grid_w * self.grid_h];
        for y in gy.saturating_sub(r)..(gy + r + 1).min(self.grid_h) {
            for x in gx.saturating_sub(r)..(gx + r + 1).min(self.grid_w) {
                weights[y * self.grid_w + x] = 1.0;
            }
        }
        self.weighted_mean(&weights)
            .unwrap_or_else(|| vec![0.0; self.dim])
    }

    /// Cosine similarity of every cell to `query`.
    pub fn similarity(&self, query: &[f32]) -> Vec<f32> {
        let qn = norm(query);
        self.data
            .chunks_exact(self.dim)
            .map(|c| {
                let (dot, cn) = c
                    .iter()
                    .zip(query)
                    .fold((0f32, 0f32), |(d, n), (&a, &b)| (d + a * b, n + a * a));
                if qn == 0.0 || cn == 0.0 {
                    0.0
                } else {
                    dot / (qn * cn.sqrt())
                }
            })
            .collect()
    }
}

/// Cosine similarity of two vectors (0 when either is zero).
pub fn cosine(a: &[f32], b: &[f32]) -> f32 {
    let (na, nb) = (norm(a), norm(b));
    if na == 0.0 || nb == 0.0 {
        return 0.0;
    }
    a.iter().zip(b).map(|(x, y)| x * y).sum::<f32>() / (na * nb)
}

fn norm(v: &[f32]) -> f32 {
    v.iter().map(|x| x * x).sum::<f32>().sqrt()
}
