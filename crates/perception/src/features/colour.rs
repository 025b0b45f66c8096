//! Colour histograms of masked regions: the proportions of an object's colours (a checkered
//! cup is half white, a plain one mostly blue), which cell means blur together. Pixel-level, so
//! they hold up on objects only a few cells wide (far objects in a wide first-person view).

use image::RgbImage;

use crate::Mask;

/// Bins of the CIE Lab histogram: lightness, then the two chroma axes.
const L_BINS: usize = 4;
const AB_BINS: usize = 8;
/// Chroma range covered by the bins (beyond it: the last bin).
const AB_RANGE: f32 = 80.0;

/// A normalised soft Lab histogram of `image`'s pixels inside `mask` (sized like the image),
/// seen at a common scale: the object's box is averaged down to cells so its longer side is
/// `side_px` cells, so an object far away in one view (its pattern blurred) and near in the
/// other compare alike. `None` for an empty mask.
pub fn colour_histogram(image: &RgbImage, mask: &Mask, side_px: u32) -> Option<Vec<f32>> {
    let b = mask.bbox()?;
    let (bw, bh) = (b.width() as usize, b.height() as usize);
    let scale = (side_px.max(4) as f32 / bw.max(bh) as f32).min(1.0);
    let (gw, gh) = (
        ((bw as f32 * scale).round() as usize).max(1),
        ((bh as f32 * scale).round() as usize).max(1),
    );
    // Per cell of the common scale: the summed colour of its inside pixels, their count and
    // the cell's pixel count. A cell is inside when at least half its pixels are, and has the
    // mean colour of those (the background does not bleed in).
    let mut sums = vec![[0u32; 4]; gw * gh];
    let mut sizes = vec![0u32; gw * gh];
    for y in b.y0..b.y1 {
        let row = ((y - b.y0) as usize * gh / bh) * gw;
        for x in b.x0..b.x1 {
            let cell = row + (x - b.x0) as usize * gw / bw;
            sizes[cell] += 1;
            if mask.get(x, y) {
                let p = image.get_pixel(x, y).0;
                let s = &mut sums[cell];
                s[0] += u32::from(p[0]);
                s[1] += u32::from(p[1]);
                s[2] += u32::from(p[2]);
                s[3] += 1;
            }
        }
    }
    let mut hist = vec![0f32; L_BINS * AB_BINS * AB_BINS];
    let mut total = 0f32;
    let tables = super::lab::LabTables::get();
    for (s, &size) in sums.iter().zip(&sizes) {
        if s[3] == 0 || 2 * s[3] < size {
            continue;
        }
        let mean = |c: usize| ((s[c] + s[3] / 2) / s[3]) as u8;
        add_soft(&mut hist, tables.convert([mean(0), mean(1), mean(2)]));
        total += 1.0;
    }
    (total > 0.0).then(|| {
        hist.iter_mut().for_each(|h| *h /= total);
        hist
    })
}

/// Adds one colour to the histogram with soft binning along each axis: a colour near a bin
/// edge counts in both bins, so a small lighting change between the views moves weight
/// smoothly.
fn add_soft(hist: &mut [f32], [l, a, b]: [f32; 3]) {
    let soft = |v: f32, lo: f32, hi: f32, n: usize| -> [(usize, f32); 2] {
        let t = ((v - lo) / (hi - lo) * n as f32 - 0.5).clamp(0.0, n as f32 - 1.0);
        let i = t.floor() as usize;
        let f = t - i as f32;
        [(i, 1.0 - f), ((i + 1).min(n - 1), f)]
    };
    for (li, lw) in soft(l, 0.0, 100.0, L_BINS) {
        for (ai, aw) in soft(a, -AB_RANGE, AB_RANGE, AB_BINS) {
            for (bi, bw) in soft(b, -AB_RANGE, AB_RANGE, AB_BINS) {
                hist[(li * AB_BINS + ai) * AB_BINS + bi] += lw * aw * bw;
            }
        }
    }
}

/// Bhattacharyya coefficient of two normalised histograms: 1 for identical, 0 for disjoint.
pub fn histogram_similarity(p: &[f32], q: &[f32]) -> f32 {
    p.iter()
        .zip(q)
        .map(|(a, b)| (a * b).sqrt())
        .sum::<f32>()
        .min(1.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tells_colour_proportions_apart() {
        // Left half blue, right half white; a mask over all of it vs one over the blue only.
        let img = RgbImage::from_fn(40, 20, |x, _| {
            if x < 20 {
                image::Rgb([30, 50, 200])
            } else {
                image::Rgb([240, 240, 240])
            }
        });
        let all = colour_histogram(&img, &Mask::from_fn(40, 20, |_, _| true), 64).unwrap();
        let blue = colour_histogram(&img, &Mask::from_fn(40, 20, |x, _| x < 20), 64).unwrap();
        let sum: f32 = all.iter().sum();
        assert!((sum - 1.0).abs() < 1e-4);
        assert!((histogram_similarity(&all, &all) - 1.0).abs() < 1e-4);
        let half = histogram_similarity(&all, &blue);
        assert!((0.6..0.8).contains(&half), "{half}");
        assert!(colour_histogram(&img, &Mask::new(40, 20), 64).is_none());
    }
}
