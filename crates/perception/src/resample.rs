//! Colour image resampling (segmentation and feature working copies, zoomed ego regions):
//! bilinear (a triangle filter, widened when shrinking), SIMD-accelerated by
//! `fast_image_resize`.

use fast_image_resize as fir;
use image::RgbImage;

/// `image` resampled to `width × height` (both at least 1).
pub fn resize_rgb(image: &RgbImage, width: u32, height: u32) -> RgbImage {
    let (width, height) = (width.max(1), height.max(1));
    if image.dimensions() == (width, height) {
        return image.clone();
    }
    let mut out = RgbImage::new(width, height);
    let options = fir::ResizeOptions::new()
        .resize_alg(fir::ResizeAlg::Convolution(fir::FilterType::Bilinear));
    // Both are 8-bit RGB buffers of the sizes given, which is all `resize` checks.
    fir::Resizer::new()
        .resize(image, &mut out, &options)
        .expect("8-bit RGB to 8-bit RGB of non-zero size is supported");
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn halving_averages_neighbours() {
        // Columns alternate black and white: halved, every pixel away from the border (where
        // the filter sees fewer pixels) is mid-grey.
        let img = RgbImage::from_fn(8, 4, |x, _| {
            image::Rgb([if x % 2 == 0 { 0 } else { 255 }; 3])
        });
        let half = resize_rgb(&img, 4, 2);
        assert_eq!(half.dimensions(), (4, 2));
        for x in 1..3 {
            let p = half.get_pixel(x, 1);
            assert!((120..=135).contains(&p[0]), "{p:?} at {x}");
        }
    }

    #[test]
    fn enlarging_keeps_a_flat_image_flat() {
        let img = RgbImage::from_pixel(3, 2, image::Rgb([10, 200, 30]));
        let big = resize_rgb(&img, 17, 9);
        assert!(big.pixels().all(|p| p.0 == [10, 200, 30]));
    }
}
