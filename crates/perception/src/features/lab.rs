//! sRGB (D65) → CIELAB, table-driven: the perceptual colour space both the cell descriptors and
//! the colour histograms work in.

use std::sync::OnceLock;

/// sRGB byte → linear light.
fn linear() -> &'static [f32; 256] {
    static TABLE: OnceLock<[f32; 256]> = OnceLock::new();
    TABLE.get_or_init(|| {
        let mut t = [0f32; 256];
        for (i, v) in t.iter_mut().enumerate() {
            let c = i as f32 / 255.0;
            *v = if c <= 0.04045 {
                c / 12.92
            } else {
                ((c + 0.055) / 1.055).powf(2.4)
            };
        }
        t
    })
}

/// Samples of the Lab companding function `f(t)` on `[0, F_MAX]`, interpolated linearly.
const F_SAMPLES: usize = 4096;
const F_MAX: f32 = 1.1;

fn f_table() -> &'static [f32] {
    static TABLE: OnceLock<Vec<f32>> = OnceLock::new();
    TABLE.get_or_init(|| {
        (0..=F_SAMPLES)
            .map(|i| f_exact(i as f32 / F_SAMPLES as f32 * F_MAX))
            .collect()
    })
}

fn f_exact(t: f32) -> f32 {
    if t > 0.008_856 {
        t.cbrt()
    } else {
        7.787 * t + 16.0 / 116.0
    }
}

fn f(t: f32) -> f32 {
    let x = t.clamp(0.0, F_MAX) / F_MAX * F_SAMPLES as f32;
    let i = (x as usize).min(F_SAMPLES - 1);
    let table = f_table();
    table[i] + (x - i as f32) * (table[i + 1] - table[i])
}

/// One sRGB pixel in CIELAB: L in 0..100, a and b roughly −100..100.
pub fn srgb_to_lab([r, g, b]: [u8; 3]) -> [f32; 3] {
    let lin = linear();
    let (r, g, b) = (lin[r as usize], lin[g as usize], lin[b as usize]);
    let x = (0.412_456 * r + 0.357_576 * g + 0.180_438 * b) / 0.950_47;
    let y = 0.212_673 * r + 0.715_152 * g + 0.072_175 * b;
    let z = (0.019_334 * r + 0.119_192 * g + 0.950_304 * b) / 1.088_83;
    let (fx, fy, fz) = (f(x), f(y), f(z));
    [116.0 * fy - 16.0, 500.0 * (fx - fy), 200.0 * (fy - fz)]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_reference_values() {
        // White, black and sRGB red (CIE reference values).
        let close = |a: [f32; 3], b: [f32; 3]| a.iter().zip(&b).all(|(x, y)| (x - y).abs() < 0.1);
        assert!(close(srgb_to_lab([255, 255, 255]), [100.0, 0.0, 0.0]));
        assert!(close(srgb_to_lab([0, 0, 0]), [0.0, 0.0, 0.0]));
        let red = srgb_to_lab([255, 0, 0]);
        assert!(close(red, [53.24, 80.09, 67.20]), "{red:?}");
        // The table agrees with the exact function everywhere it is used.
        for i in 0..1000 {
            let t = i as f32 / 1000.0;
            assert!((f(t) - f_exact(t)).abs() < 1e-4, "f({t})");
        }
    }
}
