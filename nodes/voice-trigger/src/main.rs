//! `voice-trigger`: a dora node that turns a spoken keyword (PocketSphinx keyword spotting on a
//! microphone or an audio file) or a typed line into a `trigger` (gaze2act_messages::Trigger:
//! keyword, target slot, wall-clock stamp).
//!
//! See README.md for the configuration (`configs/voice-trigger.yml`) and how to tune keywords.

mod config;
mod keyboard;
mod sources;

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{self, TryRecvError};
use std::time::{Duration, Instant};

use anyhow::Context as _;
use dora_node_api::Event;
use dora_node_api::dora_core::config::DataId;
use gaze2act_messages::{Message as _, Trigger};
use gaze2act_node_env::events::{Next, next_in_arrival_order};

use crate::config::TriggerConfig;
use crate::sources::SourceEvent;

const TRIGGER: &str = "trigger";
/// How often the loop looks at the source between dora events.
const POLL: Duration = Duration::from_millis(20);
/// After the source finished, stay up this long so dora delivers the last trigger.
const LINGER: Duration = Duration::from_millis(500);

fn main() -> anyhow::Result<()> {
    gaze2act_node_env::init_logging();
    let config = TriggerConfig::from_env()?;
    let (mut node, mut events) = gaze2act_node_env::init_node()?;
    let output = DataId::from(TRIGGER.to_owned());

    let (tx, rx) = mpsc::channel();
    let stop = Arc::new(AtomicBool::new(false));
    // Not joined at the end: a keyboard thread may sit in a blocking read (a FIFO without a
    // writer), which only the process exit ends.
    let _source =
        sources::spawn(&config, tx, stop.clone()).context("cannot start the source thread")?;
    tracing::info!(source = ?config.source, keywords = ?config.keywords, "voice-trigger started");

    let mut sent = 0u64;
    let mut finished_at: Option<Instant> = None;
    let result = loop {
        match next_in_arrival_order(&mut events, Some(POLL)) {
            Next::Event(Event::Stop(_)) | Next::Ended => {
                tracing::info!("stop requested");
                break Ok(());
            }
            Next::Event(Event::Input { id, .. }) => {
                tracing::warn!(input = %id, "voice-trigger takes no inputs; ignoring");
            }
            Next::Event(other) => tracing::debug!(event = ?other, "ignoring event"),
            Next::TimedOut => {}
        }
        match drain(&rx, &mut node, &output, &mut sent) {
            Ok(true) => {}
            Ok(false) => {
                finished_at.get_or_insert_with(Instant::now);
            }
            Err(e) => break Err(e),
        }
        if finished_at.is_some_and(|t| t.elapsed() >= LINGER) {
            tracing::info!("source finished");
            break Ok(());
        }
    };
    stop.store(true, Ordering::Relaxed);
    tracing::info!(triggers_sent = sent, "voice-trigger stopped");
    result
}

/// Handles what the source reported; `Ok(false)` once it has said it finished. A source thread
/// that ended without saying so (a file source after its file, unreadable or played) leaves the
/// node up until dora stops it, as a live source would.
fn drain(
    rx: &mpsc::Receiver<SourceEvent>,
    node: &mut dora_node_api::DoraNode,
    output: &DataId,
    sent: &mut u64,
) -> anyhow::Result<bool> {
    loop {
        let event = match rx.try_recv() {
            Ok(event) => event,
            Err(TryRecvError::Empty | TryRecvError::Disconnected) => return Ok(true),
        };
        match event {
            SourceEvent::Heard {
                keyword,
                slot,
                stamp_ns,
                audio_t_s,
            } => {
                let trigger = Trigger {
                    keyword,
                    slot,
                    stamp_ns,
                };
                match trigger.encode() {
                    Ok(m) => {
                        gaze2act_node_env::send(node, output, m.parameters, m.array)?;
                        *sent += 1;
                        tracing::info!(
                            keyword = trigger.keyword,
                            slot,
                            audio_t_s,
                            stamp_ns,
                            "trigger"
                        );
                    }
                    Err(e) => tracing::error!(error = %e, "trigger not sent"),
                }
            }
            SourceEvent::Problem(text) => tracing::error!("{text}"),
            SourceEvent::Note(text) => tracing::info!("{text}"),
            SourceEvent::Detail(text) => tracing::debug!("{text}"),
            SourceEvent::Finished => return Ok(false),
            SourceEvent::Fatal(text) => anyhow::bail!("{text}"),
        }
    }
}
