//! The event loop: keep the latest frame, state and instruction; on each `tick`, when a frame
//! newer than the last one asked about and a state from the same moment are there, ask the
//! server and send its chunk.

use anyhow::Context;
use arrow::array::{Array, StringArray};
use dora_node_api::dora_core::config::DataId;
use dora_node_api::{DoraNode, Event, EventStream};
use gaze2act_groot_client::g1::{self, ChunkInfo};
use gaze2act_groot_client::{GrootClient, GrootError};
use gaze2act_messages::{Image, JointLayout, Message, RobotState};
use gaze2act_node_env::events::{Next, next_in_arrival_order};

use crate::config::NodeConfig;

pub const PROMPTED_IMAGE: &str = "prompted_image";
pub const ROBOT_STATE: &str = "robot_state";
pub const INSTRUCTION: &str = "instruction";
pub const TICK: &str = "tick";
pub const ACTION_CHUNK: &str = "action_chunk";

/// Runs until `Stop` or the end of the event stream; bad input and a server that is down are
/// logged, and the node keeps going.
pub fn run(mut node: DoraNode, mut events: EventStream, config: &NodeConfig) -> anyhow::Result<()> {
    let output = DataId::from(ACTION_CHUNK.to_owned());
    let mut client = GrootClient::new(config.client.clone())?;
    let layout = JointLayout::g1_arms_and_hands();
    let mut instruction = config.instruction.clone();
    let (mut frame, mut state): (Option<Image>, Option<RobotState>) = (None, None);
    let mut last_asked: Option<(u64, u64)> = None;
    let (mut sent, mut failed, mut skipped) = (0u64, 0u64, 0u64);
    tracing::info!(
        endpoint = client.endpoint(),
        instruction,
        "groot-client ready"
    );
    loop {
        let event = match next_in_arrival_order(&mut events, None) {
            Next::Event(event) => event,
            Next::TimedOut => continue,
            Next::Ended => break,
        };
        match event {
            Event::Input { id, metadata, data } => {
                let (array, params) = (data.as_array().as_ref(), &metadata.parameters);
                match id.as_str() {
                    PROMPTED_IMAGE => match Image::decode(PROMPTED_IMAGE, array, params) {
                        Ok(f) => frame = Some(f),
                        Err(e) => tracing::warn!(error = %e, "frame dropped"),
                    },
                    ROBOT_STATE => match RobotState::decode(ROBOT_STATE, array, params) {
                        Ok(s) => state = Some(s),
                        Err(e) => tracing::warn!(error = %e, "robot state dropped"),
                    },
                    INSTRUCTION => match text(array) {
                        Some(t) => {
                            tracing::info!(instruction = t, "new instruction");
                            instruction = t;
                        }
                        None => tracing::warn!("instruction dropped: expected one UTF-8 string"),
                    },
                    TICK => {
                        let (Some(f), Some(s)) = (&frame, &state) else {
                            skipped += 1;
                            if skipped.is_power_of_two() {
                                tracing::warn!(
                                    have_frame = frame.is_some(),
                                    have_state = state.is_some(),
                                    "no observation yet: need both `prompted_image` and `robot_state`"
                                );
                            }
                            continue;
                        };
                        let key = (f.seq, f.stamp_ns);
                        if last_asked == Some(key) {
                            continue; // nothing new to ask about
                        }
                        let skew = f.stamp_ns.abs_diff(s.stamp_ns);
                        if skew > config.max_skew.as_nanos() as u64 {
                            skipped += 1;
                            tracing::warn!(
                                skew_ms = skew as f64 / 1e6,
                                "frame and robot state are not from one moment (MAX_SKEW_MS): waiting"
                            );
                            continue;
                        }
                        last_asked = Some(key);
                        match ask(&mut client, f, s, &layout, &instruction, config) {
                            Ok(chunk) => {
                                let message =
                                    chunk.encode().context("encoding the action chunk")?;
                                gaze2act_node_env::send(
                                    &mut node,
                                    &output,
                                    message.parameters,
                                    message.array,
                                )?;
                                sent += 1;
                            }
                            Err(e) => {
                                failed += 1;
                                tracing::warn!(seq = f.seq, "no chunk for this frame: {e}");
                            }
                        }
                    }
                    other => tracing::warn!(input = other, "ignoring unexpected input"),
                }
            }
            // Without new frames there is nothing more to ask about (the timer never closes).
            Event::InputClosed { id } if id.as_str() == PROMPTED_IMAGE => {
                tracing::info!("`prompted_image` closed: stopping");
                break;
            }
            Event::InputClosed { id } => tracing::debug!(input = %id, "input closed"),
            Event::Stop(_) => break,
            Event::Error(e) => tracing::warn!(error = %e, "dora event error"),
            other => tracing::debug!(event = ?other, "ignoring event"),
        }
    }
    tracing::info!(sent, failed, skipped, "groot-client finished");
    Ok(())
}

/// One `get_action` round trip, the reply as a chunk stamped with the frame's time.
fn ask(
    client: &mut GrootClient,
    frame: &Image,
    state: &RobotState,
    layout: &JointLayout,
    instruction: &str,
    config: &NodeConfig,
) -> Result<gaze2act_messages::ActionChunk, GrootError> {
    let observation = g1::observation(frame, state, layout, instruction)?;
    let reply = client.get_action(observation)?;
    let d = layout.dim();
    let info = ChunkInfo {
        layout: layout.clone(),
        lower: vec![-config.joint_limit; d],
        upper: vec![config.joint_limit; d],
        dt: config.dt,
        stamp_ns: frame.stamp_ns,
    };
    g1::action_chunk(&reply, &info)
}

/// The single string of a `Utf8` array.
fn text(array: &dyn Array) -> Option<String> {
    let strings = array.as_any().downcast_ref::<StringArray>()?;
    (strings.len() == 1 && strings.is_valid(0)).then(|| strings.value(0).to_owned())
}
