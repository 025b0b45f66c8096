//! `g1-actuator`: the last stage. Action chunks in (`action_chunk`), Unitree DDS commands out
//! (`rt/arm_sdk`, `rt/dex3/{left,right}/cmd`), the measured joints back (`robot_state`).
//!
//! The control loop runs on its own thread at the command rate
//! ([`gaze2act_g1_actuator::control_loop`]); this thread only moves dora messages to and from
//! it, so a slow daemon never delays a command. On `Stop` (or when every input has closed) the
//! arms ramp out before the node exits.
//!
//! Env: `CONFIG` (default `configs/g1-actuator.yml`), and overrides of its keys: `DOMAIN`,
//! `NETWORK_INTERFACE`, `DRY_RUN`.

use std::path::PathBuf;
use std::sync::mpsc;
use std::time::Duration;

use anyhow::Context as _;
use dora_node_api::Event;
use dora_node_api::dora_core::config::DataId;
use gaze2act_g1_actuator::{ActuatorConfig, Command, Link, Update, control_loop};
use gaze2act_messages::{ActionChunk, Message as _};
use gaze2act_node_env::events::{Next, next_in_arrival_order};

const ACTION_CHUNK: &str = "action_chunk";
const ROBOT_STATE: &str = "robot_state";

fn config() -> anyhow::Result<ActuatorConfig> {
    use gaze2act_node_env::{parse, parse_bool, var};
    let path = PathBuf::from(var("CONFIG").unwrap_or_else(|| "configs/g1-actuator.yml".into()));
    let mut config = ActuatorConfig::load(&path)?;
    if let Some(v) = var("DOMAIN") {
        config.dds.domain = parse("DOMAIN", &v)?;
    }
    if let Some(v) = var("NETWORK_INTERFACE") {
        config.dds.network_interface = Some(v);
    }
    if let Some(v) = var("DRY_RUN") {
        config.dry_run = parse_bool("DRY_RUN", &v)?;
    }
    Ok(config)
}

/// What became of the chunks so far, sent with every `robot_state` (metadata
/// `chunks_accepted`, `chunks_rejected`, and `last_rejection` once one was refused) so that a
/// recording shows whether the robot took the policy's actions.
#[derive(Debug, Default)]
struct ChunkCounts {
    accepted: u64,
    rejected: u64,
    last_rejection: Option<String>,
}

impl ChunkCounts {
    fn annotate(&self, parameters: &mut dora_node_api::MetadataParameters) {
        use dora_node_api::Parameter;
        let int = |v: u64| Parameter::Integer(i64::try_from(v).unwrap_or(i64::MAX));
        parameters.insert("chunks_accepted".into(), int(self.accepted));
        parameters.insert("chunks_rejected".into(), int(self.rejected));
        if let Some(reason) = &self.last_rejection {
            parameters.insert("last_rejection".into(), Parameter::String(reason.clone()));
        }
    }
}

fn main() -> anyhow::Result<()> {
    gaze2act_node_env::init_logging();
    let config = config()?;
    let (mut node, mut events) = gaze2act_node_env::init_node()?;
    let link = Link::open(&config.dds, config.dry_run)?;
    tracing::info!(
        domain = config.dds.domain,
        interface = config.dds.network_interface.as_deref().unwrap_or("(all)"),
        dry_run = config.dry_run,
        rate_hz = config.control.rate_hz,
        "g1-actuator ready: waiting for rt/lowstate and action chunks"
    );

    let (commands, inbox) = mpsc::channel();
    let (updates, outbox) = mpsc::channel();
    let loop_config = config.clone();
    let control = std::thread::Builder::new()
        .name("g1-control".into())
        .spawn(move || {
            control_loop(&loop_config, link, inbox, |u| {
                let _ = updates.send(u);
            })
        })
        .context("cannot start the control thread")?;

    let output = DataId::from(ROBOT_STATE.to_owned());
    let publishes_state = node
        .node_config()
        .outputs
        .iter()
        .any(|o| o.as_str() == ROBOT_STATE);
    let mut stopping = false;
    let mut chunks = ChunkCounts::default();
    loop {
        // Forward what the control loop reported.
        for update in outbox.try_iter() {
            match update {
                Update::Accepted { .. } => chunks.accepted += 1,
                Update::Rejected(reason) => {
                    chunks.rejected += 1;
                    chunks.last_rejection = Some(reason.to_string());
                }
                Update::State(state) if publishes_state => match state.encode() {
                    Ok(mut m) => {
                        chunks.annotate(&mut m.parameters);
                        gaze2act_node_env::send(&mut node, &output, m.parameters, m.array)?;
                    }
                    Err(e) => tracing::warn!(error = %e, "robot state not sent"),
                },
                _ => {}
            }
        }
        if control.is_finished() {
            break;
        }
        if stopping {
            std::thread::sleep(Duration::from_millis(10));
            continue;
        }
        match next_in_arrival_order(&mut events, Some(Duration::from_millis(10))) {
            Next::TimedOut => {}
            Next::Event(Event::Input { id, metadata, data }) if id.as_str() == ACTION_CHUNK => {
                match ActionChunk::decode(
                    ACTION_CHUNK,
                    data.as_array().as_ref(),
                    &metadata.parameters,
                ) {
                    Ok(chunk) => {
                        let _ = commands.send(Command::Chunk(chunk));
                    }
                    Err(e) => tracing::warn!(error = %e, "action chunk dropped"),
                }
            }
            Next::Event(Event::Input { id, .. }) => {
                tracing::warn!(input = %id, "ignoring unexpected input");
            }
            Next::Event(Event::Stop(_)) | Next::Ended => {
                tracing::info!("stopping: ramping the arms out");
                let _ = commands.send(Command::Stop);
                stopping = true;
            }
            Next::Event(Event::InputClosed { id }) => {
                tracing::info!(input = %id, "input closed");
            }
            Next::Event(other) => tracing::debug!(event = ?other, "ignoring event"),
        }
    }
    let report = control
        .join()
        .map_err(|_| anyhow::anyhow!("the control thread panicked"))??;
    tracing::info!(
        ticks = report.ticks,
        sent = report.messages_sent,
        send_errors = report.send_errors,
        lowstates = report.lowstates,
        lowstates_rejected = report.lowstates_rejected,
        chunks_accepted = report.chunks_accepted,
        chunks_rejected = report.chunks_rejected,
        overruns = report.overruns,
        "g1-actuator stopped"
    );
    Ok(())
}
