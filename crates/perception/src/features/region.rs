//! Features of a zoomed region: crop, resize, extract, and map the cells back to the full image.

use gaze2act_messages::PixelBox;
use image::RgbImage;

use super::{FeatureExtractor, FeatureMap};
use crate::PerceptionError;

/// Largest zoomed region handed to a backend, in pixels; bigger zooms are scaled down to this.
const MAX_ZOOMED_PIXELS: f32 = 1_200_000.0;

/// Features of `region` of `image` resized by `zoom` (>1 enlarges), in `image`'s coordinates.
pub fn extract_region(
    extractor: &dyn FeatureExtractor,
    image: &RgbImage,
    region: PixelBox,
    zoom: f32,
) -> Result<FeatureMap, PerceptionError> {
    let x1 = region.x1.min(image.width());
    let y1 = region.y1.min(image.height());
    let (rw, rh) = (x1.saturating_sub(region.x0), y1.saturating_sub(region.y0));
    if rw == 0 || rh == 0 || !zoom.is_finite() || zoom <= 0.0 {
        return Err(PerceptionError::Invalid {
            what: "feature region",
            reason: format!(
                "{region:?} at zoom {zoom} is empty in a {}×{} image",
                image.width(),
                image.height()
            ),
        });
    }
    let zoom = zoom.min((MAX_ZOOMED_PIXELS / (rw as f32 * rh as f32)).sqrt());
    let (zw, zh) = (
        ((rw as f32 * zoom).round() as u32).max(1),
        ((rh as f32 * zoom).round() as u32).max(1),
    );
    let crop = image::imageops::crop_imm(image, region.x0, region.y0, rw, rh).to_image();
    let zoomed = if (zw, zh) == (rw, rh) {
        crop
    } else {
        crate::resample::resize_rgb(&crop, zw, zh)
    };
    let mut map = extractor
        .extract(&[&zoomed])?
        .pop()
        .ok_or_else(|| PerceptionError::Backend {
            backend: extractor.name().to_owned(),
            reason: "returned no feature map for one image".into(),
        })?;
    let (sx, sy) = (rw as f32 / zw as f32, rh as f32 / zh as f32);
    map.cell_px = (map.cell_px.0 * sx, map.cell_px.1 * sy);
    map.origin = (
        region.x0 as f32 + map.origin.0 * sx,
        region.y0 as f32 + map.origin.1 * sy,
    );
    Ok(map)
}
