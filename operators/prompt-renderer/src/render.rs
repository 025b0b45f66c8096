//! One prompted frame: which targets are drawn, the drawing, the output encoding.

use anyhow::Context;
use gaze2act_messages::image_crate::RgbImage;
use gaze2act_messages::{Image, ImageEncoding, TargetStatus, Targets};
use gaze2act_perception::{
    Mask, PromptConfig, PromptMode, RenderStats, SlotPrompt, render_prompts,
};

use crate::config::OutputEncoding;

/// A prompted frame and what went into it.
#[derive(Debug)]
pub struct Rendered {
    pub image: Image,
    /// Slots drawn, in drawing order.
    pub drawn: Vec<u8>,
    /// Slots whose mask does not fit the frame: `(slot, mask size)`.
    pub wrong_size: Vec<(u8, (u32, u32))>,
    /// `None` when nothing was drawn (the frame went through unchanged).
    pub stats: Option<RenderStats>,
}

/// Whether a target of this status is drawn: live targets are, lost and ambiguous ones (which
/// must not be acted on) are not.
pub fn is_drawn(status: TargetStatus) -> bool {
    matches!(
        status,
        TargetStatus::Grounded | TargetStatus::Tracked | TargetStatus::Held
    )
}

/// Draws the live targets of `targets` onto `frame` and encodes the result. Frames with nothing
/// to draw (no live target, or mode `none`) keep their pixels; when the output encoding is the
/// input's they are sent byte for byte.
pub fn render(
    frame: &Image,
    targets: &Targets,
    prompt: &PromptConfig,
    encoding: OutputEncoding,
    jpeg_quality: u8,
) -> anyhow::Result<Rendered> {
    let mut wrong_size = Vec::new();
    let mut masks: Vec<(u8, Mask, &gaze2act_messages::Target)> = Vec::new();
    if prompt.mode != PromptMode::None {
        for t in targets.targets.iter().filter(|t| is_drawn(t.status)) {
            let size = (t.mask.width(), t.mask.height());
            if size != (frame.width, frame.height) {
                wrong_size.push((t.slot, size));
                continue;
            }
            masks.push((t.slot, Mask::from_rle(&t.mask), t));
        }
    }
    let out_encoding = encoding.for_input(frame.encoding);
    if masks.is_empty() {
        let image = if out_encoding == frame.encoding {
            frame.clone()
        } else {
            encode(&frame.to_rgb8()?, frame, out_encoding, jpeg_quality)?
        };
        return Ok(Rendered {
            image,
            drawn: vec![],
            wrong_size,
            stats: None,
        });
    }
    let mut rgb = frame.to_rgb8()?;
    let prompts: Vec<SlotPrompt<'_>> = masks
        .iter()
        .map(|(slot, mask, t)| SlotPrompt {
            slot: *slot,
            mask,
            point: t.point,
            // A held target's point was not re-estimated: contour only.
            point_in_mask: t.point_in_mask && t.status != TargetStatus::Held,
        })
        .collect();
    let stats = render_prompts(&mut rgb, &prompts, prompt).context("drawing the prompt")?;
    Ok(Rendered {
        image: encode(&rgb, frame, out_encoding, jpeg_quality)?,
        drawn: masks.iter().map(|(slot, _, _)| *slot).collect(),
        wrong_size,
        stats: Some(stats),
    })
}

/// `rgb` as an [`Image`] with `like`'s size, frame id, stamp and seq.
fn encode(
    rgb: &RgbImage,
    like: &Image,
    encoding: ImageEncoding,
    jpeg_quality: u8,
) -> anyhow::Result<Image> {
    let (w, h) = rgb.dimensions();
    let (id, stamp, seq) = (like.frame_id.clone(), like.stamp_ns, like.seq);
    Ok(match encoding {
        ImageEncoding::Jpeg => {
            Image::jpeg_from_rgb8(w, h, rgb.as_raw(), jpeg_quality, id, stamp, seq)?
        }
        ImageEncoding::Bgr8 => Image {
            encoding: ImageEncoding::Bgr8,
            data: rgb
                .as_raw()
                .chunks_exact(3)
                .flat_map(|p| [p[2], p[1], p[0]])
                .collect(),
            ..Image::from_rgb8(w, h, vec![], id, stamp, seq)
        },
        ImageEncoding::Rgb8 | ImageEncoding::Mono8 => {
            Image::from_rgb8(w, h, rgb.as_raw().clone(), id, stamp, seq)
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use gaze2act_messages::{PixelPoint, RleMask, Target};

    const W: u32 = 32;
    const H: u32 = 24;

    fn frame(encoding: ImageEncoding) -> Image {
        let rgb: Vec<u8> = (0..W * H * 3).map(|i| (i % 200) as u8).collect();
        match encoding {
            ImageEncoding::Jpeg => {
                Image::jpeg_from_rgb8(W, H, &rgb, 95, "robot", 5, 7).expect("jpeg")
            }
            _ => Image::from_rgb8(W, H, rgb, "robot", 5, 7),
        }
    }

    fn square(slot: u8, status: TargetStatus, w: u32, h: u32) -> Target {
        let bits: Vec<u8> = (0..w * h)
            .map(|i| u8::from((8..16).contains(&(i % w)) && (6..14).contains(&(i / w))))
            .collect();
        let mask = RleMask::from_bitmap(w, h, &bits).expect("mask");
        Target {
            slot,
            status,
            bbox: mask.bbox().expect("bbox"),
            mask,
            point: Some(PixelPoint::new(12.0, 10.0)),
            point_in_mask: true,
            score: 0.9,
            margin: 0.2,
            stamp_ns: 5,
        }
    }

    fn targets(list: Vec<Target>) -> Targets {
        Targets {
            targets: list,
            stamp_ns: 5,
            frame_seq: Some(7),
            trigger_stamp_ns: None,
        }
    }

    fn changed(a: &Image, b: &Image) -> Vec<(u32, u32)> {
        let (a, b) = (a.to_rgb8().expect("a"), b.to_rgb8().expect("b"));
        a.enumerate_pixels()
            .filter(|(x, y, p)| b.get_pixel(*x, *y) != *p)
            .map(|(x, y, _)| (x, y))
            .collect()
    }

    #[test]
    fn live_targets_are_drawn_near_their_mask_only() -> anyhow::Result<()> {
        let input = frame(ImageEncoding::Rgb8);
        let cfg = PromptConfig::default();
        let out = render(
            &input,
            &targets(vec![square(0, TargetStatus::Tracked, W, H)]),
            &cfg,
            OutputEncoding::Same,
            90,
        )?;
        assert_eq!(
            (
                out.image.width,
                out.image.height,
                out.image.seq,
                out.image.stamp_ns
            ),
            (W, H, 7, 5)
        );
        assert_eq!(out.image.frame_id, "robot");
        assert_eq!(out.drawn, vec![0]);
        let diff = changed(&input, &out.image);
        assert!(!diff.is_empty());
        // Default contour: 3 px centred band, so at most 1 px outside the 8..16 × 6..14 square.
        assert!(
            diff.iter()
                .all(|&(x, y)| (7..17).contains(&x) && (5..15).contains(&y)),
            "{diff:?}"
        );
        Ok(())
    }

    #[test]
    fn lost_ambiguous_and_wrong_size_targets_are_not_drawn() -> anyhow::Result<()> {
        let input = frame(ImageEncoding::Rgb8);
        let list = vec![
            square(0, TargetStatus::Lost, W, H),
            square(1, TargetStatus::Ambiguous, W, H),
            square(2, TargetStatus::Tracked, W * 2, H),
        ];
        let out = render(
            &input,
            &targets(list),
            &PromptConfig::default(),
            OutputEncoding::Same,
            90,
        )?;
        assert!(out.drawn.is_empty());
        assert_eq!(out.wrong_size, vec![(2, (W * 2, H))]);
        assert_eq!(out.image, input, "passed through byte for byte");
        Ok(())
    }

    #[test]
    fn held_targets_get_the_contour_but_no_heatmap() -> anyhow::Result<()> {
        let input = frame(ImageEncoding::Rgb8);
        let cfg = PromptConfig {
            mode: PromptMode::ContourHeatmap,
            ..PromptConfig::default()
        };
        let tracked = render(
            &input,
            &targets(vec![square(0, TargetStatus::Tracked, W, H)]),
            &cfg,
            OutputEncoding::Same,
            90,
        )?;
        let held = render(
            &input,
            &targets(vec![square(0, TargetStatus::Held, W, H)]),
            &cfg,
            OutputEncoding::Same,
            90,
        )?;
        let heat = |r: &Rendered| r.stats.as_ref().map_or(0, |s| s.slots[0].heatmap_pixels);
        assert!(heat(&tracked) > 0);
        assert_eq!(heat(&held), 0);
        assert!(
            held.stats
                .as_ref()
                .is_some_and(|s| s.slots[0].contour_pixels > 0)
        );
        Ok(())
    }

    #[test]
    fn encodings_follow_the_input_or_the_setting() -> anyhow::Result<()> {
        let t = targets(vec![square(0, TargetStatus::Tracked, W, H)]);
        let cfg = PromptConfig::default();
        let jpeg = frame(ImageEncoding::Jpeg);
        assert_eq!(
            render(&jpeg, &t, &cfg, OutputEncoding::Same, 90)?
                .image
                .encoding,
            ImageEncoding::Jpeg
        );
        let raw = render(&jpeg, &t, &cfg, OutputEncoding::Rgb8, 90)?.image;
        assert_eq!(
            (raw.encoding, raw.data.len()),
            (ImageEncoding::Rgb8, (W * H * 3) as usize)
        );
        let bgr = render(
            &frame(ImageEncoding::Rgb8),
            &t,
            &cfg,
            OutputEncoding::Bgr8,
            90,
        )?
        .image;
        let rgb = render(
            &frame(ImageEncoding::Rgb8),
            &t,
            &cfg,
            OutputEncoding::Rgb8,
            90,
        )?
        .image;
        assert_eq!(bgr.to_rgb8()?, rgb.to_rgb8()?);
        // Nothing to draw and a different encoding: converted, pixels kept.
        let none = render(
            &frame(ImageEncoding::Rgb8),
            &targets(vec![]),
            &cfg,
            OutputEncoding::Bgr8,
            90,
        )?
        .image;
        assert_eq!(none.encoding, ImageEncoding::Bgr8);
        assert_eq!(none.to_rgb8()?, frame(ImageEncoding::Rgb8).to_rgb8()?);
        Ok(())
    }
}
