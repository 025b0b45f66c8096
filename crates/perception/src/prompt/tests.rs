//! Behaviour of [`render_prompts`] as a whole: the pixel contract, the heatmap's validity rules,
//! slots and errors. The band and the heatmap's shape are checked in their own files.

use gaze2act_messages::PixelPoint;
use image::{Rgb, RgbImage};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::*;

const W: u32 = 96;
const H: u32 = 72;

fn textured(seed: u64) -> RgbImage {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    RgbImage::from_fn(W, H, |_, _| Rgb([rng.random(), rng.random(), rng.random()]))
}

fn ellipse(cx: f32, cy: f32, ax: f32, ay: f32) -> Mask {
    Mask::from_fn(W, H, |x, y| {
        let (dx, dy) = ((x as f32 + 0.5 - cx) / ax, (y as f32 + 0.5 - cy) / ay);
        dx * dx + dy * dy <= 1.0
    })
}

/// Chebyshev-distance band from the definition in `contour.rs`, brute force.
fn band(mask: &Mask, x: u32, y: u32, (r_in, r_out): (u32, u32)) -> bool {
    let inside = mask.get(x, y);
    let r = i64::from(if inside { r_in } else { r_out });
    (-r..=r).any(|dy| {
        (-r..=r).any(|dx| {
            let (qx, qy) = (x as i64 + dx, y as i64 + dy);
            (qx >= 0 && qy >= 0 && mask.get(qx as u32, qy as u32)) != inside
        })
    }) && r > 0
}

fn config(mode: PromptMode) -> PromptConfig {
    PromptConfig {
        mode,
        sigma_px: 5.0,
        ..PromptConfig::default()
    }
}

#[test]
fn only_prompt_pixels_change_and_the_contour_is_exactly_the_band() {
    let original = textured(1);
    let mask = ellipse(40.0, 30.0, 22.0, 15.0);
    let p = PixelPoint::new(45.3, 28.9);
    let cfg = config(PromptMode::ContourHeatmap);
    let split = cfg.contour_placement.split(cfg.thickness_px);
    let colour = cfg.slot_colour(0);
    let mut img = original.clone();
    let stats = render_prompts(&mut img, &[SlotPrompt::new(0, &mask, Some(p))], &cfg).unwrap();
    let s = stats.slots[0];
    assert_eq!(s.heatmap, HeatmapStatus::Drawn);
    let radius2 = (cfg.heatmap_cutoff_sigmas * cfg.sigma_px).powi(2);
    let (mut band_n, mut disc_n) = (0, 0);
    for (x, y, px) in img.enumerate_pixels() {
        let before = original.get_pixel(x, y).0;
        let on_band = band(&mask, x, y, split);
        let (dx, dy) = (x as f32 + 0.5 - p.u, y as f32 + 0.5 - p.v);
        let in_heat = mask.get(x, y) && dx * dx + dy * dy <= radius2;
        band_n += usize::from(on_band);
        disc_n += usize::from(in_heat && !on_band);
        if on_band {
            assert_eq!(px.0, colour, "band pixel ({x}, {y})");
        } else if !in_heat {
            assert_eq!(px.0, before, "pixel ({x}, {y}) outside the prompt changed");
        }
    }
    assert_eq!(s.contour_pixels, band_n);
    assert!(s.heatmap_pixels >= disc_n && disc_n > 0);
}

#[test]
fn heatmap_peaks_at_the_point_with_the_top_colour_and_stays_in_the_mask() {
    let background = [10, 200, 30];
    let mut img = RgbImage::from_pixel(W, H, Rgb(background));
    // A small mask: the heatmap's disc (radius 15) is much larger than it.
    let mask = ellipse(50.0, 36.0, 8.0, 6.0);
    let cfg = PromptConfig {
        heatmap_alpha: 1.0,
        ..config(PromptMode::Heatmap)
    };
    let p = PixelPoint::new(50.5, 36.5);
    let stats = render_prompts(&mut img, &[SlotPrompt::new(0, &mask, Some(p))], &cfg).unwrap();
    assert_eq!(stats.slots[0].heatmap_pixels, mask.area());
    assert_eq!(stats.slots[0].contour_pixels, 0);
    assert_eq!(img.get_pixel(50, 36).0, colormap::lut(ColourMap::Jet)[255]);
    for (x, y, px) in img.enumerate_pixels() {
        if !mask.get(x, y) {
            assert_eq!(px.0, background, "({x}, {y}) outside the mask changed");
        } else {
            assert_ne!(px.0, background, "({x}, {y}) inside the mask not blended");
        }
    }
}

#[test]
fn no_heatmap_without_a_valid_point_inside_the_mask() {
    let original = textured(2);
    let mask = ellipse(40.0, 30.0, 20.0, 12.0);
    let cases = [
        (None, true, HeatmapStatus::NoPoint),
        (
            Some(PixelPoint::new(f32::NAN, 30.0)),
            true,
            HeatmapStatus::PointNotFinite,
        ),
        (
            Some(PixelPoint::new(30.0, f32::INFINITY)),
            true,
            HeatmapStatus::PointNotFinite,
        ),
        // Outside the ellipse but the caller claims it is inside: checked, not trusted.
        (
            Some(PixelPoint::new(5.0, 5.0)),
            true,
            HeatmapStatus::PointOutsideMask,
        ),
        (
            Some(PixelPoint::new(-3.0, 30.0)),
            true,
            HeatmapStatus::PointOutsideMask,
        ),
        // Inside, but the producer says the point is no longer valid.
        (
            Some(PixelPoint::new(40.0, 30.0)),
            false,
            HeatmapStatus::FlaggedOutside,
        ),
    ];
    let mut contour_only = original.clone();
    render_prompts(
        &mut contour_only,
        &[SlotPrompt::new(0, &mask, None)],
        &config(PromptMode::Contour),
    )
    .unwrap();
    for (point, point_in_mask, want) in cases {
        let prompt = SlotPrompt {
            slot: 0,
            mask: &mask,
            point,
            point_in_mask,
        };
        let mut img = original.clone();
        let stats = render_prompts(&mut img, &[prompt], &config(PromptMode::Heatmap)).unwrap();
        assert_eq!(stats.slots[0].heatmap, want, "{point:?}");
        assert_eq!(stats.slots[0].heatmap_pixels, 0);
        assert!(img == original, "heatmap drawn for {point:?}");
        let mut img = original.clone();
        render_prompts(&mut img, &[prompt], &config(PromptMode::ContourHeatmap)).unwrap();
        assert!(
            img == contour_only,
            "contour+heatmap differs from contour for {point:?}"
        );
    }
}

#[test]
fn mode_none_and_empty_masks_change_nothing() {
    let original = textured(3);
    let mask = ellipse(40.0, 30.0, 20.0, 12.0);
    let empty = Mask::new(W, H);
    let p = Some(PixelPoint::new(40.0, 30.0));
    let mut img = original.clone();
    let stats = render_prompts(
        &mut img,
        &[SlotPrompt::new(0, &mask, p)],
        &config(PromptMode::None),
    )
    .unwrap();
    assert!(img == original);
    assert_eq!(stats.pixels_written(), 0);

    let stats = render_prompts(
        &mut img,
        &[SlotPrompt::new(1, &empty, p)],
        &config(PromptMode::ContourHeatmap),
    )
    .unwrap();
    assert!(img == original);
    assert_eq!(stats.empty_slots().collect::<Vec<_>>(), vec![1]);
    assert_eq!(stats.slots[0].heatmap, HeatmapStatus::EmptyMask);
}

#[test]
fn each_slot_gets_its_colour() {
    let mut img = RgbImage::new(W, H);
    let a = ellipse(20.0, 20.0, 10.0, 8.0);
    let b = ellipse(70.0, 50.0, 12.0, 9.0);
    let c = ellipse(70.0, 15.0, 8.0, 6.0);
    let cfg = PromptConfig {
        slot_colours: vec![[255, 0, 0], [0, 0, 255]],
        ..config(PromptMode::Contour)
    };
    let stats = render_prompts(
        &mut img,
        &[
            SlotPrompt::new(0, &a, None),
            SlotPrompt::new(1, &b, None),
            SlotPrompt::new(2, &c, None),
        ],
        &cfg,
    )
    .unwrap();
    assert_eq!(stats.slots.len(), 3);
    let split = cfg.contour_placement.split(cfg.thickness_px);
    for (x, y, px) in img.enumerate_pixels() {
        let want = if band(&a, x, y, split) || band(&c, x, y, split) {
            [255, 0, 0] // slot 2 cycles back to the first colour
        } else if band(&b, x, y, split) {
            [0, 0, 255]
        } else {
            [0, 0, 0]
        };
        assert_eq!(px.0, want, "({x}, {y})");
    }
}

#[test]
fn size_mismatch_is_an_error_naming_both_sizes_and_draws_nothing() {
    let original = textured(4);
    let good = ellipse(40.0, 30.0, 20.0, 12.0);
    let bad = Mask::from_fn(64, 48, |x, _| x > 10);
    let mut img = original.clone();
    let err = render_prompts(
        &mut img,
        &[
            SlotPrompt::new(0, &good, None),
            SlotPrompt::new(1, &bad, None),
        ],
        &config(PromptMode::Contour),
    )
    .unwrap_err();
    let msg = err.to_string();
    assert!(
        msg.contains("64×48") && msg.contains("96×72") && msg.contains("slot 1"),
        "{msg}"
    );
    assert!(img == original, "something was drawn before the error");
}

#[test]
fn invalid_config_is_rejected() {
    let mut img = textured(5);
    let mask = ellipse(40.0, 30.0, 20.0, 12.0);
    let cfg = PromptConfig {
        sigma_px: f32::NAN,
        ..config(PromptMode::Heatmap)
    };
    assert!(render_prompts(&mut img, &[SlotPrompt::new(0, &mask, None)], &cfg).is_err());
}

#[test]
fn tight_box_agrees_with_mask_bbox() {
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    for _ in 0..50 {
        let (w, h) = (rng.random_range(1..50), rng.random_range(1..50));
        let density = rng.random_range(0.0..0.05);
        let mask = Mask::from_fn(w, h, |_, _| rng.random_bool(density));
        assert_eq!(tight_box(&mask), mask.bbox());
    }
}
