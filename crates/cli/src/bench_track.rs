//! `gaze2act bench track`: time of following one slot's mask into one frame, on a moving
//! sequence made from a real simulated robot frame: the scene of `--scene` is rendered once at
//! `--size`, the target object (cup A) is cut out with its ground-truth mask and moved over the
//! table (accelerating to ~15 px/frame at 640×480, growing slightly), and the sequence is played
//! forwards and backwards so the tracker never needs re-starting.

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use clap::Args;
use gaze2act_messages::{PixelPoint, TargetStatus};
use gaze2act_perception::{Mask, MaskTracker, PerceptionConfig};
use gaze2act_sim::{SceneConfig, SimScene};
use image::RgbImage;

use crate::bench_timing::{report, time_stage};

/// The rendered frame a perception bench runs on (`bench track`, `bench segment`).
#[derive(Args)]
pub struct SimFrameArgs {
    /// Frame size WxH of the rendered robot camera.
    #[arg(long, default_value = "640x480", value_parser = crate::bench_render::parse_size)]
    pub size: (u32, u32),
    /// Scene script to render the frame from.
    #[arg(long, default_value = "configs/sim/scene-test.yml")]
    pub scene: PathBuf,
    /// The scene object the bench follows or prompts.
    #[arg(long, default_value = "cup_a")]
    pub object: String,
}

#[derive(Args)]
pub struct TrackBenchArgs {
    #[command(flatten)]
    frame: SimFrameArgs,
    /// Timed frames (after 5 untimed ones).
    #[arg(long, default_value_t = 300)]
    iters: usize,
    /// Perception config (`tracker:` section); defaults when absent.
    #[arg(long)]
    config: Option<PathBuf>,
}

/// Frames in one pass of the sequence.
const FRAMES: usize = 30;

pub fn run(args: TrackBenchArgs) -> Result<()> {
    let (w, h) = args.frame.size;
    let config = PerceptionConfig::from_optional_file(args.config.as_deref())?;
    let (frame, mask) = render_case(&args.frame)?;
    let point = mask
        .centroid()
        .context("the object's mask is empty in the rendered frame")?;
    let case = Sequence::new(&frame, &mask, point);
    eprintln!(
        "case: {w}x{h} frame of {}, {} mask {} px, {FRAMES} frames played back and forth, up to {:.0} px/frame",
        args.frame.scene.display(),
        args.frame.object,
        mask.area(),
        case.max_speed
    );

    // One checked pass first: the timing means little if the tracker loses the object.
    let mut tracker = MaskTracker::new(config.tracker.clone())?;
    tracker.set_target(0, &frame, mask.clone(), Some(point), 0)?;
    let (mut worst_iou, mut sum_iou, mut worst_point) = (1f32, 0f32, 0f32);
    for (i, (img, gt, p)) in case.frames.iter().enumerate() {
        let out = tracker.update(img, stamp(i + 1))?;
        let t = &out[0];
        if t.status != TargetStatus::Tracked {
            bail!("frame {i}: the tracker reported {:?}", t.status);
        }
        let iou = t.mask.iou(gt);
        worst_iou = worst_iou.min(iou);
        sum_iou += iou;
        if let Some(q) = t.point {
            worst_point = worst_point.max((q.u - p.u).hypot(q.v - p.v));
        }
    }
    eprintln!(
        "check: IoU vs moved ground truth mean {:.3}, worst {worst_iou:.3}; p_t error worst {worst_point:.2} px",
        sum_iou / FRAMES as f32
    );

    let mut tracker = MaskTracker::new(config.tracker)?;
    tracker.set_target(0, &frame, mask, Some(point), 0)?;
    let order: Vec<usize> = (0..FRAMES).chain((1..FRAMES - 1).rev()).collect();
    let (mut n, mut failed, mut untracked) = (0usize, None, 0usize);
    let timing = time_stage("track", (w, h), args.iters, || {
        let i = order[n % order.len()];
        n += 1;
        match tracker.update(&case.frames[i].0, stamp(n)) {
            Ok(out) => untracked += usize::from(out[0].status != TargetStatus::Tracked),
            Err(e) => {
                failed.get_or_insert(e);
            }
        }
    });
    if let Some(e) = failed {
        return Err(e).context("tracking failed while timing");
    }
    eprintln!("timed frames not tracked: {untracked}");
    report(&timing);
    Ok(())
}

/// 30 Hz stamps.
fn stamp(i: usize) -> u64 {
    i as u64 * 33_333_333
}

/// The first robot frame of the scene `scene` at `size` and `object`'s ground-truth mask
/// (also `bench segment`'s case).
pub(crate) fn render_case(args: &SimFrameArgs) -> Result<(RgbImage, Mask)> {
    let SimFrameArgs {
        size,
        scene,
        object,
    } = args;
    let mut scene_config = SceneConfig::from_yaml_file(scene)
        .with_context(|| format!("reading the scene {}", scene.display()))?;
    (
        scene_config.robot_camera.width,
        scene_config.robot_camera.height,
    ) = *size;
    scene_config.render.robot_labels = true;
    let mut scene = SimScene::load(&scene_config).context("loading the simulated scene")?;
    let frame = scene.step().context("rendering the robot frame")?;
    let labels = frame
        .robot_labels
        .context("the scene rendered no robot labels")?;
    let ids = scene.labels().ids_for(object);
    if ids.is_empty() {
        bail!(
            "the scene has no object `{object}` (it has {:?})",
            scene.labels().names()
        );
    }
    let bits: Vec<u8> = labels.mask(&ids).into_iter().map(u8::from).collect();
    let mask = Mask::from_bitmap(labels.width, labels.height, &bits)?;
    let rgb = frame.robot_rgb;
    let image = RgbImage::from_raw(rgb.width, rgb.height, rgb.data)
        .context("the rendered frame has the wrong number of bytes")?;
    Ok((image, mask))
}

/// Frames of the object moved over the table, with the moved mask and point.
struct Sequence {
    frames: Vec<(RgbImage, Mask, PixelPoint)>,
    max_speed: f32,
}

impl Sequence {
    fn new(frame: &RgbImage, mask: &Mask, point: PixelPoint) -> Self {
        let plate = gaze2act_perception::clean_plate(frame, mask);
        let centre = mask.centroid().unwrap_or(point);
        let k = frame.width() as f32 / 640.0;
        let (mut dx, mut dy, mut s, mut max_speed) = (0f32, 0f32, 1f32, 0f32);
        let frames = (0..FRAMES)
            .map(|i| {
                // Accelerate to the right, slow down and come back, bobbing up and down.
                let phase = i as f32 / FRAMES as f32 * std::f32::consts::TAU;
                let vx = 15.0 * k * phase.sin();
                let vy = 4.0 * k * (2.0 * phase).cos();
                max_speed = max_speed.max(vx.hypot(vy));
                dx += vx;
                dy += vy;
                s *= if i < FRAMES / 2 { 1.004 } else { 1.0 / 1.004 };
                let motion = |x: f32, y: f32| {
                    (
                        centre.u + (x - centre.u - dx) / s,
                        centre.v + (y - centre.v - dy) / s,
                    )
                };
                let moved = Mask::from_fn(frame.width(), frame.height(), |x, y| {
                    let (sx, sy) = motion(x as f32 + 0.5, y as f32 + 0.5);
                    sx >= 0.0 && sy >= 0.0 && mask.get(sx as u32, sy as u32)
                });
                let mut img = plate.clone();
                for y in 0..frame.height() {
                    for x in 0..frame.width() {
                        if moved.get(x, y) {
                            let (sx, sy) = motion(x as f32 + 0.5, y as f32 + 0.5);
                            img.put_pixel(x, y, gaze2act_perception::bilinear(frame, sx, sy));
                        }
                    }
                }
                let p = PixelPoint::new(
                    centre.u + s * (point.u - centre.u) + dx,
                    centre.v + s * (point.v - centre.v) + dy,
                );
                (img, moved, p)
            })
            .collect();
        Self { frames, max_speed }
    }
}
