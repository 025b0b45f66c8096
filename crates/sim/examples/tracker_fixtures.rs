//! Renders the robot-camera frame and ground-truth object masks that the perception crate's mask
//! tracker tests use (`crates/perception/tests/fixtures/tracker_*`).
//!
//! ```text
//! cargo run --release -p gaze2act-sim --example tracker_fixtures -- configs/sim/scene-test.yml \
//!     crates/perception/tests/fixtures 320 240
//! ```
//! writes `tracker_robot.png` (RGB) and `tracker_<object>.png` (8-bit mask, 255 inside) for every
//! object of the scene, from the first frame of the episode.

use gaze2act_sim::{SceneConfig, SimScene};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let config_path = args
        .next()
        .unwrap_or_else(|| "configs/sim/scene-test.yml".to_owned());
    let dir = std::path::PathBuf::from(
        args.next()
            .unwrap_or_else(|| "crates/perception/tests/fixtures".to_owned()),
    );
    let width: u32 = args.next().map_or(Ok(320), |s| s.parse())?;
    let height: u32 = args.next().map_or(Ok(240), |s| s.parse())?;
    let mut config = SceneConfig::from_yaml_file(&config_path)?;
    config.robot_camera.width = width;
    config.robot_camera.height = height;
    config.render.robot_labels = true;
    let mut scene = SimScene::load(&config)?;
    let frame = scene.step()?;
    std::fs::create_dir_all(&dir)?;
    frame.robot_rgb.save_png(dir.join("tracker_robot.png"))?;
    let labels = frame.robot_labels.ok_or("no robot labels rendered")?;
    for object in &config.objects {
        let ids = scene.labels().ids_for(&object.name);
        let mask = labels.mask(&ids);
        let area = mask.iter().filter(|&&b| b).count();
        let gray = image::GrayImage::from_raw(
            width,
            height,
            mask.iter().map(|&b| if b { 255 } else { 0 }).collect(),
        )
        .ok_or("mask size")?;
        let path = dir.join(format!("tracker_{}.png", object.name));
        gray.save(&path)?;
        println!("{}: {area} px -> {}", object.name, path.display());
    }
    Ok(())
}
