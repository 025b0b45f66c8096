//! The replayer's main loop: plan the topics, then send each message when it is due.

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use anyhow::{Context, bail};
use dora_node_api::dora_core::config::DataId;
use dora_node_api::{DoraNode, Event, EventStream};
use gaze2act_recording::{
    MESSAGE_ENCODING, RecordingError, RecordingInfo, RecordingReader, ReplaySchedule, Restamper,
    StampMap, now_ns, summarize,
};

use crate::config::{ReplayerConfig, Restamp};

/// While waiting for a message further away than this, the loop watches for `Stop`.
const STOP_POLL: Duration = Duration::from_millis(20);

/// Which recorded topic goes out on which output id.
pub fn plan(
    config: &ReplayerConfig,
    info: &RecordingInfo,
) -> anyhow::Result<BTreeMap<String, String>> {
    let available: Vec<&str> = info
        .topics
        .iter()
        .filter(|t| t.message_encoding == MESSAGE_ENCODING)
        .map(|t| t.topic.as_str())
        .collect();
    let selected: Vec<String> = match &config.topics {
        Some(topics) => {
            let unknown: Vec<&String> = topics
                .iter()
                .filter(|t| !available.contains(&t.as_str()))
                .collect();
            if !unknown.is_empty() {
                bail!(
                    "topics {unknown:?} are not in `{}`; it has {available:?}",
                    config.file.display()
                );
            }
            topics.clone()
        }
        None => available.iter().map(|t| (*t).to_owned()).collect(),
    };
    let stray: Vec<&String> = config
        .rename
        .keys()
        .filter(|k| !selected.contains(k))
        .collect();
    if !stray.is_empty() {
        bail!("`rename` names topics {stray:?} that are not replayed (replayed: {selected:?})");
    }
    Ok(selected
        .into_iter()
        .map(|t| {
            let out = config.rename.get(&t).cloned().unwrap_or_else(|| t.clone());
            (t, out)
        })
        .collect())
}

/// Replays the recording once (or forever with `loop`), then returns.
pub fn run(
    mut node: DoraNode,
    mut events: EventStream,
    config: &ReplayerConfig,
) -> anyhow::Result<()> {
    let file = config.file.display().to_string();
    let info = summarize(&config.file).with_context(|| format!("cannot replay `{file}`"))?;
    if let Some(damage) = &info.damage {
        tracing::error!(
            file,
            offset = damage.offset,
            reason = %damage.reason,
            messages = info.message_count(),
            "recording is damaged; replaying the readable part before the damage"
        );
    }
    let plan = plan(config, &info)?;
    let declared = &node.node_config().outputs;
    let missing: Vec<&String> = plan
        .values()
        .filter(|out| !declared.contains(&DataId::from((*out).clone())))
        .collect();
    if declared.is_empty() {
        // dora's testing mode (`DORA_TEST_WITH_INPUTS`) runs nodes with an empty run config.
        tracing::warn!("this node declares no outputs; sending every planned output anyway");
    } else if !missing.is_empty() {
        bail!(
            "outputs {missing:?} are not listed under this node's `outputs` in the dataflow \
             YAML (declared: {declared:?}); list them or select/rename topics to match"
        );
    }
    let outputs: BTreeMap<String, DataId> = plan
        .iter()
        .map(|(topic, out)| (topic.clone(), DataId::from(out.clone())))
        .collect();
    // One clock per session: map the recorded stamps onto the host clock of this replay.
    let stamps = match config.restamp {
        Restamp::Live => Some(
            StampMap::scan(&config.file, |t| outputs.contains_key(t))
                .with_context(|| format!("cannot read the stamps of `{file}`"))?,
        ),
        Restamp::Recorded => None,
    };
    tracing::info!(
        file,
        speed = config.speed,
        looping = config.looping,
        topics = ?plan,
        restamp = ?config.restamp,
        "replaying ({})",
        match config.restamp {
            Restamp::Live => "stamps re-stamped onto this host's clock; originals in recorded_stamp_ns",
            Restamp::Recorded => "stamps as recorded",
        }
    );

    // dora routes each output through the daemon until its startup handshake with the
    // receivers completes; messages sent in that window arrive late in a burst. Waiting
    // first keeps the recorded timing from the first message on.
    let mut stop_requested = !sleep_watching_for_stop(&mut events, config.start_delay);
    let mut schedule = ReplaySchedule::new(config.speed)?;
    let mut sent: u64 = 0;
    let started = Instant::now();
    'passes: loop {
        if stop_requested {
            break;
        }
        schedule.restart();
        // Host time at which this pass's first message was due (set when it goes out).
        let mut anchor_ns: Option<u64> = None;
        let mut sent_this_pass = 0u64;
        let reader = RecordingReader::open(&config.file)
            .with_context(|| format!("cannot replay `{file}`"))?;
        for item in reader {
            let msg = match item {
                Ok(msg) => msg,
                Err(RecordingError::Damaged { offset, reason, .. }) => {
                    // Already reported in full at startup; once more at DEBUG per pass.
                    tracing::debug!(file, offset, %reason, "end of the readable part");
                    break;
                }
                Err(e) => {
                    tracing::warn!(file, error = %e, "skipping a message");
                    continue;
                }
            };
            let Some(output) = outputs.get(&msg.topic) else {
                continue;
            };
            if wait_watching_for_stop(&mut schedule, &mut events, msg.log_time_ns) {
                tracing::info!("stop requested");
                stop_requested = true;
                break 'passes;
            }
            let late = schedule.wait_until_due(msg.log_time_ns);
            let (mut parameters, mut array) = (msg.parameters, msg.array);
            if let Some(map) = &stamps {
                let anchor = *anchor_ns.get_or_insert_with(|| {
                    let since_origin = schedule.origin().map_or(Duration::ZERO, |o| o.elapsed());
                    now_ns().saturating_sub(since_origin.as_nanos() as u64)
                });
                array = Restamper::new(map, anchor, config.speed).apply(&mut parameters, array);
            }
            gaze2act_node_env::send(&mut node, output, parameters, array)?;
            sent += 1;
            sent_this_pass += 1;
            tracing::trace!(topic = msg.topic, %output, late_us = late.as_micros() as u64, "sent");
        }
        if !config.looping {
            break;
        }
        if sent_this_pass == 0 {
            tracing::warn!(file, "nothing to replay; not looping");
            break;
        }
        tracing::debug!(sent, "loop: starting over");
    }
    // Let dora's transport deliver what is still in flight before the node (and its zenoh
    // session) is torn down; exiting at once can lose the last messages at high rates.
    if !stop_requested {
        sleep_watching_for_stop(&mut events, config.linger);
    }
    let lateness = schedule.lateness();
    tracing::info!(
        sent,
        elapsed_s = (started.elapsed().saturating_sub(config.linger)).as_secs_f64(),
        median_late_ms = lateness.median().map(|d| d.as_secs_f64() * 1e3),
        max_late_ms = lateness.max().map(|d| d.as_secs_f64() * 1e3),
        "replay finished: {lateness}"
    );
    Ok(())
}

/// Sleeps for `duration` unless dora asks to stop first; returns `false` on stop.
fn sleep_watching_for_stop(events: &mut EventStream, duration: Duration) -> bool {
    let until = Instant::now() + duration;
    while let Some(left) = until.checked_duration_since(Instant::now()) {
        match events.recv_timeout(left) {
            Some(Event::Stop(_)) => return false,
            None => {
                // No event stream any more (testing mode without events): plain sleep.
                std::thread::sleep(left);
                return true;
            }
            Some(_) => {}
        }
    }
    true
}

/// Waits out most of a long gap in short slices, returning `true` if dora asked to stop.
fn wait_watching_for_stop(
    schedule: &mut ReplaySchedule,
    events: &mut EventStream,
    log_time_ns: u64,
) -> bool {
    let due = schedule.due(log_time_ns, Instant::now());
    loop {
        let remaining = due.map_or(Duration::ZERO, |d| {
            d.saturating_duration_since(Instant::now())
        });
        let event = if remaining > STOP_POLL {
            events.recv_timeout(remaining - STOP_POLL / 2)
        } else {
            match events.try_recv() {
                Ok(event) => Some(event),
                Err(_) => return false,
            }
        };
        match event {
            Some(Event::Stop(_)) => return true,
            Some(Event::Error(e)) if e.starts_with("Timeout") => {}
            Some(Event::Error(e)) => tracing::warn!(error = %e, "dora event error"),
            Some(Event::InputClosed { .. }) | Some(Event::Input { .. }) => {}
            Some(other) => tracing::debug!(event = ?other, "ignored event"),
            None => return false,
        }
        if remaining <= STOP_POLL {
            return false;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use gaze2act_recording::TopicInfo;
    use std::path::PathBuf;

    fn info() -> RecordingInfo {
        let topic = |name: &str, enc: &str| TopicInfo {
            topic: name.to_owned(),
            message_encoding: enc.to_owned(),
            sources: vec![],
            data_types: vec![],
            count: 1,
            first_log_time_ns: 0,
            last_log_time_ns: 0,
        };
        RecordingInfo {
            path: PathBuf::from("r.mcap"),
            file_bytes: 0,
            complete: true,
            damage: None,
            topics: vec![
                topic("gaze", MESSAGE_ENCODING),
                topic("image", MESSAGE_ENCODING),
                topic("image/foxglove", "protobuf"),
            ],
        }
    }

    fn config(topics: Option<Vec<&str>>, rename: &[(&str, &str)]) -> ReplayerConfig {
        ReplayerConfig {
            file: PathBuf::from("r.mcap"),
            speed: 1.0,
            looping: false,
            linger: Duration::ZERO,
            start_delay: Duration::ZERO,
            topics: topics.map(|t| t.into_iter().map(str::to_owned).collect()),
            restamp: Restamp::Live,
            rename: rename
                .iter()
                .map(|(a, b)| ((*a).to_owned(), (*b).to_owned()))
                .collect(),
        }
    }

    #[test]
    fn default_is_every_dora_topic_under_its_own_name() -> anyhow::Result<()> {
        let p = plan(&config(None, &[]), &info())?;
        assert_eq!(p.len(), 2);
        assert_eq!(p.get("image").map(String::as_str), Some("image"));
        Ok(())
    }

    #[test]
    fn selection_and_rename() -> anyhow::Result<()> {
        let p = plan(
            &config(Some(vec!["image"]), &[("image", "robot_image")]),
            &info(),
        )?;
        assert_eq!(
            p,
            BTreeMap::from([("image".to_owned(), "robot_image".to_owned())])
        );
        Ok(())
    }

    #[test]
    fn unknown_topics_are_rejected_with_the_available_ones() {
        let err = plan(&config(Some(vec!["depth"]), &[]), &info()).err();
        let text = err.map(|e| e.to_string()).unwrap_or_default();
        assert!(text.contains("depth") && text.contains("gaze"), "{text}");
        assert!(plan(&config(Some(vec!["gaze"]), &[("image", "x")]), &info()).is_err());
        assert!(plan(&config(Some(vec!["image/foxglove"]), &[]), &info()).is_err());
    }
}
