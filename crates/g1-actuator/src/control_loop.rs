//! The actuator's control loop: one thread, absolute deadlines at the command rate.
//!
//! Each tick: drain the robot's state into the controller, take the chunks and stop requests
//! that arrived, tick the controller, write its commands. Chunks come over a channel so that
//! whoever feeds them (the dora event loop, a file player) never delays a tick.

use std::sync::mpsc::{Receiver, TryRecvError};
use std::time::{Duration, Instant};

use gaze2act_g1_control::{ChunkRejected, ControlEvent, Controller, Phase, Side, Tick, Ticker};
use gaze2act_messages::{ActionChunk, RobotState};

use crate::{ActuatorConfig, Link};

/// What the loop is asked to do.
#[derive(Debug, Clone)]
pub enum Command {
    Chunk(ActionChunk),
    /// Ramp out, then return once idle. A closed channel means the same.
    Stop,
}

/// What the loop tells its owner, as it happens.
#[derive(Debug, Clone)]
pub enum Update {
    /// The measured joints, at `robot_state_hz`.
    State(RobotState),
    Event(ControlEvent),
    /// The controller took a chunk (stamped `stamp_ns`): it is tracked from now on.
    Accepted {
        stamp_ns: u64,
    },
    /// A chunk the controller refused, and why (the previous target is held).
    Rejected(ChunkRejected),
    /// The command a dry run would have sent, at about 2 Hz (every tick at `debug` level).
    DryRun {
        phase: Phase,
        weight: f32,
        arm_q: Vec<f32>,
    },
}

/// Counters of a finished run.
#[derive(Debug, Clone, Default)]
pub struct LoopReport {
    pub ticks: u64,
    /// Wake-up times since the loop started (for [`gaze2act_g1_control::PeriodStats`]); kept
    /// for the first `MAX_WAKES` ticks.
    pub wakes: Vec<Duration>,
    /// Deadlines skipped because a tick ran past the next one.
    pub overruns: u64,
    pub messages_sent: u64,
    pub send_errors: u64,
    pub lowstates: u64,
    pub lowstates_rejected: u64,
    pub hand_states_rejected: u64,
    pub chunks_accepted: u64,
    pub chunks_rejected: u64,
}

/// Ten minutes at 500 Hz.
const MAX_WAKES: usize = 300_000;
/// A rejected input is logged at most this often per kind (they can arrive at 500 Hz).
const LOG_EVERY: Duration = Duration::from_secs(2);

/// Runs until a [`Command::Stop`] (or a closed channel) has ramped the arms out. Errors writing
/// to DDS are counted and logged, not fatal: the watchdog on the robot side and ours handle a
/// link that stays down.
pub fn run(
    config: &ActuatorConfig,
    mut link: Link,
    commands: Receiver<Command>,
    mut on_update: impl FnMut(Update),
) -> Result<LoopReport, gaze2act_g1_control::ConfigError> {
    let mut controller = Controller::new(config.control.clone())?;
    let period = config.control.period();
    let state_every = Duration::from_secs_f64(1.0 / config.robot_state_hz);
    let mut ticker = Ticker::new(period);
    let epoch = ticker.start();
    let mut report = LoopReport::default();
    let mut stopping = false;
    let mut next_state = Duration::ZERO;
    let mut next_dry_log = Duration::ZERO;
    let mut last_logged: [Option<Instant>; 4] = [None; 4];
    let mut throttled = |kind: usize, message: &dyn Fn() -> String| {
        let now = Instant::now();
        if last_logged[kind].is_none_or(|t| now - t >= LOG_EVERY) {
            last_logged[kind] = Some(now);
            tracing::warn!("{}", message());
        }
    };

    loop {
        let woke = ticker.wait_next();
        let now = woke - epoch;
        report.ticks += 1;
        if report.wakes.len() < MAX_WAKES {
            report.wakes.push(now);
        }

        let received = link.receive();
        for sample in received.lowstate {
            report.lowstates += 1;
            let result = sample
                .map_err(|e| e.to_string())
                .and_then(|s| controller.on_lowstate(&s, now).map_err(|e| e.to_string()));
            if let Err(e) = result {
                report.lowstates_rejected += 1;
                throttled(0, &|| format!("dropped a rt/lowstate sample: {e}"));
            }
        }
        for side in Side::BOTH {
            for sample in &received.hands[side.index()] {
                let result = sample.as_ref().map_err(|e| e.to_string()).and_then(|s| {
                    let (q, dq) = hand_pose(s).ok_or_else(|| {
                        format!("{} motor states, expected 7", s.motor_state.len())
                    })?;
                    controller
                        .on_hand_pose(side, q, dq, now)
                        .map_err(|e| e.to_string())
                });
                if let Err(e) = result {
                    report.hand_states_rejected += 1;
                    throttled(1, &|| format!("dropped a {side} Dex3 state: {e}"));
                }
            }
        }

        loop {
            match commands.try_recv() {
                Ok(Command::Chunk(chunk)) if !stopping => match controller.on_chunk(&chunk, now) {
                    Ok(_) => {
                        report.chunks_accepted += 1;
                        on_update(Update::Accepted {
                            stamp_ns: chunk.stamp_ns,
                        });
                    }
                    Err(e) => {
                        report.chunks_rejected += 1;
                        throttled(2, &|| format!("rejected an action chunk: {e}"));
                        on_update(Update::Rejected(e));
                    }
                },
                Ok(Command::Chunk(_)) => {}
                Ok(Command::Stop) | Err(TryRecvError::Disconnected) => {
                    if !stopping {
                        stopping = true;
                        controller.stop(now);
                    }
                    break;
                }
                Err(TryRecvError::Empty) => break,
            }
        }

        let tick = controller.tick(now);
        for event in &tick.events {
            match event {
                // Chunks slower than `hold_after_ms` (a replay at the recording's pace) flap
                // between holding and resuming: said at most every LOG_EVERY.
                ControlEvent::Holding { .. } => throttled(3, &|| event.to_string()),
                ControlEvent::Resumed => tracing::debug!("{event}"),
                _ if event.is_warning() => tracing::warn!("{event}"),
                _ => tracing::info!("{event}"),
            }
            on_update(Update::Event(*event));
        }
        if link.is_dry_run() {
            log_dry_run(&tick, now >= next_dry_log, &mut on_update);
            if now >= next_dry_log {
                next_dry_log = now + Duration::from_millis(500);
            }
        }
        match link.send(&tick) {
            Ok(n) => report.messages_sent += n as u64,
            Err(e) => {
                report.send_errors += 1;
                throttled(2, &|| e.to_string());
            }
        }
        if now >= next_state {
            next_state = now + state_every;
            let stamp_ns = gaze2act_messages::clock::now_ns();
            if let Some(state) = controller.robot_state(stamp_ns) {
                on_update(Update::State(state));
            }
        }
        if stopping && tick.phase == Phase::Idle {
            break;
        }
    }
    report.overruns = ticker.overruns();
    Ok(report)
}

/// A Dex3 state's first 7 motors as a pose.
fn hand_pose(s: &gaze2act_unitree::hg::HandState) -> Option<([f32; 7], [f32; 7])> {
    let motors = s.motor_state.get(..7)?;
    Some((
        std::array::from_fn(|i| motors[i].q),
        std::array::from_fn(|i| motors[i].dq),
    ))
}

fn log_dry_run(tick: &Tick, summary: bool, on_update: &mut impl FnMut(Update)) {
    let Some(cmd) = &tick.arm_sdk else { return };
    let arm_q: Vec<f32> = cmd.motor_cmd[15..29].iter().map(|m| m.q).collect();
    tracing::debug!(phase = ?tick.phase, weight = tick.weight, ?arm_q, "dry run: would send rt/arm_sdk");
    if summary {
        tracing::info!(phase = ?tick.phase, weight = tick.weight, ?arm_q, "dry run: would send rt/arm_sdk");
        on_update(Update::DryRun {
            phase: tick.phase,
            weight: tick.weight,
            arm_q,
        });
    }
}
