//! The `sim_sam` backend running MobileSAM's released weights (`model: mobile-sam`, the model
//! folder scripts/setup.sh converts into `$GAZE2ACT_DEPS/weights`) with the segmenter settings
//! of configs/perception-mobile-sam.yml, on the simulated robot frame of `fixtures/tracker_*.png`:
//! a click, the automatic candidates and whole objects, and the tracker's mask prompt each find
//! the frame's objects.

use std::path::PathBuf;

use gaze2act_perception::Mask;
use gaze2act_perception::PerceptionConfig;
use gaze2act_perception::segment::{Segmenter, SegmenterConfig};
use image::RgbImage;

fn manifest(path: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(path)
}

fn frame() -> RgbImage {
    image::open(manifest("tests/fixtures/tracker_robot.png"))
        .expect("fixture frame")
        .to_rgb8()
}

fn truth(name: &str) -> Mask {
    let gray = image::open(manifest(&format!("tests/fixtures/tracker_{name}.png")))
        .expect("fixture mask")
        .to_luma8();
    Mask::from_gray(&gray)
}

fn best_iou(masks: &[Mask], truth: &Mask) -> f32 {
    masks.iter().map(|m| m.iou(truth)).fold(0.0, f32::max)
}

/// The shipped config's grounding segmenter (its tracker keeps SimSam, for speed).
fn segmenter() -> Box<dyn Segmenter> {
    let config =
        PerceptionConfig::from_yaml_file(manifest("../../configs/perception-mobile-sam.yml"))
            .expect("configs/perception-mobile-sam.yml parses");
    assert!(matches!(
        &config.grounding.segmenter,
        SegmenterConfig::SimSam(c) if c.model.ends_with("mobile-sam")
    ));
    config.grounding.segmenter.build().expect(
        "the converted MobileSAM loads (scripts/setup.sh writes $GAZE2ACT_DEPS/weights/mobile-sam)",
    )
}

// A floor under what MobileSAM measured on this 320×240 frame (the test prints it; worst: click
// 0.998, candidate and whole object 0.974, mask prompt 0.997), where SimSam's are 0.77, 0.66 and
// 0.93 (crates/perception/tests/sim_sam.rs).
const FLOOR: f32 = 0.9;

#[test]
fn mobile_sam_finds_the_frame_s_objects_by_click_automatically_and_by_mask() {
    let s = segmenter();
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
    for name in ["cup_a", "cup_b", "bowl_white"] {
        let gt = truth(name);
        let click = gt.interior_point().expect("object visible");
        let clicked = best_iou(&s.at_point(&image, click).expect("point prompt"), &gt);
        let candidate = best_iou(&found.candidates, &gt);
        let object = best_iou(&found.objects, &gt);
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
