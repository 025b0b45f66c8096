//! `gaze2act render`: draw the visual prompt of one mask (and fixation) onto an image file.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use clap::Args;
use gaze2act_messages::PixelPoint;
use gaze2act_perception::{
    HeatmapStatus, Mask, PromptConfig, PromptMode, SlotPrompt, render_prompts,
};

/// Draw the gaze visual prompt (contour and/or heatmap) onto an image.
#[derive(Args)]
#[command(after_help = EXAMPLES)]
pub struct RenderArgs {
    /// Robot frame to draw on: PNG or JPEG, colour or grayscale (converted to RGB).
    /// Example: --image recordings/frame_0001.png
    #[arg(long, value_name = "IMG")]
    image: PathBuf,
    /// Target mask, the image's size: 8-bit PNG, inside where ≥ 128 (other depths and colour are
    /// converted to 8-bit gray first). Example: --mask mask.png
    #[arg(long, value_name = "MASK.png")]
    mask: PathBuf,
    /// Fixation point p_t in image pixels, "U,V" (column, row; sub-pixel allowed). The heatmap is
    /// drawn only when the point falls inside the mask. Example: --point 312.5,240
    #[arg(long, value_name = "U,V", value_parser = parse_point)]
    point: Option<PixelPoint>,
    /// Prompt mode: contour, heatmap, contour+heatmap or none; overrides the config file's `mode`.
    /// Default: the config's mode, or contour without a config. Example: --mode contour+heatmap
    #[arg(long, value_name = "MODE", value_parser = parse_mode)]
    mode: Option<PromptMode>,
    /// Where to write the prompted image; the extension picks PNG or JPEG. Example: --out out.png
    #[arg(long, value_name = "OUT.png")]
    out: PathBuf,
    /// Prompt config YAML (keys: mode, thickness_px, contour_placement, slot_colours, sigma_px,
    /// heatmap_alpha, heatmap_cutoff_sigmas, colour_map). Example: --config prompt.yml
    #[arg(long, value_name = "FILE.yml")]
    config: Option<PathBuf>,
    /// Target slot, which picks the contour colour from `slot_colours`. Example: --slot 1
    #[arg(long, value_name = "N", default_value_t = 0)]
    slot: u8,
}

const EXAMPLES: &str = "\
Examples:
  gaze2act render --image frame.png --mask mask.png --mode contour --out prompted.png
  gaze2act render --image frame.jpg --mask mask.png --point 320.5,241 --mode contour+heatmap --out prompted.png
  gaze2act render --image frame.png --mask mask.png --point 320,240 --config prompt.yml --slot 1 --out prompted.png

A heatmap is drawn only when --point falls on an inside pixel of the mask; otherwise only the contour.";

pub fn run(args: RenderArgs) -> Result<()> {
    let mut config = match &args.config {
        Some(path) => load_config(path)?,
        None => PromptConfig::default(),
    };
    if let Some(mode) = args.mode {
        config.mode = mode;
    }
    let mut image = image::open(&args.image)
        .with_context(|| format!("reading image {}", args.image.display()))?
        .to_rgb8();
    let mask_image = image::open(&args.mask)
        .with_context(|| format!("reading mask {}", args.mask.display()))?
        .to_luma8();
    let mask = Mask::from_gray(&mask_image);
    if mask_image.dimensions() != image.dimensions() {
        bail!(
            "mask {} is {}×{} but image {} is {}×{}: give the mask computed for this image, or \
             resize it to {}×{} (nearest neighbour) first",
            args.mask.display(),
            mask.width(),
            mask.height(),
            args.image.display(),
            image.width(),
            image.height(),
            image.width(),
            image.height()
        );
    }
    let prompt = SlotPrompt::new(args.slot, &mask, args.point);
    let stats = render_prompts(&mut image, &[prompt], &config).context("drawing the prompt")?;
    image
        .save(&args.out)
        .with_context(|| format!("writing {}", args.out.display()))?;

    let s = stats.slots[0];
    if s.empty_mask {
        eprintln!(
            "warning: mask {} is empty (no pixel ≥ 128): nothing drawn",
            args.mask.display()
        );
    }
    let heatmap = match s.heatmap {
        HeatmapStatus::Drawn => format!("{} px", s.heatmap_pixels),
        HeatmapStatus::NotRequested => "not in this mode".into(),
        HeatmapStatus::NoPoint => "skipped: no --point".into(),
        HeatmapStatus::PointOutsideMask | HeatmapStatus::FlaggedOutside => {
            "skipped: the point is outside the mask".into()
        }
        other => format!("skipped: {other:?}"),
    };
    println!(
        "{}: mode {}, slot {}, contour {} px, heatmap {heatmap}",
        args.out.display(),
        config.mode,
        args.slot,
        s.contour_pixels
    );
    Ok(())
}

fn load_config(path: &Path) -> Result<PromptConfig> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("reading prompt config {}", path.display()))?;
    PromptConfig::from_yaml(&text).with_context(|| format!("in {}", path.display()))
}

fn parse_mode(s: &str) -> Result<PromptMode, String> {
    s.parse()
        .map_err(|e: gaze2act_perception::PerceptionError| e.to_string())
}

/// "U,V" with two finite numbers.
fn parse_point(s: &str) -> Result<PixelPoint, String> {
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    let [u, v] = parts[..] else {
        return Err(format!(
            "`{s}` is not U,V: give two numbers separated by a comma, e.g. 312.5,240"
        ));
    };
    let number = |name: &str, text: &str| -> Result<f32, String> {
        let x: f32 = text
            .parse()
            .map_err(|_| format!("{name} `{text}` in `{s}` is not a number (e.g. 312.5,240)"))?;
        if x.is_finite() {
            Ok(x)
        } else {
            Err(format!("{name} `{text}` in `{s}` is not a finite number"))
        }
    };
    Ok(PixelPoint::new(number("U", u)?, number("V", v)?))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn points_parse_and_garbage_is_rejected() {
        let p = parse_point("312.5, 240").unwrap();
        assert_eq!((p.u, p.v), (312.5, 240.0));
        assert_eq!(parse_point("-3,4").unwrap().u, -3.0);
        for bad in ["NaN,3", "3,inf", "3", "3,4,5", "a,b", "", "3;4"] {
            let err = parse_point(bad).unwrap_err();
            assert!(err.contains(bad) || bad.is_empty(), "{bad}: {err}");
        }
    }

    #[test]
    fn modes_parse() {
        assert_eq!(
            parse_mode("contour+heatmap").unwrap(),
            PromptMode::ContourHeatmap
        );
        assert!(
            parse_mode("contours")
                .unwrap_err()
                .contains("contour, heatmap")
        );
    }
}
