//! `gaze2act bench render`: time of drawing the visual prompt onto one frame, on a synthetic but
//! realistic case (textured frame, a tilted elliptical object mask of ~120×100 px at 640×480, the
//! fixation inside it), optionally saved so that other tools can draw the identical prompt.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use clap::Args;
use gaze2act_messages::PixelPoint;
use gaze2act_perception::{Mask, PromptConfig, PromptMode, SlotPrompt, render_prompts};
use image::{Rgb, RgbImage};

use crate::bench_timing::{report, time_stage};

#[derive(Args)]
pub struct RenderBenchArgs {
    /// Frame size WxH; the object mask and the point scale with it.
    #[arg(long, default_value = "640x480", value_parser = parse_size)]
    size: (u32, u32),
    /// Timed frames (after 5 untimed ones).
    #[arg(long, default_value_t = 500)]
    iters: usize,
    /// contour, heatmap, contour+heatmap or none; the other settings are the config defaults.
    #[arg(long, default_value = "contour+heatmap", value_parser = parse_mode)]
    mode: PromptMode,
    /// Also write DIR/image.png, DIR/mask.png, DIR/point.json (point and prompt settings) and
    /// DIR/rust.png (the prompted frame) for a side-by-side run of another implementation.
    #[arg(long, value_name = "DIR")]
    save_case: Option<PathBuf>,
}

pub fn run(args: RenderBenchArgs) -> Result<()> {
    let (w, h) = args.size;
    let config = PromptConfig {
        mode: args.mode,
        ..PromptConfig::default()
    };
    let (frame, mask, point) = synthetic_case(w, h);
    let prompt = SlotPrompt::new(0, &mask, Some(point));
    if !prompt.point_in_mask {
        bail!("the synthetic point {point:?} fell outside its mask at {w}x{h}; use a larger size");
    }

    let mut prompted = frame.clone();
    let stats = render_prompts(&mut prompted, &[prompt], &config)?;
    let s = stats.slots[0];
    eprintln!(
        "case: {w}x{h}, mask {} px, point ({:.1}, {:.1}), mode {}: contour {} px, heatmap {} px",
        mask.area(),
        point.u,
        point.v,
        config.mode,
        s.contour_pixels,
        s.heatmap_pixels
    );
    if let Some(dir) = &args.save_case {
        save_case(dir, &frame, &mask, point, &config, &prompted, args.iters)?;
        eprintln!("case saved in {}", dir.display());
    }

    // Drawn in place on the same frame each time, as a node does; the cost does not depend on
    // the pixel values, so the blends piling up do not change it.
    let mut target = frame;
    let mut failed = None;
    let timing = time_stage("render", (w, h), args.iters, || {
        if let Err(e) = render_prompts(&mut target, &[prompt], &config) {
            failed.get_or_insert(e);
        }
    });
    if let Some(e) = failed {
        return Err(e).context("render failed while timing");
    }
    report(&timing);
    Ok(())
}

/// A textured frame, a tilted elliptical object mask (120×100 px at 640×480) and a fixation inside.
fn synthetic_case(w: u32, h: u32) -> (RgbImage, Mask, PixelPoint) {
    let (sx, sy) = (w as f32 / 640.0, h as f32 / 480.0);
    let frame = RgbImage::from_fn(w, h, |x, y| {
        // Smooth gradients, a soft checkerboard and per-pixel hash noise, like a table scene.
        let n = hash(x, y) % 24;
        let check = if ((x / 40) + (y / 40)) % 2 == 0 {
            20
        } else {
            0
        };
        let r = (90 + x * 80 / w.max(1) + check + n) as u8;
        let g = (80 + y * 60 / h.max(1) + check + n) as u8;
        let b = (70 + (x + y) * 40 / (w + h).max(1) + n) as u8;
        Rgb([r, g, b])
    });
    let (cx, cy) = (0.55 * w as f32, 0.6 * h as f32);
    let (ax, ay) = (60.0 * sx, 50.0 * sy);
    let (sin, cos) = 0.35f32.sin_cos();
    let mask = Mask::from_fn(w, h, |x, y| {
        let (dx, dy) = (x as f32 + 0.5 - cx, y as f32 + 0.5 - cy);
        let (u, v) = ((dx * cos + dy * sin) / ax, (-dx * sin + dy * cos) / ay);
        u * u + v * v <= 1.0
    });
    let point = PixelPoint::new(cx + 18.0 * sx, cy - 12.0 * sy);
    (frame, mask, point)
}

fn hash(x: u32, y: u32) -> u32 {
    let mut v = x.wrapping_mul(0x9E37_79B1) ^ y.wrapping_mul(0x85EB_CA77);
    v ^= v >> 15;
    v = v.wrapping_mul(0xC2B2_AE3D);
    v ^ (v >> 13)
}

fn save_case(
    dir: &Path,
    frame: &RgbImage,
    mask: &Mask,
    point: PixelPoint,
    config: &PromptConfig,
    prompted: &RgbImage,
    iters: usize,
) -> Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let write = |name: &str, result: image::ImageResult<()>| {
        result.with_context(|| format!("writing {}", dir.join(name).display()))
    };
    write("image.png", frame.save(dir.join("image.png")))?;
    write("mask.png", mask.to_gray().save(dir.join("mask.png")))?;
    write("rust.png", prompted.save(dir.join("rust.png")))?;
    let case = serde_json::json!({
        "u": point.u,
        "v": point.v,
        "size": format!("{}x{}", frame.width(), frame.height()),
        "iters": iters,
        "mode": config.mode.as_str(),
        "thickness_px": config.thickness_px,
        "contour_placement": config.contour_placement,
        "colour": config.slot_colour(0),
        "sigma_px": config.sigma_px,
        "heatmap_alpha": config.heatmap_alpha,
        "heatmap_cutoff_sigmas": config.heatmap_cutoff_sigmas,
        "colour_map": config.colour_map,
    });
    let path = dir.join("point.json");
    std::fs::write(&path, serde_json::to_string_pretty(&case)? + "\n")
        .with_context(|| format!("writing {}", path.display()))
}

/// "WxH", both at least 64 so that the object fits.
pub(crate) fn parse_size(s: &str) -> Result<(u32, u32), String> {
    let parsed = s
        .split_once(['x', 'X'])
        .and_then(|(w, h)| Some((w.trim().parse().ok()?, h.trim().parse().ok()?)));
    match parsed {
        Some((w, h)) if w >= 64 && h >= 64 => Ok((w, h)),
        Some(_) => Err(format!("size `{s}` is too small: at least 64x64")),
        None => Err(format!("size `{s}` is not WxH, e.g. 640x480")),
    }
}

fn parse_mode(s: &str) -> Result<PromptMode, String> {
    s.parse()
        .map_err(|e: gaze2act_perception::PerceptionError| e.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn synthetic_case_is_the_advertised_size() {
        let (frame, mask, point) = synthetic_case(640, 480);
        assert_eq!(frame.dimensions(), (640, 480));
        let b = mask.bbox().unwrap();
        assert!(
            (100..=140).contains(&b.width()) && (90..=130).contains(&b.height()),
            "{b:?}"
        );
        assert!(mask.contains_point(point));
        assert_eq!(parse_size("320x240"), Ok((320, 240)));
        assert!(parse_size("320").is_err() && parse_size("10x10").is_err());
    }
}
