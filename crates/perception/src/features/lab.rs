//! sRGB (D65) → CIELAB, table-driven: the perceptual colour space both the cell descriptors and
//! the colour histograms work in.

use std::sync::OnceLock;

/// Samples of the Lab companding function `f(t)` on `[0, F_MAX]`, read at the nearest one:
/// fine enough that L, a and b stay within about 0.1 of the exact values.
const F_SAMPLES: usize = 16_384;
const F_MAX: f32 = 1.1;

/// The conversion's tables, built once. Hot loops fetch them once ([`LabTables::get`]) and
/// convert with [`LabTables::convert`].
pub struct LabTables {
    /// sRGB byte → linear light.
    linear: [f32; 256],
    /// `f(t)` sampled on `[0, F_MAX]`.
    f: Box<[f32; F_SAMPLES + 1]>,
}

impl LabTables {
    pub fn get() -> &'static Self {
        static TABLES: OnceLock<LabTables> = OnceLock::new();
        TABLES.get_or_init(|| {
            let mut linear = [0f32; 256];
            for (i, v) in linear.iter_mut().enumerate() {
                let c = i as f32 / 255.0;
                *v = if c <= 0.04045 {
                    c / 12.92
                } else {
                    ((c + 0.055) / 1.055).powf(2.4)
                };
            }
            let mut f = Box::new([0f32; F_SAMPLES + 1]);
            for (i, v) in f.iter_mut().enumerate() {
                *v = f_exact(i as f32 / F_SAMPLES as f32 * F_MAX);
            }
            LabTables { linear, f }
        })
    }

    #[inline]
    fn f(&self, t: f32) -> f32 {
        // `as` saturates: negative and NaN read sample 0.
        let i = (t * (F_SAMPLES as f32 / F_MAX) + 0.5) as usize;
        self.f[i.min(F_SAMPLES)]
    }

    /// One sRGB pixel in CIELAB: L in 0..100, a and b roughly −100..100.
    #[inline]
    pub fn convert(&self, [r, g, b]: [u8; 3]) -> [f32; 3] {
        let (r, g, b) = (
            self.linear[r as usize],
            self.linear[g as usize],
            self.linear[b as usize],
        );
        let x = (0.412_456 * r + 0.357_576 * g + 0.180_438 * b) / 0.950_47;
        let y = 0.212_673 * r + 0.715_152 * g + 0.072_175 * b;
        let z = (0.019_334 * r + 0.119_192 * g + 0.950_304 * b) / 1.088_83;
        let (fx, fy, fz) = (self.f(x), self.f(y), self.f(z));
        [116.0 * fy - 16.0, 500.0 * (fx - fy), 200.0 * (fy - fz)]
    }
}

fn f_exact(t: f32) -> f32 {
    if t > 0.008_856 {
        t.cbrt()
    } else {
        7.787 * t + 16.0 / 116.0
    }
}

/// One sRGB pixel in CIELAB: L in 0..100, a and b roughly −100..100.
pub fn srgb_to_lab(rgb: [u8; 3]) -> [f32; 3] {
    LabTables::get().convert(rgb)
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
            assert!((LabTables::get().f(t) - f_exact(t)).abs() < 1e-3, "f({t})");
        }
    }
}
