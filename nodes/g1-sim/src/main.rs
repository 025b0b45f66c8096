//! `g1-sim` as a dora node: [`g1_sim::run_loop`] with the `robot_state` output, stopping on
//! dora's `Stop` (see README.md).

use std::path::PathBuf;

use anyhow::Context as _;
use dora_node_api::dora_core::config::DataId;
use dora_node_api::{DoraNode, Event, EventStream, StopCause, TryRecvError};
use g1_sim::G1SimConfig;

/// Default config when `CONFIG` is not set.
const DEFAULT_CONFIG: &str = "configs/g1-sim.yml";
/// The dora output with the arm and hand joints.
const ROBOT_STATE: &str = "robot_state";
/// Optional input: the commanding node's output (e.g. `g1-actuator/robot_state`). Its data is
/// ignored; when it closes (that node finished), dora stops g1-sim, so that a graph replaying a
/// recording ends by itself.
const ACTUATOR_STATE: &str = "actuator_state";

fn main() -> anyhow::Result<()> {
    gaze2act_node_env::init_logging();
    let path = PathBuf::from(
        gaze2act_node_env::var("CONFIG").unwrap_or_else(|| DEFAULT_CONFIG.to_owned()),
    );
    let config = G1SimConfig::from_yaml_file(&path)
        .with_context(|| format!("g1-sim config {} (set CONFIG=<path>)", path.display()))?;
    let (node, events) = gaze2act_node_env::init_node()?;
    run(node, events, &config)
}

fn run(mut node: DoraNode, mut events: EventStream, config: &G1SimConfig) -> anyhow::Result<()> {
    let output = DataId::from(ROBOT_STATE.to_owned());
    let send_state = node.node_config().outputs.contains(&output);
    if !send_state {
        tracing::info!("`robot_state` is not declared as an output; not sending it");
    }
    let should_stop = || poll_stop(&mut events);
    let on_state = |state: &g1_sim::SimRobotState| {
        if !send_state {
            return Ok(());
        }
        let encoded = state.encode().context("cannot encode robot_state")?;
        gaze2act_node_env::send(&mut node, &output, encoded.parameters, encoded.array)
    };
    let stats = g1_sim::run_loop(config, should_stop, on_state)?;
    tracing::info!(
        ticks = stats.ticks,
        lowstate_hz = stats.ticks as f64 / stats.wall_s.max(1e-9),
        "g1-sim finished"
    );
    Ok(())
}

/// Takes the queued dora events without blocking: true on `Stop` or a closed stream. Inputs
/// (an optional `tick`, or anything else) are ignored.
fn poll_stop(events: &mut EventStream) -> bool {
    loop {
        match events.try_recv() {
            Ok(Event::Stop(cause)) => {
                match cause {
                    StopCause::AllInputsClosed => tracing::info!("all inputs closed"),
                    _ => tracing::info!("stop requested"),
                }
                return true;
            }
            Ok(Event::Input { id, .. }) if matches!(id.as_str(), "tick" | ACTUATOR_STATE) => {}
            Ok(Event::Input { id, .. }) => tracing::warn!(input = %id, "ignoring unexpected input"),
            Ok(other) => tracing::debug!(event = ?other, "ignoring event"),
            Err(TryRecvError::Empty) => return false,
            Err(TryRecvError::Closed) => return true,
        }
    }
}
