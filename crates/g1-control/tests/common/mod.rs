//! Shared fakes: a robot that publishes a fixed lowstate, chunks built from closures, and a rig
//! that ticks the controller at its rate on a simulated clock.
#![allow(dead_code)]

use std::time::Duration;

use gaze2act_g1_control::{Accepted, ChunkRejected, ControlConfig, Controller, Side, Tick};
use gaze2act_messages::{ActionChunk, JointLayout};
use gaze2act_unitree::hg::LowState;

pub fn ms(v: u64) -> Duration {
    Duration::from_millis(v)
}

/// A lowstate with every arm joint at `arm_q`, the waist at `waist_q`, sealed with its CRC.
pub fn lowstate(arm_q: f32, waist_q: f32) -> LowState {
    let mut s = LowState {
        mode_pr: 1,
        mode_machine: 5,
        ..LowState::default()
    };
    for (i, m) in s.motor_state.iter_mut().enumerate() {
        m.q = match i {
            12..=14 => waist_q,
            15..=28 => arm_q,
            _ => -0.7, // legs: never commanded
        };
        m.dq = 0.01 * i as f32;
    }
    s.crc = s.compute_crc();
    s
}

/// A chunk of `groups` (each 7 joints unless given otherwise), value `f(step, group, joint)`.
pub fn chunk_with(
    groups: &[(&'static str, usize)],
    horizon: usize,
    dt: f64,
    f: impl Fn(usize, usize, usize) -> f32,
) -> ActionChunk {
    let layout = JointLayout::new(groups.iter().copied());
    let d = layout.dim();
    let mut values = Vec::with_capacity(horizon * d);
    for t in 0..horizon {
        for (g, &(_, dim)) in groups.iter().enumerate() {
            for j in 0..dim {
                values.push(f(t, g, j));
            }
        }
    }
    ActionChunk {
        layout,
        horizon,
        values,
        lower: vec![-10.0; d],
        upper: vec![10.0; d],
        dt,
        stamp_ns: 0,
    }
}

pub const ARMS: &[(&str, usize)] = &[("left_arm", 7), ("right_arm", 7)];
pub const ALL: &[(&str, usize)] = &[
    ("left_arm", 7),
    ("right_arm", 7),
    ("left_hand", 7),
    ("right_hand", 7),
];

/// Both arms held at `q` on every joint (one step).
pub fn arms_at(q: f32) -> ActionChunk {
    chunk_with(ARMS, 1, 0.05, |_, _, _| q)
}

/// Limits that every test pose (|q| ≤ 0.6 on arm joints) sits well inside; watchdogs long
/// and the ramp-in short, for tests about something else.
pub fn relaxed() -> ControlConfig {
    ControlConfig {
        ramp_in_s: 0.1,
        hold_after_ms: 60_000,
        release_after_ms: 120_000,
        ..ControlConfig::default()
    }
}

/// The controller on a simulated clock with a robot that publishes `state` before every tick.
pub struct Rig {
    pub ctl: Controller,
    pub now: Duration,
    pub state: LowState,
    /// Whether the robot is publishing.
    pub publishing: bool,
    pub period: Duration,
}

impl Rig {
    pub fn new(config: ControlConfig, state: LowState) -> Self {
        let period = config.period();
        let mut ctl = Controller::new(config).expect("valid test config");
        ctl.on_lowstate(&state, Duration::ZERO)
            .expect("valid lowstate");
        Self {
            ctl,
            now: Duration::ZERO,
            state,
            publishing: true,
            period,
        }
    }

    pub fn chunk(&mut self, chunk: &ActionChunk) -> Result<Accepted, ChunkRejected> {
        self.ctl.on_chunk(chunk, self.now)
    }

    pub fn hand(&mut self, side: Side, q: f32) {
        self.ctl
            .on_hand_pose(side, [q; 7], [0.0; 7], self.now)
            .expect("finite hand pose");
    }

    /// One tick at `now`, then the clock advances by a period.
    pub fn tick(&mut self) -> Tick {
        if self.publishing {
            self.ctl
                .on_lowstate(&self.state, self.now)
                .expect("valid lowstate");
        }
        let tick = self.ctl.tick(self.now);
        self.now += self.period;
        tick
    }

    /// Ticks for `d` (d / period ticks).
    pub fn run(&mut self, d: Duration) -> Vec<Tick> {
        let n = (d.as_nanos() / self.period.as_nanos()) as usize;
        (0..n).map(|_| self.tick()).collect()
    }

    /// Engages on `chunk` and ticks until the ramp-in is done.
    pub fn engage(&mut self, chunk: &ActionChunk) -> Vec<Tick> {
        self.chunk(chunk).expect("engaging chunk accepted");
        let ramp = Duration::from_secs_f64(self.ctl.config().ramp_in_s);
        let mut ticks = self.run(ramp);
        ticks.push(self.tick());
        ticks
    }
}

/// The commanded q of arm joint `j` of `side` in a tick's arm_sdk command.
pub fn arm_q(tick: &Tick, side: Side, j: usize) -> f32 {
    let first = match side {
        Side::Left => 15,
        Side::Right => 22,
    };
    tick.arm_sdk.as_ref().expect("an arm_sdk command").motor_cmd[first + j].q
}
