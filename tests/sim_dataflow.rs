//! The MuJoCo scene node in a real dataflow: sim-scene → recorder, then decode what was recorded.

use std::time::Duration;

use anyhow::Result;
use gaze2act_dataflow_tests::{binary, dora_run, repo_root, yaml_path};
use gaze2act_messages::{Gaze, Image, Message, Trigger};
use gaze2act_recording::RecordingReader;

#[test]
fn sim_scene_emits_decodable_frames_gaze_and_triggers() -> Result<()> {
    let dir = tempfile::tempdir()?;
    let out = dir.path().join("sim.mcap");
    let scene = repo_root().join("configs/sim/scene-test.yml");
    let yaml = format!(
        "nodes:
  - id: sim-scene
    path: {sim}
    inputs:
      tick: dora/timer/millis/50
    outputs: [ego_image, gaze, robot_image, trigger, gt_robot_masks, gt_ego_masks]
    env:
      SCENE: {scene}
  - id: recorder
    path: {recorder}
    inputs:
      ego_image: {{ source: sim-scene/ego_image, queue_size: 100, queue_policy: backpressure }}
      robot_image: {{ source: sim-scene/robot_image, queue_size: 100, queue_policy: backpressure }}
      gaze: {{ source: sim-scene/gaze, queue_size: 100, queue_policy: backpressure }}
      trigger: {{ source: sim-scene/trigger, queue_size: 100, queue_policy: backpressure }}
      gt_robot_masks: {{ source: sim-scene/gt_robot_masks, queue_size: 100, queue_policy: backpressure }}
    env:
      OUTPUT: {out}
",
        sim = yaml_path(&binary("sim-scene")?),
        recorder = yaml_path(&binary("recorder")?),
        scene = yaml_path(&scene),
        out = yaml_path(&out),
    );
    dora_run(dir.path(), &yaml, Duration::from_secs(90))?;

    let (messages, damage) = RecordingReader::open(&out)?.read_all()?;
    assert!(damage.is_none(), "{damage:?}");
    let count = |topic: &str| messages.iter().filter(|m| m.topic == topic).count();
    assert!(
        count("ego_image") >= 5,
        "ego frames: {}",
        count("ego_image")
    );
    assert_eq!(
        count("ego_image"),
        count("robot_image"),
        "one robot frame per ego frame"
    );
    assert!(
        count("gaze") >= count("ego_image") / 2,
        "gaze samples: {}",
        count("gaze")
    );
    assert!(
        count("trigger") >= 1,
        "the test script triggers at least once"
    );
    for m in &messages {
        let (topic, array, params) = (m.topic.as_str(), m.array.as_ref(), &m.parameters);
        match topic {
            "ego_image" | "robot_image" | "gt_robot_masks" => {
                let image = Image::decode(topic, array, params)?;
                image.to_rgb8()?;
            }
            "gaze" => {
                let gaze = Gaze::decode(topic, array, params)?;
                assert!(gaze.point.u >= 0.0 && gaze.point.v >= 0.0, "{gaze:?}");
            }
            "trigger" => {
                Trigger::decode(topic, array, params)?;
            }
            _ => {}
        }
    }
    Ok(())
}
