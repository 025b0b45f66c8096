//! 256-entry colour lookup tables for the heatmap, built once.

use std::sync::LazyLock;

use super::config::ColourMap;

/// RGB colour for each quantised heatmap level 0–255.
pub(crate) type Lut = [[u8; 3]; 256];

static JET: LazyLock<Lut> = LazyLock::new(|| build(jet));
static HOT: LazyLock<Lut> = LazyLock::new(|| build(hot));

/// The table of a colour map.
pub(crate) fn lut(map: ColourMap) -> &'static Lut {
    match map {
        ColourMap::Jet => &JET,
        ColourMap::Hot => &HOT,
    }
}

fn build(f: fn(f32) -> [f32; 3]) -> Lut {
    let mut lut = [[0u8; 3]; 256];
    for (i, entry) in lut.iter_mut().enumerate() {
        let rgb = f(i as f32 / 255.0);
        *entry = rgb.map(|c| (c.clamp(0.0, 1.0) * 255.0).round() as u8);
    }
    lut
}

/// The piecewise-linear jet map: each channel is a trapezoid, blue peaking at 1/4, green at 1/2,
/// red at 3/4; 0 is dark blue (0, 0, 0.5), 1 dark red (0.5, 0, 0).
fn jet(x: f32) -> [f32; 3] {
    let ramp = |centre: f32| 1.5 - (4.0 * x - centre).abs();
    [ramp(3.0), ramp(2.0), ramp(1.0)]
}

fn hot(x: f32) -> [f32; 3] {
    [3.0 * x, 3.0 * x - 1.0, 3.0 * x - 2.0]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn jet_ends_and_middle() {
        let lut = lut(ColourMap::Jet);
        assert_eq!(lut[0], [0, 0, 128]);
        assert_eq!(lut[255], [128, 0, 0]);
        // x = 0.5: green full, red and blue at 0.5.
        assert_eq!(lut[128][1], 255);
        assert!((lut[128][0] as i32 - 128).abs() <= 2 && (lut[128][2] as i32 - 126).abs() <= 2);
    }

    #[test]
    fn hot_ends() {
        let lut = lut(ColourMap::Hot);
        assert_eq!(lut[0], [0, 0, 0]);
        assert_eq!(lut[255], [255, 255, 255]);
    }
}
