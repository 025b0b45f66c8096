//! Renders a scene script, saves the first gaze-on-target frame of both cameras as PNG and prints
//! per-frame render times.
//!
//! ```text
//! cargo run --release -p gaze2act-sim --example render_scene -- configs/sim/scene-default.yml /tmp/sim
//! ```
//! writes `/tmp/sim_ego.png`, `/tmp/sim_robot.png` (gaze marked in red) and
//! `/tmp/sim_ego_labels.png`, `/tmp/sim_robot_labels.png` (label colours).

use std::time::Duration;

use gaze2act_sim::{LabelImage, RgbImage, SceneConfig, SimScene, label_colour};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let config_path = args
        .next()
        .unwrap_or_else(|| "configs/sim/scene-default.yml".to_owned());
    let prefix = args.next().unwrap_or_else(|| "/tmp/sim".to_owned());
    let config = SceneConfig::from_yaml_file(&config_path)?;
    let started = std::time::Instant::now();
    let mut scene = SimScene::load(&config)?;
    println!(
        "loaded in {:.2?}; G1: {:?}; labels: {:?}",
        started.elapsed(),
        scene.g1_model(),
        scene.labels().names()
    );

    let mut totals = [Duration::ZERO; 4];
    let mut frames = 0u32;
    let mut saved = false;
    let (mut fixations, mut on_target) = (0u32, 0u32);
    while !scene.is_finished() {
        let step_started = std::time::Instant::now();
        let frame = scene.step()?;
        let step_time = step_started.elapsed();
        if frames > 0 {
            // the first frame includes one-off GL warm-up
            let t = frame.timings;
            for (total, d) in
                totals
                    .iter_mut()
                    .zip([t.ego_rgb, t.ego_labels, t.robot_rgb, t.robot_labels])
            {
                *total += d;
            }
        }
        frames += 1;
        if let (Some(target), Some(labels)) = (&frame.gaze_target, &frame.ego_labels)
            && frame.gaze.is_none_or(|g| !g.in_saccade)
        {
            fixations += 1;
            let ids = scene.labels().ids_for(target);
            if frame
                .gaze
                .and_then(|g| labels.at(g.point))
                .is_some_and(|id| ids.contains(&id))
            {
                on_target += 1;
            }
        }
        for trigger in &frame.triggers {
            println!(
                "t={:.1}s trigger {:?} slot {} -> {:?}",
                frame.t_ns as f64 * 1e-9,
                trigger.keyword,
                trigger.slot,
                trigger.target
            );
        }
        if !saved && frame.gaze_target.is_some() && frame.gaze.is_some_and(|g| !g.in_saccade) {
            let mut ego = frame.ego_rgb.clone();
            if let Some(gaze) = frame.gaze {
                mark(&mut ego, gaze.point.u, gaze.point.v);
            }
            ego.save_png(format!("{prefix}_ego.png"))?;
            frame.robot_rgb.save_png(format!("{prefix}_robot.png"))?;
            if let Some(labels) = &frame.ego_labels {
                colourise(labels).save_png(format!("{prefix}_ego_labels.png"))?;
            }
            if let Some(labels) = &frame.robot_labels {
                colourise(labels).save_png(format!("{prefix}_robot_labels.png"))?;
            }
            println!(
                "saved frame {} (target {:?}, gaze {:?}, step {:.1?})",
                frame.seq, frame.gaze_target, frame.gaze, step_time
            );
            saved = true;
        }
    }
    println!("gaze on the scripted target's ego mask in {on_target}/{fixations} fixation frames");
    let n = f64::from(frames.saturating_sub(1).max(1));
    let ms = |d: Duration| d.as_secs_f64() * 1e3 / n;
    let c = &config;
    println!(
        "mean per frame over {} frames: ego rgb {}x{} {:.1} ms, ego labels {:.1} ms, robot rgb {}x{} {:.1} ms, robot labels {:.1} ms",
        frames - 1,
        c.ego_camera.width,
        c.ego_camera.height,
        ms(totals[0]),
        ms(totals[1]),
        c.robot_camera.width,
        c.robot_camera.height,
        ms(totals[2]),
        ms(totals[3])
    );
    Ok(())
}

fn mark(image: &mut RgbImage, u: f32, v: f32) {
    let (w, h) = (image.width as i64, image.height as i64);
    for dy in -4i64..=4 {
        for dx in -4i64..=4 {
            let ring = dx * dx + dy * dy;
            if !(9..=16).contains(&ring) {
                continue;
            }
            let (x, y) = (u as i64 + dx, v as i64 + dy);
            if (0..w).contains(&x) && (0..h).contains(&y) {
                let i = ((y * w + x) * 3) as usize;
                image.data[i..i + 3].copy_from_slice(&[255, 0, 0]);
            }
        }
    }
}

fn colourise(labels: &LabelImage) -> RgbImage {
    let data = labels
        .data
        .iter()
        .flat_map(|&id| label_colour(id))
        .collect();
    RgbImage {
        width: labels.width,
        height: labels.height,
        data,
    }
}
