//! Binary masks as 8-bit PNG files (255 inside, 0 outside; read back as "≥ 128 is inside").

use std::path::Path;

use anyhow::{Context, Result, ensure};

/// A binary mask, row-major.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BinaryMask {
    pub width: u32,
    pub height: u32,
    pub data: Vec<bool>,
}

impl BinaryMask {
    pub fn new(width: u32, height: u32, data: Vec<bool>) -> Result<Self> {
        ensure!(
            data.len() == width as usize * height as usize,
            "mask of {width}x{height} needs {} pixels, got {}",
            width as usize * height as usize,
            data.len()
        );
        Ok(Self {
            width,
            height,
            data,
        })
    }

    /// Pixels inside.
    pub fn area(&self) -> usize {
        self.data.iter().filter(|&&b| b).count()
    }

    /// Whether the pixel containing `[x, y]` (pixel centres at +0.5) is inside; `false` outside
    /// the image or for non-finite coordinates.
    pub fn contains_point(&self, point: [f64; 2]) -> bool {
        let [x, y] = point;
        if !(x.is_finite() && y.is_finite()) || x < 0.0 || y < 0.0 {
            return false;
        }
        let (col, row) = (x.floor() as u64, y.floor() as u64);
        if col >= u64::from(self.width) || row >= u64::from(self.height) {
            return false;
        }
        self.data[row as usize * self.width as usize + col as usize]
    }

    /// Intersection over union with a mask of the same size (1 when both are empty).
    pub fn iou(&self, other: &BinaryMask) -> Result<f64> {
        ensure!(
            (self.width, self.height) == (other.width, other.height),
            "mask sizes differ: {}x{} vs {}x{}",
            self.width,
            self.height,
            other.width,
            other.height
        );
        let (mut inter, mut union) = (0usize, 0usize);
        for (&a, &b) in self.data.iter().zip(&other.data) {
            inter += usize::from(a && b);
            union += usize::from(a || b);
        }
        Ok(if union == 0 {
            1.0
        } else {
            inter as f64 / union as f64
        })
    }

    /// Saves as an 8-bit grey PNG, 255 inside.
    pub fn save_png(&self, path: &Path) -> Result<()> {
        let bytes: Vec<u8> = self.data.iter().map(|&b| if b { 255 } else { 0 }).collect();
        image::save_buffer(
            path,
            &bytes,
            self.width,
            self.height,
            image::ExtendedColorType::L8,
        )
        .with_context(|| format!("writing {}", path.display()))
    }

    /// Loads any image; a pixel is inside when its grey value (alpha ignored) is ≥ 128.
    pub fn load_png(path: &Path) -> Result<Self> {
        let img = image::open(path)
            .with_context(|| format!("reading mask {}", path.display()))?
            .into_luma8();
        let (width, height) = img.dimensions();
        let data = img.into_raw().into_iter().map(|v| v >= 128).collect();
        Self::new(width, height, data)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn iou_and_point_lookup() {
        let a = BinaryMask::new(
            4,
            2,
            vec![true, true, false, false, true, true, false, false],
        )
        .expect("mask");
        let b = BinaryMask::new(
            4,
            2,
            vec![false, true, true, false, false, true, true, false],
        )
        .expect("mask");
        assert!((a.iou(&b).expect("same size") - 2.0 / 6.0).abs() < 1e-12);
        assert_eq!(a.iou(&a).expect("same size"), 1.0);
        assert!(a.contains_point([1.9, 0.1]));
        assert!(!a.contains_point([2.0, 0.1]));
        assert!(!a.contains_point([-0.1, 0.5]));
        assert!(!a.contains_point([0.5, 2.0]));
        assert!(!a.contains_point([f64::NAN, 0.5]));
        let c = BinaryMask::new(2, 2, vec![false; 4]).expect("mask");
        assert!(a.iou(&c).is_err());
        assert!(BinaryMask::new(2, 2, vec![false; 3]).is_err());
    }

    #[test]
    fn png_round_trip() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("m.png");
        let m = BinaryMask::new(3, 2, vec![true, false, true, false, false, true]).expect("mask");
        m.save_png(&path).expect("save");
        assert_eq!(BinaryMask::load_png(&path).expect("load"), m);
        assert_eq!(m.area(), 3);
    }
}
