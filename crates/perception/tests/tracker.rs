//! Mask tracker on a real simulated robot-camera frame (`fixtures/tracker_*.png`, rendered by
//! `cargo run --release -p gaze2act-sim --example tracker_fixtures`): the frame and its
//! ground-truth masks are moved, scaled and occluded, and the tracked mask is compared with the
//! moved ground truth.

use std::path::PathBuf;

use gaze2act_messages::{PixelPoint, TargetStatus};
use gaze2act_perception::{Mask, MaskTracker, TrackedTarget, TrackerConfig};
use image::{Rgb, RgbImage};

const FRAME_NS: u64 = 100_000_000; // 10 Hz

fn fixture(name: &str) -> PathBuf {
    // The folder `cargo test` names at run time (a shared build cache may hold a binary
    // compiled in another clone of the repository).
    std::env::var_os("CARGO_MANIFEST_DIR")
        .map_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")), PathBuf::from)
        .join("tests/fixtures")
        .join(name)
}

fn robot_frame() -> RgbImage {
    image::open(fixture("tracker_robot.png"))
        .expect("fixture frame")
        .to_rgb8()
}

fn object_mask(name: &str) -> Mask {
    let gray = image::open(fixture(&format!("tracker_{name}.png")))
        .expect("fixture mask")
        .to_luma8();
    Mask::from_gray(&gray)
}

/// A similarity motion about `centre`: scale `s`, then shift by `(dx, dy)`.
#[derive(Debug, Clone, Copy)]
struct Motion {
    dx: f32,
    dy: f32,
    s: f32,
    centre: (f32, f32),
}

impl Motion {
    /// Source point of destination point `(x, y)`.
    fn inverse(&self, x: f32, y: f32) -> (f32, f32) {
        (
            self.centre.0 + (x - self.centre.0 - self.dx) / self.s,
            self.centre.1 + (y - self.centre.1 - self.dy) / self.s,
        )
    }

    fn apply(&self, p: PixelPoint) -> PixelPoint {
        PixelPoint::new(
            self.centre.0 + self.s * (p.u - self.centre.0) + self.dx,
            self.centre.1 + self.s * (p.v - self.centre.1) + self.dy,
        )
    }
}

fn moved_mask(mask: &Mask, m: Motion) -> Mask {
    Mask::from_fn(mask.width(), mask.height(), |x, y| {
        let (sx, sy) = m.inverse(x as f32 + 0.5, y as f32 + 0.5);
        sx >= 0.0 && sy >= 0.0 && mask.get(sx as u32, sy as u32)
    })
}

/// The camera moves: the whole frame is warped.
fn camera_motion(frame: &RgbImage, m: Motion) -> RgbImage {
    RgbImage::from_fn(frame.width(), frame.height(), |x, y| {
        let (sx, sy) = m.inverse(x as f32 + 0.5, y as f32 + 0.5);
        gaze2act_perception::bilinear(frame, sx, sy)
    })
}

/// The object is picked up and moved: its pixels are pasted, moved, onto the clean plate.
fn object_motion(frame: &RgbImage, plate: &RgbImage, mask: &Mask, m: Motion) -> RgbImage {
    let moved = moved_mask(mask, m);
    let mut out = plate.clone();
    for y in 0..frame.height() {
        for x in 0..frame.width() {
            if moved.get(x, y) {
                let (sx, sy) = m.inverse(x as f32 + 0.5, y as f32 + 0.5);
                out.put_pixel(x, y, gaze2act_perception::bilinear(frame, sx, sy));
            }
        }
    }
    out
}

/// A hand-like blob (skin colour with some shading) over an ellipse.
fn occlude(frame: &mut RgbImage, centre: (f32, f32), radii: (f32, f32), colour: [u8; 3]) {
    for y in 0..frame.height() {
        for x in 0..frame.width() {
            let (dx, dy) = (
                (x as f32 + 0.5 - centre.0) / radii.0,
                (y as f32 + 0.5 - centre.1) / radii.1,
            );
            let r2 = dx * dx + dy * dy;
            if r2 <= 1.0 {
                let shade = 1.0 - 0.25 * r2 + 0.05 * ((x * 7 + y * 13) % 5) as f32 / 5.0;
                frame.put_pixel(
                    x,
                    y,
                    Rgb(colour.map(|c| (f32::from(c) * shade).clamp(0.0, 255.0) as u8)),
                );
            }
        }
    }
}

fn centre_of(mask: &Mask) -> (f32, f32) {
    let c = mask.centroid().expect("non-empty mask");
    (c.u, c.v)
}

fn distance(a: PixelPoint, b: PixelPoint) -> f32 {
    (a.u - b.u).hypot(a.v - b.v)
}

/// Per-frame motion of a pick-up-and-move: accelerating to 15 px/frame, then slowing, drifting
/// down a little and growing by 0.5 % per frame.
fn motions(centre: (f32, f32)) -> Vec<Motion> {
    let speeds = [
        2.0, 3.0, 4.0, 6.0, 8.0, 10.0, 12.0, 15.0, 15.0, 15.0, 12.0, 10.0, 8.0, 6.0, 4.0, 3.0, 2.0,
        1.0, 0.5, 0.0,
    ];
    let (mut dx, mut dy, mut s) = (0f32, 0f32, 1f32);
    speeds
        .iter()
        .enumerate()
        .map(|(i, &v)| {
            // Right, then back left, so the cup stays in view.
            dx += if i < 10 { v } else { -v * 0.8 };
            dy += 0.3 * v.min(4.0) * if i % 2 == 0 { 1.0 } else { -0.5 };
            s *= 1.005;
            Motion { dx, dy, s, centre }
        })
        .collect()
}

fn only(targets: &[TrackedTarget], slot: u8) -> &TrackedTarget {
    targets
        .iter()
        .find(|t| t.slot == slot)
        .expect("slot reported")
}

/// Follows a sequence and checks IoU and point per frame; returns the worst IoU and point error.
fn follow(
    frames: impl Iterator<Item = (RgbImage, Mask, PixelPoint)>,
    tracker: &mut MaskTracker,
    label: &str,
) -> (f32, f32) {
    let (mut worst_iou, mut worst_point) = (1f32, 0f32);
    for (i, (frame, gt, point)) in frames.enumerate() {
        let started = std::time::Instant::now();
        let out = tracker
            .update(&frame, (i as u64 + 1) * FRAME_NS)
            .expect("update");
        let took = started.elapsed();
        let t = only(&out, 0);
        let iou = t.mask.iou(&gt);
        let err = t.point.map_or(f32::INFINITY, |p| distance(p, point));
        eprintln!(
            "{label} frame {i:2}: {:?} IoU {iou:.3} point err {err:.2} px score {:.2} in_mask {} ({took:.1?})",
            t.status, t.score, t.point_in_mask
        );
        assert_eq!(t.status, TargetStatus::Tracked, "{label} frame {i}");
        assert!(iou >= 0.8, "{label} frame {i}: IoU {iou}");
        assert!(
            err <= 3.0,
            "{label} frame {i}: point {:?} vs {point:?}",
            t.point
        );
        assert!(t.point_in_mask, "{label} frame {i}");
        worst_iou = worst_iou.min(iou);
        worst_point = worst_point.max(err);
    }
    (worst_iou, worst_point)
}

/// A point on the cup's body, a bit off its centre.
fn cup_point(mask: &Mask) -> PixelPoint {
    let c = mask.centroid().expect("cup");
    let p = PixelPoint::new(c.u - 3.0, c.v + 4.0);
    assert!(mask.contains_point(p));
    p
}

#[test]
fn follows_the_camera_moving() {
    let (frame, cup) = (robot_frame(), object_mask("cup_a"));
    let p0 = cup_point(&cup);
    let mut tracker = MaskTracker::new(TrackerConfig::default()).unwrap();
    tracker
        .set_target(0, &frame, cup.clone(), Some(p0), 0)
        .unwrap();
    let seq = motions(centre_of(&cup))
        .into_iter()
        .map(|m| (camera_motion(&frame, m), moved_mask(&cup, m), m.apply(p0)));
    let (iou, err) = follow(seq, &mut tracker, "camera");
    eprintln!("camera motion: worst IoU {iou:.3}, worst point error {err:.2} px");
}

#[test]
fn follows_the_object_picked_up_and_moved() {
    let (frame, cup) = (robot_frame(), object_mask("cup_a"));
    let plate = gaze2act_perception::clean_plate(&frame, &cup);
    let p0 = cup_point(&cup);
    let mut tracker = MaskTracker::new(TrackerConfig::default()).unwrap();
    tracker
        .set_target(0, &frame, cup.clone(), Some(p0), 0)
        .unwrap();
    let seq = motions(centre_of(&cup)).into_iter().map(|m| {
        (
            object_motion(&frame, &plate, &cup, m),
            moved_mask(&cup, m),
            m.apply(p0),
        )
    });
    let (iou, err) = follow(seq, &mut tracker, "object");
    eprintln!("object motion: worst IoU {iou:.3}, worst point error {err:.2} px");
}

/// The cup comes closer: it grows by 2.5 % per frame to 1.85× in 25 frames. Snapping to the
/// segments keeps the shape; without it (`refine: false`) the mask falls behind.
#[test]
fn follows_the_object_growing() {
    let (frame, cup) = (robot_frame(), object_mask("cup_a"));
    let centre = centre_of(&cup);
    let run = |refine: bool| {
        let config = TrackerConfig {
            refine,
            ..TrackerConfig::default()
        };
        let mut tracker = MaskTracker::new(config).unwrap();
        tracker.set_target(0, &frame, cup.clone(), None, 0).unwrap();
        let mut ious = Vec::new();
        for i in 1..=25u64 {
            let m = Motion {
                dx: 0.0,
                dy: 0.0,
                s: 1.025f32.powi(i as i32),
                centre,
            };
            let out = tracker
                .update(&camera_motion(&frame, m), i * FRAME_NS)
                .unwrap();
            let t = only(&out, 0);
            assert_eq!(t.status, TargetStatus::Tracked, "refine {refine} frame {i}");
            let gt = moved_mask(&cup, m);
            ious.push(t.mask.iou(&gt));
        }
        ious
    };
    let (with, without) = (run(true), run(false));
    let fmt = |v: &[f32]| {
        v.iter()
            .map(|x| format!("{x:.2}"))
            .collect::<Vec<_>>()
            .join(" ")
    };
    eprintln!(
        "growing, refined: {}\ngrowing, moved only: {}",
        fmt(&with),
        fmt(&without)
    );
    let worst = with.iter().copied().fold(1.0, f32::min);
    assert!(worst >= 0.85, "worst IoU {worst}");
    assert!(
        without[24] < 0.8,
        "moved-only mask kept up: {}",
        without[24]
    );
}

#[test]
fn holds_through_occlusion_then_reacquires_or_loses() {
    let (frame, cup) = (robot_frame(), object_mask("cup_a"));
    let b = cup.bbox().unwrap();
    let (cx, cy) = centre_of(&cup);
    let radii = (b.width() as f32 * 0.75, b.height() as f32 * 0.75);
    let mut hand = frame.clone();
    occlude(&mut hand, (cx, cy), radii, [224, 172, 140]);
    let p0 = cup_point(&cup);
    let mut tracker = MaskTracker::new(TrackerConfig::default()).unwrap();
    tracker
        .set_target(0, &frame, cup.clone(), Some(p0), 0)
        .unwrap();
    let mut stamp = 0;
    let mut next = |tracker: &mut MaskTracker, img: &RgbImage| {
        stamp += FRAME_NS;
        only(&tracker.update(img, stamp).unwrap(), 0).clone()
    };
    let t = next(&mut tracker, &frame);
    assert_eq!(t.status, TargetStatus::Tracked);
    // Covered for 0.5 s < hold_s: held, the last mask, no heatmap.
    for i in 0..5 {
        let t = next(&mut tracker, &hand);
        eprintln!(
            "covered {i}: {:?} score {:.2} IoU {:.3}",
            t.status,
            t.score,
            t.mask.iou(&cup)
        );
        assert_eq!(t.status, TargetStatus::Held, "covered frame {i}");
        assert!(t.mask.iou(&cup) >= 0.8 && !t.point_in_mask);
        assert_eq!(t.last_seen_ns, FRAME_NS);
    }
    let t = next(&mut tracker, &frame);
    eprintln!("uncovered: {:?} IoU {:.3}", t.status, t.mask.iou(&cup));
    assert_eq!(t.status, TargetStatus::Tracked);
    assert!(t.mask.iou(&cup) >= 0.8 && t.point_in_mask);
    // Covered for 1.5 s > hold_s: lost after 1 s; then, uncovered and moved meanwhile, found.
    let mut statuses = Vec::new();
    for _ in 0..15 {
        statuses.push(next(&mut tracker, &hand).status);
    }
    eprintln!("long cover: {statuses:?}");
    assert!(statuses[..10].iter().all(|&s| s == TargetStatus::Held));
    assert!(statuses[10..].iter().all(|&s| s == TargetStatus::Lost));
    let m = Motion {
        dx: 30.0,
        dy: 6.0,
        s: 1.0,
        centre: (cx, cy),
    };
    let plate = gaze2act_perception::clean_plate(&frame, &cup);
    let t = next(&mut tracker, &object_motion(&frame, &plate, &cup, m));
    let gt = moved_mask(&cup, m);
    eprintln!(
        "re-found after moving 30 px: {:?} IoU {:.3}",
        t.status,
        t.mask.iou(&gt)
    );
    assert_eq!(t.status, TargetStatus::Tracked);
    assert!(t.mask.iou(&gt) >= 0.8);
    assert!(distance(t.point.unwrap(), m.apply(p0)) <= 3.0);
}

#[test]
fn a_hand_over_the_point_turns_the_heatmap_off() {
    let (frame, cup) = (robot_frame(), object_mask("cup_a"));
    let p0 = cup_point(&cup);
    let b = cup.bbox().unwrap();
    // Grey fingers over the lower part of the cup, where the point is.
    let mut hand = frame.clone();
    let radii = (b.width() as f32 * 0.6, b.height() as f32 * 0.3);
    occlude(&mut hand, (p0.u, p0.v + 2.0), radii, [150, 150, 155]);
    let mut tracker = MaskTracker::new(TrackerConfig::default()).unwrap();
    tracker
        .set_target(0, &frame, cup.clone(), Some(p0), 0)
        .unwrap();
    let t = only(&tracker.update(&hand, FRAME_NS).unwrap(), 0).clone();
    eprintln!(
        "part covered: {:?} score {:.2} IoU {:.3} in_mask {}",
        t.status,
        t.score,
        t.mask.iou(&cup),
        t.point_in_mask
    );
    assert_ne!(t.status, TargetStatus::Lost);
    assert!(t.mask.iou(&cup) >= 0.8);
    assert!(!t.point_in_mask);
    let t = only(&tracker.update(&frame, 2 * FRAME_NS).unwrap(), 0).clone();
    assert!(t.status == TargetStatus::Tracked && t.point_in_mask);
}

#[test]
fn two_slots_are_tracked_independently_and_retrigger_replaces() {
    let (frame, cup, bowl) = (
        robot_frame(),
        object_mask("cup_a"),
        object_mask("bowl_white"),
    );
    let other_cup = object_mask("cup_b");
    let plate = gaze2act_perception::clean_plate(&frame, &cup);
    let mut tracker = MaskTracker::new(TrackerConfig::default()).unwrap();
    tracker.set_target(0, &frame, cup.clone(), None, 0).unwrap();
    tracker
        .set_target(1, &frame, bowl.clone(), bowl.centroid(), 0)
        .unwrap();
    let centre = centre_of(&cup);
    for i in 1..=6u64 {
        // Only the cup moves, 4 px/frame up and left.
        let m = Motion {
            dx: -4.0 * i as f32,
            dy: -2.0 * i as f32,
            s: 1.0,
            centre,
        };
        let out = tracker
            .update(&object_motion(&frame, &plate, &cup, m), i * FRAME_NS)
            .unwrap();
        assert_eq!(out.len(), 2);
        let (c, b) = (only(&out, 0), only(&out, 1));
        let (ci, bi) = (c.mask.iou(&moved_mask(&cup, m)), b.mask.iou(&bowl));
        eprintln!("two slots frame {i}: cup IoU {ci:.3}, bowl IoU {bi:.3}");
        assert!(ci >= 0.8 && bi >= 0.8, "{ci} {bi}");
        assert_eq!(c.point, None);
        assert!(!c.point_in_mask && b.point_in_mask);
    }
    // Re-trigger slot 0 onto the other cup: it replaces the first.
    tracker
        .set_target(
            0,
            &frame,
            other_cup.clone(),
            other_cup.centroid(),
            7 * FRAME_NS,
        )
        .unwrap();
    let out = tracker.update(&frame, 8 * FRAME_NS).unwrap();
    let c = only(&out, 0);
    eprintln!(
        "re-triggered: other cup IoU {:.3}, first cup IoU {:.3}",
        c.mask.iou(&other_cup),
        c.mask.iou(&cup)
    );
    assert!(c.mask.iou(&other_cup) >= 0.8 && c.mask.iou(&cup) < 0.1);
    assert_eq!(c.last_seen_ns, 8 * FRAME_NS);
    tracker.clear(1);
    assert_eq!(tracker.slots().collect::<Vec<_>>(), vec![0]);
    assert_eq!(tracker.update(&frame, 9 * FRAME_NS).unwrap().len(), 1);
}

#[test]
fn bad_input_is_refused_and_leaves_slots_alone() {
    let (frame, cup) = (robot_frame(), object_mask("cup_a"));
    let mut tracker = MaskTracker::new(TrackerConfig::default()).unwrap();
    tracker.set_target(0, &frame, cup.clone(), None, 0).unwrap();
    let small = RgbImage::new(160, 120);
    let err = tracker.update(&small, FRAME_NS).unwrap_err().to_string();
    assert!(err.contains("160×120") && err.contains("slot 0"), "{err}");
    let (w, h) = frame.dimensions();
    let empty = Mask::new(w, h);
    let err = tracker
        .set_target(0, &frame, empty, None, 0)
        .unwrap_err()
        .to_string();
    assert!(err.contains("empty"), "{err}");
    let nan = PixelPoint::new(f32::NAN, 3.0);
    assert!(
        tracker
            .set_target(0, &frame, cup.clone(), Some(nan), 0)
            .is_err()
    );
    assert!(
        tracker
            .set_target(2, &frame, Mask::new(160, 120), None, 0)
            .is_err()
    );
    assert!(tracker.set_target(3, &small, cup.clone(), None, 0).is_err());
    // Slot 0 is still the cup.
    let out = tracker.update(&frame, 2 * FRAME_NS).unwrap();
    assert_eq!(out.len(), 1);
    assert!(out[0].status == TargetStatus::Tracked && out[0].mask.iou(&cup) >= 0.8);
    let bad = TrackerConfig {
        hold_s: -1.0,
        ..TrackerConfig::default()
    };
    assert!(MaskTracker::new(bad).is_err());
}
