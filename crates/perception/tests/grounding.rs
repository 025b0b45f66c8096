//! Grounding on synthetic tabletop views: a robot view that sees the table from the opposite
//! side (rotated 180° and scaled), objects that differ by colour, and identical twins that only
//! the layout can tell apart.

use gaze2act_messages::{CameraGeometry, PixelPoint};
use gaze2act_perception::grounding::TieBreak;
use gaze2act_perception::{Cameras, Grounder, GroundingConfig, Mask};
use image::{Rgb, RgbImage};

/// An object: centre (table units 0..1), radius, colour.
type Object = ((f32, f32), f32, [u8; 3]);

/// Renders discs on a brown table with a little texture; `flip` rotates the table by 180°
/// (the robot faces the wearer), `scale` sets pixels per table unit.
fn render(objects: &[Object], w: u32, h: u32, scale: f32, flip: bool) -> (RgbImage, Vec<Mask>) {
    let map = |(x, y): (f32, f32)| {
        let (x, y) = if flip { (1.0 - x, 1.0 - y) } else { (x, y) };
        (
            w as f32 / 2.0 + (x - 0.5) * scale,
            h as f32 / 2.0 + (y - 0.5) * scale,
        )
    };
    let mut masks = Vec::new();
    let mut img = RgbImage::from_fn(w, h, |x, y| {
        let n = ((x * 7 + y * 13) % 5) as u8;
        Rgb([150 + n, 100 + n, 60 + n])
    });
    for &(c, r, colour) in objects {
        let (cx, cy) = map(c);
        let rp = r * scale;
        let m = Mask::from_fn(w, h, |x, y| {
            let (dx, dy) = (x as f32 + 0.5 - cx, y as f32 + 0.5 - cy);
            dx * dx + dy * dy <= rp * rp
        });
        for y in 0..h {
            for x in 0..w {
                if m.get(x, y) {
                    // A darker lower half gives each object some structure.
                    let shade = if (y as f32) > cy { 0.8 } else { 1.0 };
                    img.put_pixel(x, y, Rgb(colour.map(|v| (f32::from(v) * shade) as u8)));
                }
            }
        }
        masks.push(m);
    }
    (img, masks)
}

fn ego_gaze(objects: &[Object], i: usize, w: u32, h: u32, scale: f32) -> PixelPoint {
    let (x, y) = objects[i].0;
    PixelPoint::new(
        w as f32 / 2.0 + (x - 0.5) * scale,
        h as f32 / 2.0 + (y - 0.5) * scale - 1.0,
    )
}

const SCENE: [Object; 6] = [
    ((0.20, 0.30), 0.05, [200, 40, 40]),   // red
    ((0.50, 0.25), 0.05, [40, 160, 60]),   // green
    ((0.80, 0.35), 0.06, [40, 70, 200]),   // blue
    ((0.30, 0.70), 0.05, [230, 200, 40]),  // yellow
    ((0.55, 0.60), 0.05, [240, 240, 240]), // white twin A
    ((0.75, 0.72), 0.05, [240, 240, 240]), // white twin B
];

#[test]
fn finds_distinct_objects_across_a_facing_view() {
    let (ego, _) = render(&SCENE, 320, 320, 220.0, false);
    let (robot, masks) = render(&SCENE, 640, 480, 420.0, true);
    let grounder = Grounder::new(GroundingConfig::default()).unwrap();
    for (i, truth) in masks.iter().enumerate().take(4) {
        let g = grounder
            .ground(&ego, ego_gaze(&SCENE, i, 320, 320, 220.0), &robot)
            .unwrap();
        let iou = g.mask.iou(truth);
        assert!(
            iou >= 0.5,
            "object {i}: IoU {iou:.2}, score {:.3}, margin {:.3}",
            g.score,
            g.margin
        );
        assert!(!g.ambiguous, "object {i}: {:?}", g.reason);
        assert!(g.point_in_mask && truth.contains_point(g.point));
    }
}

#[test]
fn identical_twins_are_told_apart_by_the_layout() {
    let (ego, _) = render(&SCENE, 320, 320, 220.0, false);
    let (robot, masks) = render(&SCENE, 640, 480, 420.0, true);
    // Consult the layout whenever the two whites are within 0.3 of each other in appearance.
    let mut config = GroundingConfig {
        twin_margin: 0.3,
        ambiguous_margin: 0.3,
        ..GroundingConfig::default()
    };
    let grounder = Grounder::new(config.clone()).unwrap();
    for i in [4, 5] {
        let g = grounder
            .ground(&ego, ego_gaze(&SCENE, i, 320, 320, 220.0), &robot)
            .unwrap();
        let iou = g.mask.iou(&masks[i]);
        assert!(
            iou >= 0.5,
            "twin {i}: IoU {iou:.2}, {}",
            g.tie_break.describe()
        );
        assert!(
            matches!(
                g.tie_break,
                TieBreak::Layout { .. } | TieBreak::Scene { .. }
            ),
            "twin {i}: {}",
            g.tie_break.describe()
        );
    }
    // Without the layout the twins are ambiguous, never a silent guess.
    config.layout.enabled = false;
    let grounder = Grounder::new(config).unwrap();
    let g = grounder
        .ground(&ego, ego_gaze(&SCENE, 4, 320, 320, 220.0), &robot)
        .unwrap();
    assert!(
        g.ambiguous,
        "margin {:.3}: {}",
        g.margin,
        g.tie_break.describe()
    );
}

#[test]
fn bad_input_is_refused_with_a_reason() {
    let (ego, _) = render(&SCENE, 320, 320, 220.0, false);
    let (robot, _) = render(&SCENE, 640, 480, 420.0, true);
    let grounder = Grounder::new(GroundingConfig::default()).unwrap();
    for gaze in [
        PixelPoint::new(f32::NAN, 3.0),
        PixelPoint::new(-2.0, 5.0),
        PixelPoint::new(320.0, 10.0),
    ] {
        let err = grounder.ground(&ego, gaze, &robot).unwrap_err();
        assert!(err.to_string().contains("gaze"), "{err}");
    }
    let err = grounder
        .ground(&RgbImage::new(0, 0), PixelPoint::new(1.0, 1.0), &robot)
        .unwrap_err();
    assert!(err.to_string().contains("empty"), "{err}");
    let blank = RgbImage::from_pixel(64, 48, Rgb([90, 90, 90]));
    assert!(
        grounder
            .ground(&ego, PixelPoint::new(100.0, 100.0), &blank)
            .is_err()
    );
}

#[test]
fn unusable_camera_geometry_and_settings_are_named() {
    let (ego, _) = render(&SCENE, 320, 320, 220.0, false);
    let (robot, _) = render(&SCENE, 640, 480, 420.0, true);
    let grounder = Grounder::new(GroundingConfig::default()).unwrap();
    let camera = CameraGeometry {
        focal_px: [300.0, 300.0],
        principal_px: [160.0, 160.0],
        gravity: [0.0, 0.6, 0.8],
    };
    let cameras = Cameras {
        ego: CameraGeometry {
            focal_px: [f32::NAN, 300.0],
            ..camera
        },
        robot: camera,
    };
    let gaze = ego_gaze(&SCENE, 0, 320, 320, 220.0);
    let err = grounder
        .ground_with_matches(&ego, gaze, &robot, None, Some(&cameras))
        .unwrap_err();
    assert!(err.to_string().contains("ego camera"), "{err}");
    let mut config = GroundingConfig::default();
    config.scene.ground_scale = [2.0, 1.0];
    let err = Grounder::new(config).err().expect("refused").to_string();
    assert!(err.contains("ground_scale"), "{err}");
    let err = Grounder::new(GroundingConfig {
        refine_min_cover: f32::NAN,
        ..GroundingConfig::default()
    })
    .err()
    .expect("refused")
    .to_string();
    assert!(err.contains("refine_min_cover"), "{err}");
}

#[test]
fn the_robot_image_can_have_its_own_segmenter() {
    use gaze2act_perception::segment::{GraphSegmenterConfig, SegmenterConfig};
    let (ego, _) = render(&SCENE, 320, 320, 220.0, false);
    let (robot, masks) = render(&SCENE, 640, 480, 420.0, true);
    // A segmenter that sees no object in the robot view (every candidate under its minimum
    // area), and the default one.
    let blind = SegmenterConfig::Graph(GraphSegmenterConfig {
        min_area_frac: 0.8,
        max_area_frac: 0.9,
        ..GraphSegmenterConfig::default()
    });
    let areas = |config: GroundingConfig| -> Vec<usize> {
        let grounder = Grounder::new(config).unwrap();
        let view = grounder.prepare_robot(&robot).unwrap();
        view.candidates.iter().map(|c| c.area).collect()
    };
    let default = areas(GroundingConfig::default());
    assert!(!default.is_empty());
    // The robot image's candidates are the robot segmenter's, whatever the ego one is…
    let own = areas(GroundingConfig {
        segmenter: blind.clone(),
        robot_segmenter: Some(SegmenterConfig::default()),
        ..GroundingConfig::default()
    });
    assert_eq!(own, default);
    assert!(
        areas(GroundingConfig {
            robot_segmenter: Some(blind.clone()),
            ..GroundingConfig::default()
        })
        .is_empty()
    );
    // … and grounding follows: the gazed object is found with the default segmenter on the
    // robot side, and not with the blind one there.
    let gaze = ego_gaze(&SCENE, 0, 320, 320, 220.0);
    let ground = |robot_segmenter: SegmenterConfig| {
        Grounder::new(GroundingConfig {
            robot_segmenter: Some(robot_segmenter),
            ..GroundingConfig::default()
        })
        .unwrap()
        .ground(&ego, gaze, &robot)
    };
    let g = ground(SegmenterConfig::default()).unwrap();
    assert!(g.mask.iou(&masks[0]) >= 0.5);
    let outcome = ground(blind);
    assert!(
        outcome
            .as_ref()
            .map_or(true, |g| g.mask.iou(&masks[0]) < 0.5),
        "a blind robot segmenter still found the gazed object"
    );
}
