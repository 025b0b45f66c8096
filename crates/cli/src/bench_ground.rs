//! `gaze2act bench ground`: time of one grounding (a trigger): robot-frame features and
//! candidates, ego reference, coarse + fine matching and any tie-break, on the frames of a
//! simulated scene at its first trigger (or on an eval case's images).

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use clap::Args;
use gaze2act_messages::PixelPoint;
use gaze2act_perception::{Grounder, PerceptionConfig};
use gaze2act_sim::{SceneConfig, SimScene};
use image::RgbImage;

use crate::bench_timing::time_stage;

#[derive(Args)]
pub struct GroundBenchArgs {
    /// Robot frame size WxH (rendered; ignored with --ego/--robot).
    #[arg(long, default_value = "640x480", value_parser = crate::bench_render::parse_size)]
    size: (u32, u32),
    /// Timed groundings (after 2 untimed ones).
    #[arg(long, default_value_t = 20)]
    iters: usize,
    /// Scene script rendered up to its first trigger.
    #[arg(long, default_value = "configs/sim/scene-default.yml")]
    scene: PathBuf,
    /// Use these images instead of rendering (with --gaze).
    #[arg(long, requires_all = ["robot", "gaze"])]
    ego: Option<PathBuf>,
    #[arg(long)]
    robot: Option<PathBuf>,
    /// Gaze `U,V` in ego pixels, with --ego.
    #[arg(long)]
    gaze: Option<String>,
    /// Perception config (`grounding:` section); defaults when absent.
    #[arg(long)]
    config: Option<PathBuf>,
}

pub fn run(args: GroundBenchArgs) -> Result<()> {
    let config = PerceptionConfig::from_optional_file(args.config.as_deref())?;
    let config_grounding = config.grounding.clone();
    let grounder = Grounder::new(config.grounding)?;
    let (ego, gaze, robot) = match (&args.ego, &args.robot, &args.gaze) {
        (Some(e), Some(r), Some(g)) => {
            let (u, v) = g.split_once(',').context("--gaze must be U,V")?;
            let gaze = PixelPoint::new(u.trim().parse()?, v.trim().parse()?);
            (
                crate::ground_cmd::read_rgb(e, "ego")?,
                gaze,
                crate::ground_cmd::read_rgb(r, "robot")?,
            )
        }
        _ => render_trigger(&args)?,
    };
    let size = robot.dimensions();
    let first = grounder.ground(&ego, gaze, &robot)?;
    eprintln!(
        "case: ego {}x{}, robot {}x{}, gaze ({:.1}, {:.1}) → bbox {:?}, score {:.3}, margin {:.3}, {} candidates, tie-break: {}",
        ego.width(),
        ego.height(),
        size.0,
        size.1,
        gaze.u,
        gaze.v,
        first.bbox,
        first.score,
        first.margin,
        first.candidates,
        first.tie_break.describe()
    );
    let _ = grounder.ground(&ego, gaze, &robot)?;
    let iters = args.iters.max(1);
    let mut failed: Option<anyhow::Error> = None;
    let mut timings = vec![time_stage("ground", size, iters, || {
        if let Err(e) = grounder.ground(&ego, gaze, &robot) {
            failed = Some(e.into());
        }
    })];
    if grounder.has_matcher() {
        // The stages a node can split: the robot frame's matcher features and objects (kept
        // ready between triggers), the grounding with them ready, and appearance alone (no
        // matcher).
        timings.push(time_stage("robot frame prepared", size, iters, || {
            if let Err(e) = grounder.prepare_matches(&robot) {
                failed = Some(e.into());
            }
        }));
        let prepared = grounder.prepare_matches(&robot)?;
        timings.push(time_stage("ground, robot frame ready", size, iters, || {
            if let Err(e) =
                grounder.ground_with_matches(&ego, gaze, &robot, prepared.as_ref(), None)
            {
                failed = Some(e.into());
            }
        }));
        let mut appearance = config_grounding.clone();
        appearance.matcher = Default::default();
        let appearance = Grounder::new(appearance)?;
        timings.push(time_stage(
            "appearance only (no matcher)",
            size,
            iters,
            || {
                if let Err(e) = appearance.ground(&ego, gaze, &robot) {
                    failed = Some(e.into());
                }
            },
        ));
    }
    if let Some(e) = failed {
        bail!("grounding failed while timing: {e}");
    }
    eprintln!(
        "threads: {}; {}",
        tch::get_num_threads(),
        crate::bench_cmd::machine()
    );
    for t in &timings {
        println!("{}", t.json_line());
    }
    Ok(())
}

/// Ego frame, gaze and robot frame at the scene's first trigger with a gaze sample.
fn render_trigger(args: &GroundBenchArgs) -> Result<(RgbImage, PixelPoint, RgbImage)> {
    let mut scene_config = SceneConfig::from_yaml_file(&args.scene)
        .with_context(|| format!("reading the scene {}", args.scene.display()))?;
    (
        scene_config.robot_camera.width,
        scene_config.robot_camera.height,
    ) = args.size;
    scene_config.render.ego_labels = false;
    scene_config.render.robot_labels = false;
    let mut scene = SimScene::load(&scene_config).context("loading the simulated scene")?;
    while !scene.is_finished() {
        let frame = scene.step().context("rendering")?;
        if let (false, Some(g)) = (frame.triggers.is_empty(), frame.gaze) {
            let to_image = |img: gaze2act_sim::RgbImage| {
                RgbImage::from_raw(img.width, img.height, img.data)
                    .context("a rendered frame has the wrong number of bytes")
            };
            return Ok((
                to_image(frame.ego_rgb)?,
                PixelPoint::new(g.point.u, g.point.v),
                to_image(frame.robot_rgb)?,
            ));
        }
    }
    bail!(
        "the scene {} has no trigger with a gaze sample",
        args.scene.display()
    )
}
