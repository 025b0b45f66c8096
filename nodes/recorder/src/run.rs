//! The recorder's event loop.

use std::collections::{BTreeMap, BTreeSet, HashSet};
use std::time::{Duration, Instant, UNIX_EPOCH};

use anyhow::Context;
use dora_node_api::{DoraNode, Event, EventStream};
use gaze2act_recording::{FoxgloveOutcome, MessageRecord, RecordingError, now_ns};

use crate::config::RecorderConfig;

/// After the last input closed, messages still queued (or still in flight on dora's direct
/// path) keep arriving; the recorder stops once none came for this long.
const CLOSE_GRACE: Duration = Duration::from_millis(500);

/// Records every input until `Stop`, the end of the event stream, or all inputs closed (and
/// then [`CLOSE_GRACE`] without a message, so the queued ones are drained); then finishes
/// the file. Bad input never stops it: a payload that cannot be stored is
/// logged and dropped. Only a failing file (disk full, I/O error) is fatal.
pub fn run(node: DoraNode, mut events: EventStream, config: &RecorderConfig) -> anyhow::Result<()> {
    // Input id -> `node/output` it is mapped to.
    let sources: BTreeMap<String, String> = node
        .node_config()
        .inputs
        .iter()
        .map(|(id, input)| (id.to_string(), input.mapping.to_string()))
        .collect();
    let mut open: BTreeSet<String> = sources.keys().cloned().collect();
    let mut writer = config
        .writer
        .clone()
        .create(&config.output)
        .with_context(|| format!("cannot start recording to `{}`", config.output.display()))?;
    tracing::info!(path = %config.output.display(), inputs = ?sources, "recording");

    let mut foxglove_warned: HashSet<String> = HashSet::new();
    let mut dropped: u64 = 0;
    let wake_every = config.flush_interval / 4;
    let mut all_closed_at: Option<Instant> = None;
    let mut last_input = Instant::now();
    loop {
        if let Some(closed) = all_closed_at
            && closed.max(last_input).elapsed() >= CLOSE_GRACE
        {
            tracing::info!("all inputs closed");
            break;
        }
        let Some(event) = events.recv_timeout(wake_every.min(CLOSE_GRACE / 2)) else {
            tracing::debug!("event stream ended");
            break;
        };
        match event {
            Event::Input { id, metadata, data } => {
                let log_time_ns = now_ns();
                last_input = Instant::now();
                let publish_time_ns = metadata
                    .timestamp()
                    .get_time()
                    .to_system_time()
                    .duration_since(UNIX_EPOCH)
                    .map_or(0, |d| u64::try_from(d.as_nanos()).unwrap_or(u64::MAX));
                let topic = id.as_str();
                let record = MessageRecord {
                    topic,
                    source: sources.get(topic).map_or("", String::as_str),
                    log_time_ns,
                    publish_time_ns,
                    parameters: &metadata.parameters,
                    array: data.as_array().as_ref(),
                };
                match writer.write(&record) {
                    Ok(FoxgloveOutcome::Skipped(reason)) => {
                        if foxglove_warned.insert(topic.to_owned()) {
                            tracing::warn!(
                                topic,
                                %reason,
                                "image does not decode: recorded on its dora channel, Foxglove \
                                 copy skipped (further skips on this topic logged at TRACE)"
                            );
                        } else {
                            tracing::trace!(topic, %reason, "Foxglove copy skipped");
                        }
                    }
                    Ok(_) => {}
                    Err(
                        e @ (RecordingError::EncodePayload { .. }
                        | RecordingError::EncodeParameters { .. }),
                    ) => {
                        dropped += 1;
                        tracing::error!(topic, error = %e, "message dropped");
                    }
                    Err(e) => {
                        return Err(e).with_context(|| {
                            format!("recording to `{}` failed", config.output.display())
                        });
                    }
                }
            }
            Event::InputClosed { id } => {
                tracing::debug!(input = %id, "input closed");
                if open.remove(id.as_str()) && open.is_empty() {
                    tracing::debug!("all inputs closed; draining");
                    all_closed_at = Some(Instant::now());
                }
            }
            Event::Stop(cause) => {
                tracing::debug!(?cause, "stop");
                break;
            }
            Event::Error(e) if e.starts_with("Timeout") => {}
            Event::Error(e) => tracing::warn!(error = %e, "dora event error"),
            other => tracing::debug!(event = ?other, "ignored event"),
        }
        writer
            .flush_if_due()
            .with_context(|| format!("flushing `{}` failed", config.output.display()))?;
    }
    let path = writer.path().to_owned();
    let stats = writer
        .finish()
        .with_context(|| format!("finishing `{}` failed", path.display()))?;
    tracing::info!(
        path = %path.display(),
        messages = stats.messages,
        foxglove_messages = stats.foxglove_messages,
        dropped,
        bytes = stats.bytes,
        "recording finished"
    );
    Ok(())
}
