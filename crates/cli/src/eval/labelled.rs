//! Cases from real photographs with hand-labelled object outlines (`eval cases --labelled`,
//! e.g. tests/fixtures/real-masks/aria-objects.json): each object is one case whose ego and
//! robot image are the same photograph, the gaze its outline's most interior pixel, and both
//! ground truths its rasterised outline — so `eval segment` measures a segmenter's click and
//! automatic masks on real imagery, not only on the simulator's.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, ensure};
use gaze2act_perception::Mask;
use image::{GrayImage, Luma};
use imageproc::point::Point;
use serde::Deserialize;

use super::cases::{CaseRecord, prediction_paths};

#[derive(Debug, Deserialize)]
struct LabelFile {
    objects: Vec<LabelledObject>,
}

#[derive(Debug, Deserialize)]
struct LabelledObject {
    /// File name in the images folder.
    image: String,
    name: String,
    /// Outline vertices, full-resolution pixels.
    polygon: Vec<[f64; 2]>,
}

/// The outline filled as a mask (255 inside).
fn rasterise(width: u32, height: u32, polygon: &[[f64; 2]]) -> GrayImage {
    let mut mask = GrayImage::new(width, height);
    let mut points: Vec<Point<i32>> = polygon
        .iter()
        .map(|p| Point::new(p[0].round() as i32, p[1].round() as i32))
        .collect();
    points.dedup();
    if points.first() == points.last() {
        points.pop();
    }
    imageproc::drawing::draw_polygon_mut(&mut mask, &points, Luma([255]));
    mask
}

/// Writes one case per labelled object under `out`.
pub fn generate_labelled(labels: &Path, images: &Path, out: &Path) -> Result<Vec<CaseRecord>> {
    let text =
        std::fs::read_to_string(labels).with_context(|| format!("reading {}", labels.display()))?;
    let file: LabelFile =
        serde_json::from_str(&text).with_context(|| format!("parsing {}", labels.display()))?;
    let mut records = Vec::new();
    for (i, object) in file.objects.iter().enumerate() {
        ensure!(
            object.polygon.len() >= 3,
            "{}: object {i} ({}) needs at least 3 vertices",
            labels.display(),
            object.name
        );
        let path: PathBuf = images.join(&object.image);
        let photo = image::open(&path)
            .with_context(|| format!("reading {} (object {})", path.display(), object.name))?
            .to_rgb8();
        let (w, h) = photo.dimensions();
        let mask = rasterise(w, h, &object.polygon);
        let gaze = Mask::from_gray(&mask)
            .interior_point()
            .map(|p| [p.u, p.v])
            .with_context(|| format!("object {} has an empty outline", object.name))?;
        let stem = Path::new(&object.image)
            .file_stem()
            .map_or_else(|| format!("image{i}"), |s| s.to_string_lossy().into_owned());
        let kind = object.name.split('_').next().unwrap_or(&object.name);
        let category = format!("real_{kind}");
        let case = format!("{category}-{stem}-{}", object.name);
        let dir = out.join(&case);
        std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
        photo.save(dir.join("photo.png"))?;
        mask.save(dir.join("gt.png"))?;
        let rel = |name: &str| format!("{case}/{name}");
        let (out_json, out_mask) = prediction_paths(&case);
        let area = mask.pixels().filter(|p| p.0[0] > 0).count();
        records.push(CaseRecord {
            case: case.clone(),
            category,
            suite: "labelled".to_owned(),
            ego: rel("photo.png"),
            gaze,
            robot: rel("photo.png"),
            out_json,
            out_mask,
            gt_mask: Some(rel("gt.png")),
            gt_part_mask: None,
            gt_point: Some([f64::from(gaze[0]), f64::from(gaze[1])]),
            gt_ego_mask: Some(rel("gt.png")),
            target: Some(object.name.clone()),
            target_part: None,
            distractors: Vec::new(),
            ego_camera: None,
            robot_camera: None,
            ego_size: Some([w, h]),
            gt_pixels: Some(area),
            gt_ego_pixels: Some(area),
            gt_part_pixels: None,
            gt_ego_part_pixels: None,
            homography: None,
        });
    }
    Ok(records)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_outline_fills_and_its_interior_point_is_inside() {
        let mask = rasterise(
            40,
            30,
            &[[5.0, 5.0], [30.0, 5.0], [30.0, 20.0], [5.0, 20.0]],
        );
        let area = mask.pixels().filter(|p| p.0[0] > 0).count();
        assert!((26 * 16 - 30..=26 * 16 + 30).contains(&area), "{area}");
        let p = Mask::from_gray(&mask).interior_point().expect("inside");
        let (x, y) = (p.u, p.v);
        assert!(
            (15.0..=20.0).contains(&x) && (10.0..=15.0).contains(&y),
            "{x} {y}"
        );
    }
}
