//! The prompt renderer's event loop: buffer frames, draw on each one when its targets arrive.

use std::collections::BTreeMap;

use dora_node_api::dora_core::config::DataId;
use dora_node_api::{DoraNode, Event, EventStream};
use gaze2act_messages::{Image, Message, Targets};
use gaze2act_node_env::events::{Next, next_in_arrival_order};

use crate::config::NodeConfig;
use crate::pairing::Pairing;
use crate::render::render;

pub const ROBOT_IMAGE: &str = "robot_image";
pub const TARGETS: &str = "targets";
pub const PROMPTED_IMAGE: &str = "prompted_image";

/// Runs until `Stop` or the end of the event stream; bad input is logged and dropped.
pub fn run(mut node: DoraNode, mut events: EventStream, config: &NodeConfig) -> anyhow::Result<()> {
    let output = DataId::from(PROMPTED_IMAGE.to_owned());
    let mut pairing = Pairing::new(config.frame_buffer);
    // Per slot: how many frames its mask did not fit (warned the first time, then every 100th).
    let mut wrong_size: BTreeMap<u8, u64> = BTreeMap::new();
    let (mut prompted, mut unchanged, mut failed) = (0u64, 0u64, 0u64);
    tracing::info!(
        config = ?config.config_path,
        mode = %config.prompt.mode,
        encoding = ?config.encoding,
        frame_buffer = config.frame_buffer,
        "prompt-renderer ready"
    );
    loop {
        let event = match next_in_arrival_order(&mut events, None) {
            Next::Event(event) => event,
            Next::TimedOut => continue,
            Next::Ended => break,
        };
        let pair = match event {
            Event::Input { id, metadata, data } => {
                let (array, params) = (data.as_array().as_ref(), &metadata.parameters);
                match id.as_str() {
                    ROBOT_IMAGE => match Image::decode(ROBOT_IMAGE, array, params) {
                        Ok(frame) => pairing.push_frame(frame),
                        Err(e) => {
                            tracing::warn!(error = %e, "robot frame dropped");
                            None
                        }
                    },
                    TARGETS => match Targets::decode(TARGETS, array, params) {
                        Ok(targets) => pairing.push_targets(targets),
                        Err(e) => {
                            tracing::warn!(error = %e, "targets dropped");
                            None
                        }
                    },
                    other => {
                        tracing::warn!(input = other, "ignoring unexpected input");
                        None
                    }
                }
            }
            Event::InputClosed { id } => {
                tracing::debug!(input = %id, "input closed");
                None
            }
            Event::Stop(_) => break,
            Event::Error(e) => {
                tracing::warn!(error = %e, "dora event error");
                None
            }
            other => {
                tracing::debug!(event = ?other, "ignoring event");
                None
            }
        };
        let Some((frame, targets)) = pair else {
            continue;
        };
        let rendered = match render(
            &frame,
            &targets,
            &config.prompt,
            config.encoding,
            config.jpeg_quality,
        ) {
            Ok(r) => r,
            Err(e) => {
                failed += 1;
                tracing::warn!(seq = frame.seq, "frame dropped: {e:#}");
                continue;
            }
        };
        for (slot, size) in &rendered.wrong_size {
            let n = wrong_size.entry(*slot).or_default();
            if n.is_multiple_of(100) {
                tracing::warn!(
                    slot,
                    mask = ?size,
                    frame = ?(frame.width, frame.height),
                    seq = frame.seq,
                    times = *n + 1,
                    "target mask does not fit the frame: not drawn"
                );
            }
            *n += 1;
        }
        if rendered.drawn.is_empty() {
            unchanged += 1;
        } else {
            prompted += 1;
        }
        tracing::trace!(
            seq = frame.seq,
            drawn = ?rendered.drawn,
            pixels = rendered.stats.as_ref().map(|s| s.pixels_written()),
            "prompted frame"
        );
        let message = match rendered.image.encode() {
            Ok(m) => m,
            Err(e) => {
                failed += 1;
                tracing::warn!(seq = frame.seq, "cannot encode the prompted frame: {e}");
                continue;
            }
        };
        gaze2act_node_env::send(&mut node, &output, message.parameters, message.array)?;
    }
    tracing::info!(
        prompted,
        unchanged,
        failed,
        unpaired_frames = pairing.unpaired_frames,
        unpaired_targets = pairing.unpaired_targets,
        still_waiting = pairing.waiting(),
        "prompt-renderer finished"
    );
    Ok(())
}
