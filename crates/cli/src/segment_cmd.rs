//! `gaze2act segment`: what the configured segmenter finds in one image — to check a segmenter
//! (or its settings) before an ablation, and to see what grounding had to choose from.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use gaze2act_perception::segment::Segmenter;
use gaze2act_perception::{Mask, PerceptionConfig};
use serde_json::json;

use crate::ground_cmd::{parse_pixel, read_rgb};

/// Segment one image automatically and draw the masks.
#[derive(Debug, clap::Args)]
#[command(after_help = "Examples:
  gaze2act segment --image robot.png --out objects.png --out-json objects.json
  gaze2act segment --image robot.png --candidates --config configs/perception.yml --out all.png
  gaze2act segment --image robot.png --out objects.png --out-masks masks/
  gaze2act segment --image robot.png --point 446,227 --config configs/perception-sim-sam.yml --out click.png

OUT.json: [{\"index\":i,\"area\":px,\"bbox\":[x0,y0,x1,y1],\"centroid\":[u,v]}, …] (bbox max exclusive),
in the order the overlay numbers them by colour.")]
pub struct SegmentArgs {
    /// Image to segment: PNG or JPEG, any size, colour or grayscale.
    #[arg(long)]
    image: PathBuf,
    /// Perception config (YAML, `grounding.segmenter`); defaults when absent.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Every candidate granularity instead of the whole objects only.
    #[arg(long, conflicts_with = "point")]
    candidates: bool,
    /// A click instead of automatic mode: the masks the point prompt answers, finest first.
    #[arg(long, value_name = "U,V")]
    point: Option<String>,
    /// Where to write the overlay (each mask tinted in its own colour and outlined).
    #[arg(long)]
    out: PathBuf,
    /// Where to write the masks' areas, boxes and centroids.
    #[arg(long)]
    out_json: Option<PathBuf>,
    /// Folder to write every mask to, as `mask-<index>.png` (8-bit, 255 inside).
    #[arg(long)]
    out_masks: Option<PathBuf>,
}

/// The `grounding.segmenter` of the perception config at `path` (the default one without).
pub(crate) fn configured_segmenter(path: Option<&Path>) -> Result<Box<dyn Segmenter>> {
    let config = PerceptionConfig::from_optional_file(path)?;
    config
        .grounding
        .segmenter
        .build()
        .context("building the segmenter")
}

pub fn run(args: SegmentArgs) -> Result<()> {
    let segmenter = configured_segmenter(args.config.as_deref())?;
    let image = read_rgb(&args.image, "input")?;
    let point = args
        .point
        .as_deref()
        .map(|p| parse_pixel(p, "--point", "pixels of --image"))
        .transpose()?;
    let mut masks = match point {
        Some(p) => segmenter.at_point(&image, p)?,
        None if args.candidates => segmenter.automatic(&image)?.candidates,
        None => segmenter.automatic(&image)?.objects,
    };
    // Largest first, so small masks are drawn over the ones that contain them.
    masks.sort_by_key(|m| std::cmp::Reverse(m.area()));
    let overlay = draw(&image, &masks);
    overlay
        .save(&args.out)
        .with_context(|| format!("writing {}", args.out.display()))?;
    if let Some(dir) = &args.out_masks {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        for (i, m) in masks.iter().enumerate() {
            let path = dir.join(format!("mask-{i}.png"));
            m.to_gray()
                .save(&path)
                .with_context(|| format!("writing {}", path.display()))?;
        }
    }
    if let Some(path) = &args.out_json {
        let rows: Vec<_> = masks
            .iter()
            .enumerate()
            .map(|(i, m)| {
                let b = m.bbox();
                let c = m.centroid();
                json!({
                    "index": i,
                    "area": m.area(),
                    "bbox": b.map(|b| [b.x0, b.y0, b.x1, b.y1]),
                    "centroid": c.map(|c| [c.u, c.v]),
                })
            })
            .collect();
        std::fs::write(path, serde_json::to_string_pretty(&rows)?)
            .with_context(|| format!("writing {}", path.display()))?;
    }
    eprintln!(
        "{} {} in {}",
        masks.len(),
        match (point, args.candidates) {
            (Some(_), _) => "masks at the point",
            (None, true) => "candidates",
            (None, false) => "objects",
        },
        args.image.display()
    );
    Ok(())
}

/// Mask `i`'s colour: hues spread by the golden angle, so neighbours in the list differ.
fn colour(i: usize) -> [u8; 3] {
    let h = (i as f32 * 137.508).rem_euclid(360.0) / 60.0;
    let x = 1.0 - (h.rem_euclid(2.0) - 1.0).abs();
    let (r, g, b) = match h as u32 {
        0 => (1.0, x, 0.0),
        1 => (x, 1.0, 0.0),
        2 => (0.0, 1.0, x),
        3 => (0.0, x, 1.0),
        4 => (x, 0.0, 1.0),
        _ => (1.0, 0.0, x),
    };
    [(r * 255.0) as u8, (g * 255.0) as u8, (b * 255.0) as u8]
}

fn draw(image: &image::RgbImage, masks: &[Mask]) -> image::RgbImage {
    let mut out = image.clone();
    let (w, h) = image.dimensions();
    for (i, m) in masks.iter().enumerate() {
        let c = colour(i);
        for y in 0..h {
            for x in 0..w {
                if !m.get(x, y) {
                    continue;
                }
                let edge = x == 0
                    || y == 0
                    || x + 1 == w
                    || y + 1 == h
                    || !m.get(x - 1, y)
                    || !m.get(x + 1, y)
                    || !m.get(x, y - 1)
                    || !m.get(x, y + 1);
                let p = out.get_pixel_mut(x, y);
                for k in 0..3 {
                    p[k] = if edge {
                        c[k]
                    } else {
                        ((u16::from(p[k]) + u16::from(c[k])) / 2) as u8
                    };
                }
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn overlay_tints_inside_and_outlines_the_edge() {
        let image = image::RgbImage::from_pixel(8, 8, image::Rgb([0, 0, 0]));
        let mask = Mask::from_fn(8, 8, |x, y| (2..6).contains(&x) && (2..6).contains(&y));
        let out = draw(&image, &[mask]);
        assert_eq!(out.get_pixel(2, 2).0, colour(0));
        assert_eq!(out.get_pixel(3, 3).0, colour(0).map(|c| c / 2));
        assert_eq!(out.get_pixel(0, 0).0, [0, 0, 0]);
    }

    #[test]
    fn neighbouring_masks_get_different_colours() {
        for i in 0..20 {
            assert_ne!(colour(i), colour(i + 1));
        }
    }
}
