//! The `sim_sam` segmenter backend with the checkout's trained model (models/sim-sam, made by
//! `gaze2act train segmenter`; never retrained here) on a real simulated robot frame
//! (`fixtures/tracker_*.png`): it loads, its masks score against the frame's ground truth, bad
//! input is refused with an error naming what was wrong, and a missing model says where it was
//! looked for and how to make one. On a frame of the object-level suite
//! (`fixtures/wide_bowl_*`) the optional coarse pass finds a bowl the first pass cannot. The
//! fourth stage's model (models/sim-sam-reach) loads from its shipped config and clears the same
//! floors.
//!
//! The same backend with MobileSAM's released weights (`model: mobile-sam`, the model folder
//! scripts/setup.sh converts into `$GAZE2ACT_DEPS/weights`) and the segmenter settings of
//! configs/perception-mobile-sam.yml: a click, the automatic candidates and whole objects, and
//! the tracker's mask prompt each find the frame's objects.

use std::path::PathBuf;

use gaze2act_messages::PixelPoint;
use gaze2act_perception::segment::{
    AutomaticMasks, Segmenter, SegmenterConfig, SimSamSegmenter, SimSamSegmenterConfig,
};
use gaze2act_perception::{Mask, PerceptionConfig, PerceptionError};
use image::RgbImage;

fn fixture(name: &str) -> PathBuf {
    std::env::var_os("CARGO_MANIFEST_DIR")
        .map_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")), PathBuf::from)
        .join("tests/fixtures")
        .join(name)
}

fn frame() -> RgbImage {
    image::open(fixture("tracker_robot.png"))
        .expect("fixture frame")
        .to_rgb8()
}

fn truth(name: &str) -> Mask {
    let gray = image::open(fixture(&format!("tracker_{name}.png")))
        .expect("fixture mask")
        .to_luma8();
    Mask::from_gray(&gray)
}

/// The committed model, found from the checkout (the test's working directory is the crate).
fn segmenter() -> SimSamSegmenter {
    SimSamSegmenter::new(&SimSamSegmenterConfig::default())
        .expect("models/sim-sam loads (it is committed; see models/README.md)")
}

// Floors under what the committed model measured on this frame (the test prints it; worst
// object: click 0.77, whole-object candidate at the defaults 0.66, mask prompt 0.93, fed back
// 0.93): a retrained model or a changed automatic mode below them is worse than the one
// shipped. The frame is 320×240, so the click window is upsampled 3.5× and the automatic
// mode's zoom is 1.8×.
const CLICK_FLOOR: f32 = 0.6;
const CANDIDATE_FLOOR: f32 = 0.6;
const TRACK_FLOOR: f32 = 0.9;
const FED_BACK_FLOOR: f32 = 0.85;

fn best_iou(masks: &[Mask], truth: &Mask) -> f32 {
    masks.iter().map(|m| m.iou(truth)).fold(0.0, f32::max)
}

/// An object's IoU with its truth `gt`: of the masks a click inside it answers (the best),
/// of the best automatic candidate and of the best whole object in `found`.
fn click_candidate_object(
    s: &dyn Segmenter,
    image: &RgbImage,
    found: &AutomaticMasks,
    gt: &Mask,
) -> (f32, f32, f32) {
    let click = gt.interior_point().expect("object visible");
    let clicked = best_iou(&s.at_point(image, click).expect("point prompt"), gt);
    (
        clicked,
        best_iou(&found.candidates, gt),
        best_iou(&found.objects, gt),
    )
}

const OBJECTS: [&str; 3] = ["cup_a", "cup_b", "bowl_white"];

#[test]
fn a_click_gives_a_mask_of_the_object_clicked() {
    let s = segmenter();
    let image = frame();
    for name in OBJECTS {
        let gt = truth(name);
        let click = gt.interior_point().expect("object visible");
        let masks = s.at_point(&image, click).expect("point prompt");
        assert!(!masks.is_empty(), "{name}: no mask at {click:?}");
        for m in &masks {
            assert_eq!((m.width(), m.height()), image.dimensions());
            assert!(!m.is_empty(), "{name}: an empty mask");
        }
        let iou = best_iou(&masks, &gt);
        eprintln!("{name}: {} masks, best IoU {iou:.3}", masks.len());
        // The mask is about what was clicked: it overlaps the object more than any other.
        for other in OBJECTS.iter().filter(|o| **o != name) {
            let wrong = best_iou(&masks, &truth(other));
            assert!(
                iou > wrong,
                "{name}: IoU {iou:.3} but {wrong:.3} with {other}"
            );
        }
        assert!(
            iou >= CLICK_FLOOR,
            "{name}: best point-prompted IoU {iou:.3}"
        );
    }
}

#[test]
fn automatic_masks_are_well_formed_and_the_tracker_prompt_stays_on_the_object() {
    let image = frame();
    let found = segmenter().automatic(&image).expect("automatic masks");
    let floor = SimSamSegmenterConfig::default().min_area_px;
    for m in found.candidates.iter().chain(&found.objects) {
        assert_eq!((m.width(), m.height()), image.dimensions());
        assert!(m.area() >= floor);
    }
    for o in &found.objects {
        assert!(found.candidates.contains(o), "whole objects are candidates");
    }
    // The same without the stability filter, printed to show what the filter drops.
    let all = SimSamSegmenter::new(&SimSamSegmenterConfig {
        pred_iou_threshold: 0.0,
        stability_threshold: 0.0,
        ..SimSamSegmenterConfig::default()
    })
    .expect("model");
    let unfiltered = all.candidates(&image).expect("candidates");
    eprintln!(
        "{} candidates with the defaults, {} unfiltered",
        found.candidates.len(),
        unfiltered.len()
    );
    // SAM's refinement pass: every survivor prompted again with itself.
    let refining = SimSamSegmenter::new(&SimSamSegmenterConfig {
        refine_candidates: true,
        ..SimSamSegmenterConfig::default()
    })
    .expect("model");
    let refined = refining.candidates(&image).expect("candidates");
    // SAM's own grid (16 × 16, every click decoded) and the default grid with cut answers
    // decoded again in moved windows.
    let every_click = SimSamSegmenter::new(&SimSamSegmenterConfig {
        points_per_side: 16,
        square_spacing: false,
        skip_covered_clicks: false,
        ..SimSamSegmenterConfig::default()
    })
    .expect("model");
    let full_grid = every_click.candidates(&image).expect("candidates");
    let recentring = SimSamSegmenter::new(&SimSamSegmenterConfig {
        recentre_cut_answers: true,
        ..SimSamSegmenterConfig::default()
    })
    .expect("model");
    let recentred = recentring.candidates(&image).expect("candidates");
    let s = segmenter();
    for name in OBJECTS {
        let gt = truth(name);
        let iou = best_iou(&found.candidates, &gt);
        let again_refined = best_iou(&refined, &gt);
        let every = best_iou(&full_grid, &gt);
        let moved = best_iou(&recentred, &gt);
        eprintln!(
            "{name}: candidate IoU {iou:.3}, refined {again_refined:.3}, every click of \
             16 × 16 {every:.3}, cut answers recentred {moved:.3}"
        );
        for (variant, iou) in [
            ("refined", again_refined),
            ("every click of 16 × 16", every),
            ("cut answers recentred", moved),
        ] {
            assert!(
                iou >= CANDIDATE_FLOOR,
                "{name}: best candidate IoU {iou:.3} ({variant})"
            );
        }
        let object = best_iou(&found.objects, &gt);
        // The mask prompt: given the true mask, the answer stays on the object.
        let again = s
            .at_mask(&image, &gt)
            .expect("mask prompt")
            .expect("a mask");
        eprintln!(
            "{name}: best candidate IoU {iou:.3} (whole object {object:.3}, unfiltered {:.3}), \
             at_mask IoU {:.3}",
            best_iou(&unfiltered, &gt),
            again.iou(&gt)
        );
        assert!(
            iou >= CANDIDATE_FLOOR && object >= CANDIDATE_FLOOR,
            "{name}: best candidate IoU {iou:.3}, whole object {object:.3}"
        );
        assert!(
            again.iou(&gt) >= TRACK_FLOOR,
            "{name}: at_mask IoU {:.3}",
            again.iou(&gt)
        );
        // Tracking feeds each answer back as the next prompt: it must not shrink or grow
        // frame after frame on a still image.
        let mut carried = again;
        for _ in 0..10 {
            carried = s
                .at_mask(&image, &carried)
                .expect("mask prompt")
                .expect("a mask");
        }
        let (fed_back, area) = (carried.iou(&gt), carried.area() as f32 / gt.area() as f32);
        eprintln!("{name}: at_mask fed back 10 times: IoU {fed_back:.3}, area ×{area:.2}");
        assert!(
            fed_back >= FED_BACK_FLOOR,
            "{name}: at_mask fed back 10 times: IoU {fed_back:.3}, area ×{area:.2}"
        );
    }
}

#[test]
fn bad_input_is_refused_with_what_was_wrong() {
    let s = segmenter();
    let image = frame();
    for p in [
        PixelPoint::new(f32::NAN, 10.0),
        PixelPoint::new(-1.0, 10.0),
        PixelPoint::new(10.0, 240.0),
    ] {
        match s.at_point(&image, p) {
            Err(PerceptionError::Invalid { what, .. }) => assert_eq!(what, "point prompt"),
            other => panic!("{p:?}: {other:?}"),
        }
    }
    let empty = RgbImage::new(0, 0);
    assert!(matches!(
        s.candidates(&empty),
        Err(PerceptionError::EmptyImage { .. })
    ));
    let small = Mask::from_fn(10, 10, |_, _| true);
    assert!(matches!(
        s.at_mask(&image, &small),
        Err(PerceptionError::MaskSize { .. })
    ));
    // An empty prior has nothing to follow.
    let none = Mask::from_fn(image.width(), image.height(), |_, _| false);
    assert!(s.at_mask(&image, &none).expect("empty prior").is_none());
    // Tiny images (smaller than a model patch) still answer.
    let tiny = RgbImage::from_pixel(3, 2, image::Rgb([120, 40, 40]));
    s.at_point(&tiny, PixelPoint::new(1.5, 1.0))
        .expect("tiny image");
}

#[test]
fn a_missing_model_says_where_it_looked_and_how_to_train_one() {
    let config = SimSamSegmenterConfig {
        model: PathBuf::from("no/such/sim-sam"),
        ..SimSamSegmenterConfig::default()
    };
    let err = SimSamSegmenter::new(&config).err().expect("no model there");
    let text = err.to_string();
    assert!(text.contains("no/such/sim-sam"), "{text}");
    assert!(text.contains("gaze2act train segmenter"), "{text}");
    // Each bad setting is refused with its key named. The tracker's input can only be smaller
    // than the trained 384 px and the coarse pass coarser than the first, in whole patches.
    let with = |set: fn(&mut SimSamSegmenterConfig)| {
        let mut config = SimSamSegmenterConfig::default();
        set(&mut config);
        config
    };
    let bad = [
        ("point_window", with(|c| c.point_window = 0.0)),
        ("track_input_size", with(|c| c.track_input_size = 0)),
        ("track_input_size", with(|c| c.track_input_size = 250)),
        ("track_input_size", with(|c| c.track_input_size = 400)),
        ("coarse_input_size", with(|c| c.coarse_input_size = 576)),
        ("coarse_input_size", with(|c| c.coarse_input_size = 640)),
        ("coarse_input_size", with(|c| c.coarse_input_size = 250)),
        ("coarse_min_extent", with(|c| c.coarse_min_extent = -1.0)),
        (
            "track_prior_logit",
            with(|c| c.track_prior_logit = f32::NAN),
        ),
    ];
    for (key, config) in bad {
        let err = SimSamSegmenter::new(&config)
            .err()
            .unwrap_or_else(|| panic!("{key}: a bad value was taken"));
        assert!(err.to_string().contains(key), "{key}: {err}");
    }
}

/// A shipped config's grounding segmenter, which must be the SimSam model folder `model`
/// (`missing` says where that folder comes from).
fn grounding_segmenter(config: &str, model: &str, missing: &str) -> Box<dyn Segmenter> {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../configs")
        .join(config);
    let config = PerceptionConfig::from_yaml_file(&path)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert!(matches!(
        &config.grounding.segmenter,
        SegmenterConfig::SimSam(c) if c.model.ends_with(model)
    ));
    config
        .grounding
        .segmenter
        .build()
        .unwrap_or_else(|e| panic!("{model} loads ({missing}): {e}"))
}

/// configs/perception-mobile-sam.yml's grounding segmenter (its tracker keeps SimSam, for speed).
fn mobile_sam() -> Box<dyn Segmenter> {
    grounding_segmenter(
        "perception-mobile-sam.yml",
        "mobile-sam",
        "scripts/setup.sh writes $GAZE2ACT_DEPS/weights/mobile-sam",
    )
}

/// SimSam's fourth stage (models/sim-sam-reach, configs/perception-sim-sam-reach.yml): the
/// shipped config finds it, and its click and automatic masks clear the third stage's floors.
#[test]
fn the_fourth_stage_model_loads_and_scores_at_the_shipped_model_s_floors() {
    let s = grounding_segmenter(
        "perception-sim-sam-reach.yml",
        "models/sim-sam-reach",
        "it is committed; see models/README.md",
    );
    let image = frame();
    let found = s.automatic(&image).expect("automatic masks");
    for name in OBJECTS {
        let gt = truth(name);
        let (clicked, candidate, object) = click_candidate_object(&*s, &image, &found, &gt);
        eprintln!("{name}: click {clicked:.3}, candidate {candidate:.3}, whole object {object:.3}");
        assert!(clicked >= CLICK_FLOOR, "{name}: click IoU {clicked:.3}");
        assert!(
            candidate >= CANDIDATE_FLOOR && object >= CANDIDATE_FLOOR,
            "{name}: best candidate IoU {candidate:.3}, whole object {object:.3}"
        );
    }
}

// A floor under what MobileSAM measured on this 320×240 frame (the test prints it; worst: click
// 0.998, candidate and whole object 0.974, mask prompt 0.997), where SimSam's are 0.77, 0.66 and
// 0.93 (crates/perception/tests/sim_sam.rs).
const FLOOR: f32 = 0.9;

#[test]
fn mobile_sam_finds_the_frame_s_objects_by_click_automatically_and_by_mask() {
    let s = mobile_sam();
    let image = frame();
    let found = s.automatic(&image).expect("automatic masks");
    for m in found.candidates.iter().chain(&found.objects) {
        assert_eq!((m.width(), m.height()), image.dimensions());
    }
    eprintln!(
        "{} candidates, {} whole objects",
        found.candidates.len(),
        found.objects.len()
    );
    for name in OBJECTS {
        let gt = truth(name);
        let (clicked, candidate, object) = click_candidate_object(&*s, &image, &found, &gt);
        let tracked = s
            .at_mask(&image, &gt)
            .expect("mask prompt")
            .map_or(0.0, |m| m.iou(&gt));
        eprintln!(
            "{name}: click {clicked:.3}, candidate {candidate:.3}, whole object {object:.3}, \
             at_mask {tracked:.3}"
        );
        for (what, iou) in [
            ("click", clicked),
            ("candidate", candidate),
            ("whole object", object),
            ("at_mask", tracked),
        ] {
            assert!(iou >= FLOOR, "{name}: {what} IoU {iou:.3} below {FLOOR}");
        }
    }
}

/// A robot frame of the object-level suite (its third draw, `placement_bowl-001`) whose dark
/// bowl, beside a box, is wider than the automatic mode's decoder windows at 576 px: every
/// window cuts it, so the fine pass has no candidate of it. A coarse pass at 480 px
/// (`coarse_input_size`) finds it, and adds to the fine pass's candidates and whole objects
/// without dropping any, only masks too wide for the fine pass (`coarse_min_extent`).
#[test]
fn a_coarse_pass_finds_a_bowl_wider_than_the_decoder_windows_and_keeps_the_fine_masks() {
    let image = image::open(fixture("wide_bowl_robot.png"))
        .expect("fixture frame")
        .to_rgb8();
    let gt = Mask::from_gray(
        &image::open(fixture("wide_bowl_truth.png"))
            .expect("fixture mask")
            .to_luma8(),
    );
    let coarse = SimSamSegmenter::new(&SimSamSegmenterConfig {
        coarse_input_size: 480,
        ..SimSamSegmenterConfig::default()
    })
    .expect("model");
    let both = coarse.automatic(&image).expect("automatic masks");
    let fine = segmenter().automatic(&image).expect("automatic masks");
    let (with, without) = (
        best_iou(&both.candidates, &gt),
        best_iou(&fine.candidates, &gt),
    );
    let object = best_iou(&both.objects, &gt);
    eprintln!(
        "bowl: best candidate IoU {with:.3} with the coarse pass ({} candidates, whole \
         object {object:.3}), {without:.3} without ({})",
        both.candidates.len(),
        fine.candidates.len()
    );
    assert!(
        with >= 0.5 && object >= 0.5,
        "bowl: best candidate IoU {with:.3}, whole object {object:.3}"
    );
    for m in &fine.candidates {
        assert!(both.candidates.contains(m), "a fine candidate was dropped");
    }
    for m in &fine.objects {
        assert!(both.objects.contains(m), "a fine whole object was dropped");
    }
    assert!(both.candidates.len() > fine.candidates.len());
    // What the coarse pass adds is wide: half a first-pass decoder window (16 tokens of 8
    // input pixels at 576 px for 640) or more along its longer side.
    let min_extent = 0.5 * 16.0 * 8.0 * 640.0 / 576.0;
    for m in &both.candidates[fine.candidates.len()..] {
        let b = m.bbox().expect("candidates are non-empty");
        let extent = b.width().max(b.height()) as f32;
        assert!(
            extent >= min_extent,
            "a coarse candidate {extent} px across"
        );
    }
}
