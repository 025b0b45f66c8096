//! The mask tracker's event loop.

use std::time::Instant;

use anyhow::Context;
use dora_node_api::dora_core::config::DataId;
use dora_node_api::{DoraNode, Event, EventStream};
use gaze2act_messages::{Image, Message, Targets, Trigger};
use gaze2act_node_env::events::{Next, next_in_arrival_order};
use gaze2act_perception::MaskTracker;

use crate::config::NodeConfig;
use crate::tracking::Tracking;

pub const ROBOT_IMAGE: &str = "robot_image";
pub const TARGETS: &str = "targets";
pub const TRIGGER: &str = "trigger";
pub const TRACKED_TARGETS: &str = "tracked_targets";

/// Runs until `Stop` or the end of the event stream; bad input is logged and dropped.
pub fn run(mut node: DoraNode, mut events: EventStream, config: &NodeConfig) -> anyhow::Result<()> {
    let tracker =
        MaskTracker::new(config.tracker.clone()).context("cannot build the mask tracker")?;
    let sync = node
        .node_config()
        .inputs
        .keys()
        .any(|id| id.as_str() == TRIGGER);
    let mut tracking = Tracking::new(config.tracking.clone(), tracker, sync);
    let output = DataId::from(TRACKED_TARGETS.to_owned());
    tracing::info!(
        config = ?config.config_path,
        sync,
        tracking = ?config.tracking,
        "mask-tracker ready"
    );
    let started = Instant::now();
    loop {
        let timeout = tracking
            .deadline()
            .map(|d| d.saturating_duration_since(Instant::now()));
        let event = match next_in_arrival_order(&mut events, timeout) {
            Next::Event(event) => event,
            Next::TimedOut => {
                let out = tracking.on_timeout(Instant::now());
                send_all(&mut node, &output, out)?;
                continue;
            }
            Next::Ended => break,
        };
        let out = match event {
            Event::Input { id, metadata, data } => {
                let (array, params) = (data.as_array().as_ref(), &metadata.parameters);
                match id.as_str() {
                    ROBOT_IMAGE => match Image::decode(ROBOT_IMAGE, array, params) {
                        Ok(frame) => tracking.on_frame(frame),
                        Err(e) => {
                            tracing::warn!(error = %e, "robot frame dropped");
                            Vec::new()
                        }
                    },
                    TARGETS => match Targets::decode(TARGETS, array, params) {
                        Ok(targets) => tracking.on_targets(&targets, Instant::now()),
                        Err(e) => {
                            tracing::warn!(error = %e, "targets dropped");
                            Vec::new()
                        }
                    },
                    TRIGGER => {
                        match Trigger::decode(TRIGGER, array, params) {
                            Ok(trigger) => tracking.on_trigger(trigger, Instant::now()),
                            Err(e) => tracing::warn!(error = %e, "trigger dropped"),
                        }
                        Vec::new()
                    }
                    other => {
                        tracing::warn!(input = other, "ignoring unexpected input");
                        Vec::new()
                    }
                }
            }
            Event::InputClosed { id } if id.as_str() == TARGETS => {
                tracing::debug!("targets input closed: no more groundings to wait for");
                tracking.flush(Instant::now())
            }
            Event::InputClosed { id } => {
                tracing::debug!(input = %id, "input closed");
                Vec::new()
            }
            Event::Stop(_) => break,
            Event::Error(e) => {
                tracing::warn!(error = %e, "dora event error");
                Vec::new()
            }
            other => {
                tracing::debug!(event = ?other, "ignoring event");
                Vec::new()
            }
        };
        send_all(&mut node, &output, out)?;
    }
    // Frames still waiting for a grounding when the stream ends are tracked with what is known
    // rather than dropped (dora may stop a node before its upstream's inputs close).
    let held = tracking.held_frames();
    if held > 0 {
        tracing::warn!(
            held,
            "stopping with frames still waiting for a grounding: flushing them"
        );
        let out = tracking.flush(Instant::now());
        if let Err(e) = send_all(&mut node, &output, out) {
            tracing::warn!("could not send the flushed frames while stopping: {e:#}");
        }
    }
    tracing::info!(
        counts = ?tracking.counts,
        elapsed_s = started.elapsed().as_secs_f64(),
        "mask-tracker finished"
    );
    Ok(())
}

fn send_all(node: &mut DoraNode, output: &DataId, messages: Vec<Targets>) -> anyhow::Result<()> {
    for targets in messages {
        let message = match targets.encode() {
            Ok(m) => m,
            Err(e) => {
                tracing::warn!(frame_seq = ?targets.frame_seq, "cannot encode tracked targets: {e}");
                continue;
            }
        };
        gaze2act_node_env::send(node, output, message.parameters, message.array)?;
    }
    Ok(())
}
