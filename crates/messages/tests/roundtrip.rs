//! Every contract survives encode → decode unchanged.

use gaze2act_messages::{
    ActionChunk, CameraGeometry, Gaze, Image, ImageEncoding, JointLayout, Message, PixelBox,
    PixelPoint, RleMask, RobotState, Target, TargetStatus, Targets, Trigger,
};

fn round_trip<M: Message + PartialEq + std::fmt::Debug>(value: &M) -> M {
    let encoded = value.encode().expect("encode");
    M::decode("test/topic", encoded.array.as_ref(), &encoded.parameters).expect("decode")
}

fn gradient(width: u32, height: u32) -> Vec<u8> {
    (0..width * height)
        .flat_map(|i| [(i % 251) as u8, (i / width) as u8, 7])
        .collect()
}

#[test]
fn raw_images_round_trip() {
    for (encoding, channels) in [
        (ImageEncoding::Rgb8, 3),
        (ImageEncoding::Bgr8, 3),
        (ImageEncoding::Mono8, 1),
    ] {
        let image = Image {
            width: 5,
            height: 3,
            encoding,
            data: (0..15 * channels).map(|i| i as u8).collect(),
            frame_id: "robot/head".into(),
            stamp_ns: 1_700_000_000_000_000_000,
            seq: 42,
            camera: None,
        };
        assert_eq!(round_trip(&image), image);
    }
}

#[test]
fn a_frame_keeps_its_camera_geometry() {
    let image = Image {
        camera: Some(CameraGeometry {
            focal_px: [433.5, 433.0],
            principal_px: [320.0, 240.5],
            gravity: [0.0, 0.8, 0.6],
        }),
        ..Image::from_rgb8(2, 1, vec![1, 2, 3, 4, 5, 6], "robot/head", 7, 1)
    };
    assert_eq!(round_trip(&image), image);
}

#[test]
fn jpeg_round_trips_and_decodes_to_the_same_size() {
    let rgb = gradient(64, 48);
    let image = Image::jpeg_from_rgb8(64, 48, &rgb, 90, "aria/rgb", 5, 1).unwrap();
    let back = round_trip(&image);
    assert_eq!(back, image);
    let pixels = back.to_rgb8().unwrap();
    assert_eq!(pixels.dimensions(), (64, 48));
    // JPEG is lossy but close at quality 90.
    let err: f64 = pixels
        .as_raw()
        .iter()
        .zip(&rgb)
        .map(|(a, b)| (f64::from(*a) - f64::from(*b)).abs())
        .sum::<f64>()
        / rgb.len() as f64;
    assert!(err < 6.0, "mean abs error {err}");
}

#[test]
fn bgr_and_mono_convert_to_rgb() {
    let bgr = Image {
        encoding: ImageEncoding::Bgr8,
        ..Image::from_rgb8(1, 1, vec![1, 2, 3], "c", 0, 0)
    };
    assert_eq!(bgr.to_rgb8().unwrap().as_raw(), &vec![3, 2, 1]);
    let mono = Image {
        encoding: ImageEncoding::Mono8,
        data: vec![9],
        ..bgr
    };
    assert_eq!(mono.to_rgb8().unwrap().as_raw(), &vec![9, 9, 9]);
}

#[test]
fn gaze_round_trips_with_and_without_optional_fields() {
    let full = Gaze {
        point: PixelPoint::new(703.25, 12.5),
        stamp_ns: 99,
        confidence: Some(0.75),
        ego_seq: Some(8),
        frame_id: Some("aria/camera-rgb".into()),
    };
    assert_eq!(round_trip(&full), full);
    let bare = Gaze {
        confidence: None,
        ego_seq: None,
        frame_id: None,
        ..full
    };
    assert_eq!(round_trip(&bare), bare);
}

#[test]
fn trigger_round_trips() {
    let t = Trigger {
        keyword: "handover".into(),
        slot: 1,
        stamp_ns: 123,
    };
    assert_eq!(round_trip(&t), t);
}

#[test]
fn targets_round_trip_with_masks() {
    let (w, h) = (8u32, 6u32);
    let mut bitmap = vec![0u8; (w * h) as usize];
    for y in 2..5 {
        for x in 3..7 {
            bitmap[(y * w + x) as usize] = 1;
        }
    }
    let mask = RleMask::from_bitmap(w, h, &bitmap).unwrap();
    assert_eq!(mask.area(), 12);
    assert_eq!(
        mask.bbox(),
        Some(PixelBox {
            x0: 3,
            y0: 2,
            x1: 7,
            y1: 5
        })
    );
    assert!(mask.contains(3, 2) && !mask.contains(2, 2) && !mask.contains(7, 4));
    let targets = Targets {
        targets: vec![
            Target {
                slot: 0,
                status: TargetStatus::Tracked,
                bbox: mask.bbox().unwrap(),
                mask: mask.clone(),
                point: Some(PixelPoint::new(4.5, 3.5)),
                point_in_mask: true,
                score: 0.91,
                margin: 0.2,
                stamp_ns: 10,
            },
            Target {
                slot: 1,
                status: TargetStatus::Lost,
                mask: RleMask::empty(w, h).unwrap(),
                bbox: PixelBox {
                    x0: 0,
                    y0: 0,
                    x1: 0,
                    y1: 0,
                },
                point: None,
                point_in_mask: false,
                score: 0.0,
                margin: 0.0,
                stamp_ns: 11,
            },
        ],
        stamp_ns: 12,
        frame_seq: Some(3),
        trigger_stamp_ns: None,
    };
    assert_eq!(round_trip(&targets), targets);
    let none = Targets {
        targets: vec![],
        stamp_ns: 1,
        frame_seq: None,
        trigger_stamp_ns: Some(7),
    };
    assert_eq!(round_trip(&none), none);
}

#[test]
fn rle_bitmap_round_trip_including_mask_starting_on() {
    let bitmap = [1u8, 1, 0, 1, 0, 0, 1, 1, 1];
    let mask = RleMask::from_bitmap(3, 3, &bitmap).unwrap();
    assert_eq!(mask.counts()[0], 0);
    let back: Vec<u8> = mask.to_bitmap().iter().map(|&v| u8::from(v != 0)).collect();
    assert_eq!(back, bitmap);
    // A run that wraps rows makes the box span all columns in between.
    assert_eq!(
        mask.bbox(),
        Some(PixelBox {
            x0: 0,
            y0: 0,
            x1: 3,
            y1: 3
        })
    );
}

#[test]
fn action_chunk_and_robot_state_round_trip() {
    let layout = JointLayout::g1_arms_and_hands();
    let d = layout.dim();
    assert_eq!(d, 28);
    assert_eq!(layout.range_of("left_hand"), Some(14..21));
    let chunk = ActionChunk {
        horizon: 50,
        values: (0..50 * d).map(|i| (i as f32) * 1e-3).collect(),
        lower: vec![-2.5; d],
        upper: vec![2.5; d],
        dt: 1.0 / 30.0,
        stamp_ns: 77,
        layout: layout.clone(),
    };
    let back = round_trip(&chunk);
    assert_eq!(back, chunk);
    assert_eq!(back.step(1).unwrap()[0], d as f32 * 1e-3);
    let state = RobotState {
        layout,
        positions: vec![0.1; d],
        velocities: vec![-0.2; d],
        stamp_ns: 5,
    };
    assert_eq!(round_trip(&state), state);
}

#[test]
fn rle_centroid_sums_runs_that_wrap_rows() {
    // 4 wide: pixels 2..7 are (2,0) (3,0) (0,1) (1,1) (2,1).
    let bitmap: Vec<u8> = (0..12).map(|i| u8::from((2..7).contains(&i))).collect();
    let m = RleMask::from_bitmap(4, 3, &bitmap).unwrap();
    let (x, y) = m.centroid().unwrap();
    let want_x = (2.5 + 3.5 + 0.5 + 1.5 + 2.5) / 5.0;
    let want_y = (0.5 * 2.0 + 1.5 * 3.0) / 5.0;
    assert!(
        (x - want_x).abs() < 1e-6 && (y - want_y).abs() < 1e-6,
        "{x} {y}"
    );
    assert_eq!(RleMask::empty(4, 3).unwrap().centroid(), None);
}
