//! The event loop of a policy stage: the local `policy` node and the remote `groot-client` are
//! interchangeable in the dataflow because both run this loop and differ only in how they turn
//! an observation into an action chunk ([`ChunkSource`]).
//!
//! Inputs: `prompted_image`, `robot_state`, optional `targets` and `instruction`, and `tick` (a
//! timer: the chunk rate). On each tick, when a frame and a robot state from one moment are
//! there and something changed since the last chunk (a newer frame, or new targets), the
//! source is asked and its chunk goes out on `action_chunk`. Targets are used as soon as they
//! arrive: a re-triggered slot steers the very next chunk. Bad input is logged and dropped; the
//! loop stops when `prompted_image` closes or dora says stop.

use std::time::Duration;

use anyhow::Context;
use dora_node_api::dora_core::config::DataId;
use dora_node_api::{DoraNode, Event, EventStream, Parameter};
use gaze2act_messages::clock::{describe_stamp, now_ns};
use gaze2act_messages::{ActionChunk, Image, Message, RobotState, Targets};

use crate::Throttle;
use crate::events::{Next, next_in_arrival_order};

/// Frame and state stamps further apart than this cannot come from one session's clock: a
/// pipeline lags by a few seconds at worst, a mixed-up clock by hours or years.
pub const CLOCK_MISMATCH: Duration = Duration::from_secs(60);
/// How often a stage that keeps waiting says so again.
pub const WAITING_LOG_EVERY: Duration = Duration::from_secs(10);

pub const PROMPTED_IMAGE: &str = "prompted_image";
pub const ROBOT_STATE: &str = "robot_state";
pub const TARGETS: &str = "targets";
pub const INSTRUCTION: &str = "instruction";
pub const TICK: &str = "tick";
pub const ACTION_CHUNK: &str = "action_chunk";

/// What a chunk is computed from.
pub struct Observed<'a> {
    pub frame: &'a Image,
    pub state: &'a RobotState,
    /// The latest targets, when any arrived.
    pub targets: Option<&'a Targets>,
    pub instruction: &'a str,
}

/// Turns an observation into an action chunk (stamped with the frame's time).
pub trait ChunkSource {
    /// A name for the logs.
    fn name(&self) -> &str;
    fn chunk(&mut self, observed: &Observed<'_>) -> anyhow::Result<ActionChunk>;
}

/// Settings every policy stage shares.
#[derive(Debug, Clone)]
pub struct LoopConfig {
    /// The instruction until an `instruction` input replaces it.
    pub instruction: String,
    /// Frame and state stamps further apart than this are not one observation.
    pub max_skew: Duration,
}

/// The `env:` settings both policy stages take: `INSTRUCTION` (default "pick up the object"),
/// `DT` (seconds between a chunk's steps, 1/30), `JOINT_LIMIT` (the ± range in radians a chunk
/// declares when nothing better is known, π) and `MAX_SKEW_MS` (200).
#[derive(Debug, Clone)]
pub struct StageEnv {
    pub policy_loop: LoopConfig,
    pub dt: f64,
    pub joint_limit: f32,
}

impl StageEnv {
    pub fn from_lookup(get: &impl Fn(&str) -> Option<String>) -> anyhow::Result<Self> {
        let num = |name: &str, default: f64| -> anyhow::Result<f64> {
            let v = get(name).map_or(Ok(default), |v| crate::parse(name, &v))?;
            if !(v.is_finite() && v > 0.0) {
                anyhow::bail!("env {name}={v} must be a positive number");
            }
            Ok(v)
        };
        Ok(Self {
            policy_loop: LoopConfig {
                instruction: get("INSTRUCTION").unwrap_or_else(|| "pick up the object".into()),
                max_skew: Duration::from_secs_f64(num("MAX_SKEW_MS", 200.0)? / 1e3),
            },
            dt: num("DT", 1.0 / 30.0)?,
            joint_limit: num("JOINT_LIMIT", std::f64::consts::PI)? as f32,
        })
    }
}

/// Runs until `Stop`, the end of the event stream, or `prompted_image` closing.
pub fn run(
    mut node: DoraNode,
    mut events: EventStream,
    config: &LoopConfig,
    source: &mut dyn ChunkSource,
) -> anyhow::Result<()> {
    let output = DataId::from(ACTION_CHUNK.to_owned());
    let mut instruction = config.instruction.clone();
    let mut frame: Option<Image> = None;
    let mut states = StateHistory::default();
    let mut targets: Option<Targets> = None;
    // Bumped on every accepted `targets` message, so that new targets alone ask again.
    let mut targets_version = 0u64;
    let mut last_asked: Option<(u64, u64, u64)> = None;
    let (mut sent, mut failed, mut skipped) = (0u64, 0u64, 0u64);
    let mut waiting_log = Throttle::new(WAITING_LOG_EVERY);
    let mut skew_log = Throttle::new(WAITING_LOG_EVERY);
    let mut clocks_reported = false;
    tracing::info!(
        source = source.name(),
        instruction,
        max_skew_ms = config.max_skew.as_secs_f64() * 1e3,
        "policy stage ready: waiting for `prompted_image` and `robot_state` (a chunk per `tick` \
         once both are from one moment)"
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
                        Ok(s) => states.push(s),
                        Err(e) => tracing::warn!(error = %e, "robot state dropped"),
                    },
                    TARGETS => match Targets::decode(TARGETS, array, params) {
                        Ok(t) => {
                            targets = Some(t);
                            targets_version += 1;
                        }
                        Err(e) => tracing::warn!(error = %e, "targets dropped"),
                    },
                    INSTRUCTION => match gaze2act_messages::instruction_text(array) {
                        Some(t) => {
                            tracing::info!(instruction = t, "new instruction");
                            instruction = t.to_owned();
                        }
                        None => tracing::warn!("instruction dropped: expected one UTF-8 string"),
                    },
                    TICK => {
                        let (Some(f), Some(s)) = (
                            &frame,
                            frame.as_ref().and_then(|f| states.nearest(f.stamp_ns)),
                        ) else {
                            skipped += 1;
                            if let Some(ticks) = waiting_log.ready() {
                                tracing::info!(
                                    have_frame = frame.is_some(),
                                    have_state = !states.is_empty(),
                                    ticks_waited = ticks,
                                    "waiting for an observation: need both `prompted_image` and \
                                     `robot_state`"
                                );
                            }
                            continue;
                        };
                        let key = (f.seq, f.stamp_ns, targets_version);
                        if last_asked == Some(key) {
                            continue; // nothing new to ask about
                        }
                        let skew = f.stamp_ns.abs_diff(s.stamp_ns);
                        if skew > CLOCK_MISMATCH.as_nanos() as u64 {
                            skipped += 1;
                            if !clocks_reported {
                                clocks_reported = true;
                                tracing::error!("{}", clock_mismatch(f, s));
                            } else if let Some(ticks) = skew_log.ready() {
                                tracing::warn!(
                                    skew_s = skew as f64 * 1e-9,
                                    ticks_skipped = ticks,
                                    "still no chunk: `prompted_image` and `robot_state` are on \
                                     different clocks (see the error above)"
                                );
                            }
                            continue;
                        }
                        if skew > config.max_skew.as_nanos() as u64 {
                            skipped += 1;
                            if let Some(ticks) = skew_log.ready() {
                                tracing::warn!(
                                    skew_ms = skew as f64 / 1e6,
                                    max_skew_ms = config.max_skew.as_secs_f64() * 1e3,
                                    ticks_skipped = ticks,
                                    "frame and robot state are not from one moment \
                                     (MAX_SKEW_MS): waiting"
                                );
                            }
                            continue;
                        }
                        last_asked = Some(key);
                        let observed = Observed {
                            frame: f,
                            state: s,
                            targets: targets.as_ref(),
                            instruction: &instruction,
                        };
                        match source.chunk(&observed) {
                            Ok(chunk) => {
                                let mut message =
                                    chunk.encode().context("encoding the action chunk")?;
                                if let Some(t) = &targets {
                                    // Which targets steered this chunk (for logs and tests).
                                    message.parameters.insert(
                                        "targets_stamp_ns".into(),
                                        Parameter::Integer(t.stamp_ns as i64),
                                    );
                                }
                                crate::send(&mut node, &output, message.parameters, message.array)?;
                                sent += 1;
                            }
                            Err(e) => {
                                failed += 1;
                                tracing::warn!(seq = f.seq, "no chunk for this frame: {e:#}");
                            }
                        }
                    }
                    other => tracing::warn!(input = other, "ignoring unexpected input"),
                }
            }
            // Without new frames there is nothing more to compute (the timer never closes).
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
    tracing::info!(
        source = source.name(),
        sent,
        failed,
        skipped,
        "policy stage finished"
    );
    Ok(())
}

/// The robot states of the last [`StateHistory::SPAN`]: a frame is paired with the state
/// stamped nearest to it, not merely the latest one, so that the time a frame spends in the
/// perception stages does not count as skew.
#[derive(Debug, Default)]
struct StateHistory {
    states: std::collections::VecDeque<RobotState>,
}

impl StateHistory {
    const SPAN_NS: u64 = 3_000_000_000;
    const MAX: usize = 512;

    fn push(&mut self, state: RobotState) {
        let newest = state.stamp_ns;
        self.states.push_back(state);
        while self.states.len() > Self::MAX
            || self
                .states
                .front()
                .is_some_and(|s| newest.saturating_sub(s.stamp_ns) > Self::SPAN_NS)
        {
            self.states.pop_front();
        }
    }

    fn is_empty(&self) -> bool {
        self.states.is_empty()
    }

    fn nearest(&self, stamp_ns: u64) -> Option<&RobotState> {
        self.states
            .iter()
            .min_by_key(|s| s.stamp_ns.abs_diff(stamp_ns))
    }
}

/// The one error a policy stage gives when its frame and robot state cannot be from one
/// session: both stamps, which clock each looks like, and what to change.
fn clock_mismatch(frame: &Image, state: &RobotState) -> String {
    let now = now_ns();
    format!(
        "`prompted_image` and `robot_state` are on different clocks: no chunk can be computed. \
         The frame (seq {}) is stamped {} ns — {}; the robot state {} ns — {}. Every stamp of a \
         session must be the host's UNIX time (docs/ARCHITECTURE.md, one clock per session): \
         replay recordings with the replayer's `RESTAMP: live` (its default), and give device or \
         simulator nodes host-clock stamps (aria-capture `CLOCK: host`).",
        frame.seq,
        frame.stamp_ns,
        describe_stamp(frame.stamp_ns, now),
        state.stamp_ns,
        describe_stamp(state.stamp_ns, now),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use gaze2act_messages::JointLayout;

    fn state(stamp_ns: u64) -> RobotState {
        RobotState {
            layout: JointLayout::g1_arms_and_hands(),
            positions: vec![0.0; 28],
            velocities: vec![0.0; 28],
            stamp_ns,
        }
    }

    #[test]
    fn a_frame_pairs_with_the_state_stamped_nearest_to_it() {
        let mut h = StateHistory::default();
        assert!(h.nearest(5).is_none());
        for ms in [0u64, 20, 40, 60] {
            h.push(state(ms * 1_000_000));
        }
        // A frame stamped at 25 ms that spent 40 ms in perception: the state of 20 ms, not 60.
        assert_eq!(h.nearest(25_000_000).map(|s| s.stamp_ns), Some(20_000_000));
        // Older than the span: forgotten.
        h.push(state(StateHistory::SPAN_NS + 50_000_000));
        assert_eq!(h.states.front().map(|s| s.stamp_ns), Some(60_000_000));
    }

    #[test]
    fn the_clock_error_names_both_clocks_and_the_fix() {
        let now = now_ns();
        let frame = Image::from_rgb8(2, 1, vec![0; 6], "robot_camera", 4_200_000_000, 42);
        let text = clock_mismatch(&frame, &state(now));
        assert!(text.contains("4.2 s: not UNIX time"), "{text}");
        assert!(text.contains("behind this host's clock"), "{text}");
        assert!(
            text.contains("RESTAMP: live") && text.contains("seq 42"),
            "{text}"
        );
    }
}
