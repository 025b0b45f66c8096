//! Correspondence grounding on a real photograph and its warp by a known homography, the robot
//! view turned 0°, 90° and 180° against the ego view (an operator beside or across the table):
//! the sparse matches (XFeat + LighterGlue, the wheel's weights) must find the rotation and
//! carry the gaze to within a few pixels of where the homography puts it.

use std::path::PathBuf;

use gaze2act_messages::PixelPoint;
use gaze2act_perception::matching::{LearnedMatcherConfig, MatcherConfig};
use gaze2act_perception::{Grounder, GroundingConfig};
use image::{Rgb, RgbImage};
use imageproc::geometric_transformations::{Interpolation, Projection};

const MAX_ERROR_PX: f32 = 5.0;

fn photo() -> RgbImage {
    let deps = std::env::var_os("GAZE2ACT_DEPS").map_or_else(
        || PathBuf::from(std::env::var("HOME").unwrap_or_default()).join(".cache/gaze2act/deps"),
        PathBuf::from,
    );
    let path = deps.join("fixtures/middlebury/motorcycle_left.png");
    let img = image::open(&path)
        .unwrap_or_else(|e| panic!("{}: {e} (run scripts/setup.sh)", path.display()))
        .to_rgb8();
    // The ego view: the photo at a long side of 1024 (the Aria RGB frame is 1408²).
    let (w, h) = img.dimensions();
    let s = 1024.0 / w.max(h) as f32;
    image::imageops::resize(
        &img,
        (w as f32 * s) as u32,
        (h as f32 * s) as u32,
        image::imageops::FilterType::Triangle,
    )
}

/// Ego → robot: scale 0.6, turned `degrees` clockwise on screen about the centres, with mild
/// perspective, into a 640×480 robot frame.
fn view_map(ego: (u32, u32), degrees: f32) -> Projection {
    let (ew, eh) = (ego.0 as f32, ego.1 as f32);
    let to_origin = Projection::translate(-ew / 2.0, -eh / 2.0);
    let perspective = Projection::from_matrix([1.0, 0.02, 0.0, 0.01, 1.0, 0.0, 3e-5, -2e-5, 1.0])
        .expect("invertible");
    let turn = Projection::rotate(degrees.to_radians());
    let scale = Projection::scale(0.6, 0.6);
    let to_robot = Projection::translate(320.0 + 12.0, 240.0 - 8.0);
    // (a * b)(x) = a(b(x)): the last factor applies first.
    to_robot * turn * scale * perspective * to_origin
}

fn apply(p: &Projection, q: PixelPoint) -> PixelPoint {
    // Pixel centres at half-integers: imageproc maps pixel indices, so shift by ½ around it.
    let (x, y) = (*p) * (q.u - 0.5, q.v - 0.5);
    PixelPoint::new(x + 0.5, y + 0.5)
}

fn grounder() -> Grounder {
    Grounder::new(GroundingConfig {
        matcher: MatcherConfig::Xfeat(LearnedMatcherConfig::default()),
        ..GroundingConfig::default()
    })
    .expect("xfeat weights (run scripts/setup.sh)")
}

#[test]
fn matches_carry_the_gaze_at_0_90_and_180_degrees() {
    let ego = photo();
    let grounder = grounder();
    let gazes = [(0.35, 0.4), (0.5, 0.5), (0.62, 0.58), (0.45, 0.65)];
    let mut worst = 0.0f32;
    for degrees in [0.0f32, 90.0, 180.0] {
        let map = view_map(ego.dimensions(), degrees);
        let robot = warp_into(&ego, &map, 640, 480);
        let prepared = grounder
            .prepare_matches(&robot)
            .expect("robot features")
            .expect("a matcher");
        for (fu, fv) in gazes {
            let gaze = PixelPoint::new(fu * ego.width() as f32, fv * ego.height() as f32);
            let truth = apply(&map, gaze);
            let g = grounder
                .ground_with_matches(&ego, gaze, &robot, Some(&prepared), None)
                .unwrap_or_else(|e| panic!("{degrees}°, gaze {gaze:?}: {e}"));
            let c = g.correspondence.as_ref().expect("correspondence summary");
            println!(
                "{degrees}°: gaze {gaze:?} → truth {truth:?}, p_t {:?}; {} matches, {} inliers, ego turned {}°",
                g.point, c.matches, c.inliers, c.rotation_deg
            );
            assert!(
                c.reliable,
                "{degrees}°: the view map is not trusted ({c:?})"
            );
            // The ego image turned clockwise by the found rotation is upright to the robot view.
            assert_eq!(
                c.rotation_deg as f32, degrees,
                "{degrees}°: the rotation search chose another"
            );
            let carried = c.transferred.expect("a transferred point");
            let error = (carried.u - truth.u).hypot(carried.v - truth.v);
            worst = worst.max(error);
            assert!(
                error <= MAX_ERROR_PX,
                "{degrees}°: transferred {carried:?}, truth {truth:?}: {error:.1} px"
            );
        }
    }
    println!("worst transfer error {worst:.2} px");
}

/// `ego` warped by `map` into a `w`×`h` frame (black outside).
fn warp_into(ego: &RgbImage, map: &Projection, w: u32, h: u32) -> RgbImage {
    let mut out = RgbImage::new(w, h);
    imageproc::geometric_transformations::warp_into(
        ego,
        map,
        Interpolation::Bilinear,
        Rgb([0, 0, 0]),
        &mut out,
    );
    out
}

#[test]
fn prepared_features_of_another_frame_size_are_refused() {
    let ego = photo();
    let grounder = grounder();
    let robot = warp_into(&ego, &view_map(ego.dimensions(), 0.0), 640, 480);
    let other = warp_into(&ego, &view_map(ego.dimensions(), 0.0), 320, 240);
    let prepared = grounder
        .prepare_matches(&other)
        .expect("features")
        .expect("a matcher");
    let gaze = PixelPoint::new(500.0, 300.0);
    let e = grounder
        .ground_with_matches(&ego, gaze, &robot, Some(&prepared), None)
        .expect_err("size mismatch");
    assert!(e.to_string().contains("320×240"), "{e}");
}
