//! The node's real-time loop: Unitree DDS in, physics to the wall clock, Unitree DDS out — and a
//! callback for the dora `robot_state`, so that the loop runs in tests without dora.

use std::time::{Duration, Instant};

use anyhow::Context as _;
use gaze2act_unitree::dds::{Channels, Publisher, Subscriber, topics};
use gaze2act_unitree::hg::{HandCmd, HandState, LowCmd, LowState};

use crate::config::G1SimConfig;
use crate::hands::HandSide;
use crate::sim::{G1Sim, SimRobotState};

/// The deadline is slept to within this much, then spun to.
const SPIN: Duration = Duration::from_micros(200);
/// At most this many physics steps per tick; beyond it the simulation falls behind the wall
/// clock (counted) rather than spiralling.
const MAX_STEPS_PER_TICK: usize = 50;
/// Late ticks beyond this many periods are skipped rather than run back to back.
const MAX_BACKLOG_TICKS: u64 = 5;
/// How often the counters are logged.
const LOG_EVERY: Duration = Duration::from_secs(5);

/// What the loop did, returned when it stops.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct LoopStats {
    /// Loop periods run (one `rt/lowstate` each).
    pub ticks: u64,
    /// Deadlines skipped because the loop was more than 5 periods late.
    pub missed_ticks: u64,
    pub physics_steps: u64,
    /// Simulated time dropped because the physics could not keep up, s.
    pub lag_dropped_s: f64,
    pub hand_states: u64,
    pub robot_states: u64,
    /// DDS samples that did not decode.
    pub undecodable: u64,
    pub write_errors: u64,
    /// Wall time from the first to the last tick, s.
    pub wall_s: f64,
    /// Mean and longest work per tick (commands, physics, publishing), s.
    pub work_mean_s: f64,
    pub work_max_s: f64,
}

/// The DDS side: the robot's readers and writers on the configured domain and interface.
struct DdsLink {
    arm_sdk: Subscriber<LowCmd>,
    lowcmd: Subscriber<LowCmd>,
    hand_cmd: [Subscriber<HandCmd>; 2],
    lowstate: Publisher<LowState>,
    hand_state: [Publisher<HandState>; 2],
    // Last, so that the readers and writers go before their participant.
    _channels: Channels,
}

impl DdsLink {
    fn open(config: &G1SimConfig) -> anyhow::Result<Self> {
        let channels =
            Channels::new(config.domain, Some(&config.network_interface)).with_context(|| {
                format!(
                    "g1-sim: DDS on domain {} over `{}` (set `network_interface` in the g1-sim \
                     config)",
                    config.domain, config.network_interface
                )
            })?;
        Ok(Self {
            arm_sdk: channels.subscriber(topics::ARM_SDK)?,
            lowcmd: channels.subscriber(topics::LOW_CMD)?,
            hand_cmd: [
                channels.subscriber(topics::DEX3_LEFT_CMD)?,
                channels.subscriber(topics::DEX3_RIGHT_CMD)?,
            ],
            lowstate: channels.publisher(topics::LOW_STATE)?,
            hand_state: [
                channels.publisher(topics::DEX3_LEFT_STATE)?,
                channels.publisher(topics::DEX3_RIGHT_STATE)?,
            ],
            _channels: channels,
        })
    }

    /// Hands every sample that arrived to the simulation; returns how many did not decode.
    fn drain(&mut self, sim: &mut G1Sim) -> u64 {
        let mut undecodable = 0;
        for sample in self.arm_sdk.take() {
            match sample {
                Ok(cmd) => {
                    if let Err(why) = sim.on_arm_sdk(&cmd) {
                        tracing::trace!(%why, "rt/arm_sdk dropped");
                    }
                }
                Err(_) => undecodable += 1,
            }
        }
        for sample in self.lowcmd.take() {
            match sample {
                Ok(cmd) => {
                    if let Err(why) = sim.on_lowcmd(&cmd) {
                        tracing::trace!(%why, "rt/lowcmd dropped");
                    }
                }
                Err(_) => undecodable += 1,
            }
        }
        for (side, reader) in [HandSide::Left, HandSide::Right]
            .into_iter()
            .zip(&mut self.hand_cmd)
        {
            for sample in reader.take() {
                match sample {
                    Ok(cmd) => {
                        if let Err(why) = sim.on_hand_cmd(side, &cmd) {
                            tracing::trace!(?side, %why, "Dex3 command dropped");
                        }
                    }
                    Err(_) => undecodable += 1,
                }
            }
        }
        undecodable
    }
}

/// Runs the robot until `should_stop` says so (asked once per tick): every `1 / lowstate_hz`
/// on an absolute schedule (no drift) it takes the commands that arrived, steps the physics to
/// the wall clock (one step per model timestep), publishes `rt/lowstate`, and at their own rates
/// `rt/dex3/{left,right}/state` and `on_robot_state`. An error from `on_robot_state` stops it.
pub fn run_loop(
    config: &G1SimConfig,
    mut should_stop: impl FnMut() -> bool,
    mut on_robot_state: impl FnMut(&SimRobotState) -> anyhow::Result<()>,
) -> anyhow::Result<LoopStats> {
    let mut sim = G1Sim::load(config)?;
    let mut dds = DdsLink::open(config)?;
    let period = Duration::from_secs_f64(1.0 / config.lowstate_hz);
    let hand_period = Duration::from_secs_f64(1.0 / config.hand_state_hz);
    let state_period = Duration::from_secs_f64(1.0 / config.robot_state_hz);
    let dt = sim.timestep();
    tracing::info!(
        model = %sim.physics().model_path().display(),
        domain = config.domain,
        interface = %config.network_interface,
        lowstate_hz = config.lowstate_hz,
        timestep_s = dt,
        "g1-sim running"
    );

    let mut stats = LoopStats::default();
    let start = Instant::now();
    let mut tick_index: u64 = 0;
    let mut next_hand = start;
    let mut next_state = start;
    let mut next_log = start + LOG_EVERY;
    let mut logged = Counters::default();
    loop {
        let deadline = start + period.mul_f64(tick_index as f64);
        wait_until(deadline);
        if should_stop() {
            break;
        }
        let now = Instant::now();
        stats.undecodable += dds.drain(&mut sim);

        // Physics to the wall clock, less what was dropped when it could not keep up.
        let wall = now.duration_since(start).as_secs_f64() - stats.lag_dropped_s;
        let mut steps = 0;
        while sim.time() + 0.5 * dt <= wall && steps < MAX_STEPS_PER_TICK {
            sim.step();
            steps += 1;
        }
        stats.physics_steps += steps as u64;
        let behind = wall - sim.time();
        if behind > dt * MAX_STEPS_PER_TICK as f64 {
            stats.lag_dropped_s += behind;
            tracing::warn!(
                behind_s = behind,
                "physics cannot keep up with the wall clock; dropping the backlog"
            );
        }

        let tick_ms = now.duration_since(start).as_millis() as u32;
        if dds.lowstate.write(sim.low_state(tick_ms)).is_err() {
            stats.write_errors += 1;
        }
        stats.ticks += 1;
        if now >= next_hand {
            for (side, writer) in [HandSide::Left, HandSide::Right]
                .into_iter()
                .zip(&dds.hand_state)
            {
                if writer.write(sim.hand_state(side)).is_err() {
                    stats.write_errors += 1;
                }
            }
            stats.hand_states += 1;
            next_hand = next_on_grid(next_hand, hand_period, now);
        }
        if now >= next_state {
            on_robot_state(&sim.sim_robot_state())?;
            stats.robot_states += 1;
            next_state = next_on_grid(next_state, state_period, now);
        }
        if now >= next_log {
            let counters = Counters::of(&sim, &stats);
            counters.log(&logged);
            logged = counters;
            next_log += LOG_EVERY;
        }

        let work = now.elapsed().as_secs_f64();
        stats.work_max_s = stats.work_max_s.max(work);
        stats.work_mean_s += work;

        // The next deadline on the grid: a late one runs at once (the rate holds through
        // jitter); more than MAX_BACKLOG_TICKS behind, the passed ones are skipped (missed).
        tick_index += 1;
        let behind_ticks = (Instant::now().duration_since(start).as_secs_f64()
            / period.as_secs_f64())
        .floor() as u64;
        if behind_ticks > tick_index + MAX_BACKLOG_TICKS {
            stats.missed_ticks += behind_ticks + 1 - tick_index;
            tick_index = behind_ticks + 1;
        }
    }
    stats.wall_s = start.elapsed().as_secs_f64();
    stats.work_mean_s /= stats.ticks.max(1) as f64;
    Counters::of(&sim, &stats).log(&logged);
    tracing::info!(?stats, "g1-sim stopped");
    Ok(stats)
}

/// `last + k·period` for the smallest k ≥ 1 that is after `now`.
fn next_on_grid(last: Instant, period: Duration, now: Instant) -> Instant {
    let mut next = last + period;
    while next <= now {
        next += period;
    }
    next
}

/// Sleeps to just before `deadline`, then spins to it.
fn wait_until(deadline: Instant) {
    let now = Instant::now();
    if deadline > now + SPIN {
        std::thread::sleep(deadline - now - SPIN);
    }
    while Instant::now() < deadline {
        std::hint::spin_loop();
    }
}

/// The counters that are logged.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct Counters {
    arm_sdk_ok: u64,
    lowcmd_ok: u64,
    arm_sdk_bad_crc: u64,
    arm_sdk_non_finite: u64,
    lowcmd_bad_crc: u64,
    lowcmd_non_finite: u64,
    hand_ok: u64,
    hand_dropped: u64,
    physics_rejected: u64,
    undecodable: u64,
    missed_ticks: u64,
    write_errors: u64,
}

impl Counters {
    fn of(sim: &G1Sim, stats: &LoopStats) -> Self {
        let drops = sim.controller().drops();
        let (arm_sdk_ok, lowcmd_ok) = sim.controller().accepted();
        let (left_dropped, left_ok) = sim.hand(HandSide::Left).counts();
        let (right_dropped, right_ok) = sim.hand(HandSide::Right).counts();
        Self {
            arm_sdk_ok,
            lowcmd_ok,
            arm_sdk_bad_crc: drops.arm_sdk_bad_crc,
            arm_sdk_non_finite: drops.arm_sdk_non_finite,
            lowcmd_bad_crc: drops.lowcmd_bad_crc,
            lowcmd_non_finite: drops.lowcmd_non_finite,
            hand_ok: left_ok + right_ok,
            hand_dropped: left_dropped + right_dropped,
            physics_rejected: sim.physics().rejected_commands(),
            undecodable: stats.undecodable,
            missed_ticks: stats.missed_ticks,
            write_errors: stats.write_errors,
        }
    }

    /// Logs the totals: a warning when something was dropped since `before`.
    fn log(&self, before: &Self) {
        let dropped = |c: &Self| {
            c.arm_sdk_bad_crc
                + c.arm_sdk_non_finite
                + c.lowcmd_bad_crc
                + c.lowcmd_non_finite
                + c.hand_dropped
                + c.physics_rejected
                + c.undecodable
        };
        if dropped(self) > dropped(before) {
            tracing::warn!(counters = ?self, "g1-sim dropped commands");
        } else {
            tracing::info!(counters = ?self, "g1-sim");
        }
    }
}
