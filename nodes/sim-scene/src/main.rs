//! `sim-scene`: the simulated gaze2act scene as a dora node.
//!
//! One [`gaze2act_sim::SimScene`] step per `tick` input: the ego and robot frames, the gaze sample,
//! the triggers heard and the ground-truth label images go out on their ports (see README.md).
//! The scene script comes from the `SCENE` environment variable or the first node argument.
//! An optional `robot_state` input (e.g. from `g1-sim`) poses the G1's arms for the next render.

mod node_config;
mod outputs;
mod robot_input;

use anyhow::Context as _;
use dora_node_api::{DoraNode, Event, EventStream};
use gaze2act_sim::SimScene;

use crate::node_config::NodeConfig;
use crate::outputs::Outputs;

/// The input that advances the simulation by one step.
const TICK: &str = "tick";
/// The optional input whose arm joints pose the G1 for the next render.
const ROBOT_STATE: &str = "robot_state";

fn main() -> anyhow::Result<()> {
    gaze2act_node_env::init_logging();
    let config = NodeConfig::from_env_and_args()?;
    let (node, events) = DoraNode::init_from_env().context("cannot initialise the dora node")?;
    run(node, events, config)
}

/// Steps the scene once per `tick` until the episode ends (or forever with `loop: true`), or the
/// dataflow stops.
fn run(mut node: DoraNode, mut events: EventStream, config: NodeConfig) -> anyhow::Result<()> {
    let mut scene_config = config.scene;
    // Skip the ground-truth renders nobody listens to.
    let declared = &node.node_config().outputs;
    if !declared.is_empty() {
        let has = |id: &str| declared.iter().any(|d| d.as_str() == id);
        scene_config.render.ego_labels &= has(outputs::GT_EGO_MASKS);
        scene_config.render.robot_labels &= has(outputs::GT_ROBOT_MASKS);
    }
    let mut scene = SimScene::load(&scene_config).context("cannot load the simulated scene")?;
    let mut out = Outputs::new(&scene_config.output);
    tracing::info!(
        steps = scene.episode_steps(),
        g1 = scene.g1_model().is_some(),
        encoding = ?scene_config.output.encoding,
        "sim-scene ready"
    );

    let mut robot_joints_failed = false;
    while let Some(event) = events.recv() {
        match event {
            Event::Input { id, metadata, data } if id.as_str() == ROBOT_STATE => {
                let posed = robot_input::arm_joints(
                    ROBOT_STATE,
                    data.as_array().as_ref(),
                    &metadata.parameters,
                )
                .and_then(|joints| scene.set_robot_joints(&joints).map_err(anyhow::Error::from));
                match posed {
                    Ok(()) => robot_joints_failed = false,
                    // Once per failure streak: a scene without the G1 fails on every message.
                    Err(e) if !robot_joints_failed => {
                        tracing::warn!(error = %format!("{e:#}"), "robot_state dropped");
                        robot_joints_failed = true;
                    }
                    Err(e) => tracing::debug!(error = %format!("{e:#}"), "robot_state dropped"),
                }
            }
            Event::Input { id, .. } if id.as_str() == TICK => {
                if scene.is_finished() {
                    if !scene_config.output.loop_episode {
                        tracing::info!("episode finished");
                        break;
                    }
                    scene.restart();
                }
                let frame = scene.step().context("simulation step failed")?;
                let stamp_ns = gaze2act_messages::clock::now_ns();
                out.send(&mut node, &frame, scene.labels(), stamp_ns)?;
            }
            Event::Input { id, .. } => tracing::warn!(input = %id, "ignoring unexpected input"),
            Event::InputClosed { id } if id.as_str() == TICK => {
                tracing::info!("tick input closed");
                break;
            }
            Event::Stop(_) => break,
            other => tracing::debug!(event = ?other, "ignoring event"),
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use dora_node_api::integration_testing::integration_testing_format::{
        IncomingEvent, TimedIncomingEvent,
    };
    use dora_node_api::integration_testing::{
        IntegrationTestInput, TestingInput, TestingOptions, TestingOutput, drain_outputs,
        output_channel,
    };
    use gaze2act_sim::SceneConfig;

    /// Three ticks play a 0.2 s episode (two steps), then the node exits on its own.
    #[test]
    fn ticks_step_the_episode_and_the_node_ends_with_it() {
        let scene = SceneConfig::from_yaml_str(
            r#"
duration_s: 0.2
g1: off
ego_camera: { width: 64, height: 64 }
robot_camera: { width: 64, height: 48 }
objects: [{ name: cup_a, kind: cup, pos: [0.58, -0.14] }]
gaze_targets: [{ target: cup_a, start_s: 0.0, duration_s: 0.2 }]
triggers: [{ time_s: 0.1, keyword: handover, slot: 0 }]
"#,
        )
        .expect("scene");
        let tick = |t: f64| TimedIncomingEvent {
            time_offset_secs: t,
            event: IncomingEvent::Input {
                id: TICK.into(),
                metadata: None,
                data: None,
            },
        };
        let input = IntegrationTestInput::new(
            "sim-scene".parse().expect("node id"),
            vec![tick(0.0), tick(0.01), tick(0.02)],
        );
        let (tx, mut rx) = output_channel();
        let (node, events) = DoraNode::init_testing(
            TestingInput::Input(input),
            TestingOutput::ToChannel(tx),
            TestingOptions {
                skip_output_time_offsets: true,
            },
        )
        .expect("testing node");
        run(node, events, NodeConfig { scene }).expect("run");
        let ids: Vec<String> = drain_outputs(&mut rx)
            .iter()
            .filter_map(|o| o.get("id").and_then(|v| v.as_str()).map(str::to_owned))
            .collect();
        let count = |id: &str| ids.iter().filter(|i| *i == id).count();
        assert_eq!(count(outputs::EGO_IMAGE), 2, "{ids:?}");
        assert_eq!(count(outputs::ROBOT_IMAGE), 2);
        assert_eq!(count(outputs::GAZE), 2);
        assert_eq!(count(outputs::TRIGGER), 1);
        assert_eq!(count(outputs::GT_EGO_MASKS), 2);
        assert_eq!(count(outputs::GT_ROBOT_MASKS), 2);
    }

    /// `robot_state` inputs, valid or not, never stop the scene: without the G1 (as here) or
    /// with a malformed message they are logged and dropped.
    #[test]
    fn robot_state_inputs_are_taken_or_dropped_without_stopping() {
        use dora_node_api::integration_testing::integration_testing_format::InputData;
        use gaze2act_messages::{JointLayout, Message as _, RobotState};

        let scene = SceneConfig::from_yaml_str(
            "duration_s: 0.2\ng1: off\nego_camera: { width: 32, height: 32 }\n\
             robot_camera: { width: 32, height: 24 }\nobjects: []\n",
        )
        .expect("scene");
        let state = RobotState {
            layout: JointLayout::g1_arms_and_hands(),
            positions: vec![0.1; 28],
            velocities: vec![0.0; 28],
            stamp_ns: 0,
        }
        .encode()
        .expect("encodes");
        let robot_state = |t: f64, with_metadata: bool| TimedIncomingEvent {
            time_offset_secs: t,
            event: IncomingEvent::Input {
                id: ROBOT_STATE.into(),
                metadata: with_metadata.then(|| state.parameters.clone()),
                data: Some(Box::new(InputData::JsonObject {
                    data: dora_node_api::serde_json::json!(vec![0.1f32; 56]),
                    data_type: Some(dora_node_api::serde_json::json!("Float32")),
                })),
            },
        };
        let tick = |t: f64| TimedIncomingEvent {
            time_offset_secs: t,
            event: IncomingEvent::Input {
                id: TICK.into(),
                metadata: None,
                data: None,
            },
        };
        let input = IntegrationTestInput::new(
            "sim-scene".parse().expect("node id"),
            vec![
                robot_state(0.0, true),
                tick(0.01),
                robot_state(0.02, false),
                tick(0.03),
                tick(0.04),
            ],
        );
        let (tx, mut rx) = output_channel();
        let (node, events) = DoraNode::init_testing(
            TestingInput::Input(input),
            TestingOutput::ToChannel(tx),
            TestingOptions {
                skip_output_time_offsets: true,
            },
        )
        .expect("testing node");
        run(node, events, NodeConfig { scene }).expect("run");
        let frames = drain_outputs(&mut rx)
            .iter()
            .filter(|o| o.get("id").and_then(|v| v.as_str()) == Some(outputs::ROBOT_IMAGE))
            .count();
        assert_eq!(frames, 2);
    }
}
