//! The controller: `Idle → RampIn → Tracking ⇄ Holding → RampOut → Idle`.
//!
//! Every input carries `now` (time since an arbitrary monotonic epoch) and nothing reads a
//! clock, so a test drives the whole state machine deterministically.
//!
//! Safety, in the order a tick applies it: the target comes from the phase (ramp blend, chunk,
//! frozen command), is clamped `limit_margin_rad` inside the joint limits, then moves at most
//! `max_velocity · period` from the previous command. The robot's own controller blends our
//! upper-body targets in by the arm_sdk weight, so engaging and releasing ramp that weight
//! rather than the robot's pose ever jumping.

use std::time::Duration;

use gaze2act_messages::{ActionChunk, JointLayout, RobotState};
use gaze2act_unitree::hg::{DEX3_MOTORS, HandCmd, LowCmd, LowState, MotorCmd, dex3_mode};

use crate::chunk::{Trajectory, lerp, validate};
use crate::config::{ControlConfig, Gains};
use crate::error::{ChunkRejected, ConfigError, HandPoseRejected, LowStateRejected};
use crate::events::{Accepted, ControlEvent, Phase, RampOutReason, Tick};
use crate::joints::{
    ARM_SDK_WEIGHT_SLOT, ArmJointKind, BODY_MOTORS, GROUP_DIM, Group, GroupJoints, Side,
    WAIST_MOTORS, arm_joint_kind,
};
use crate::limits::Limits;

/// The latest valid lowstate, as far as the controller uses it.
#[derive(Debug, Clone, Copy)]
struct Measured {
    /// Left and right arm (motors 15–21, 22–28).
    arm_q: [GroupJoints; 2],
    arm_dq: [GroupJoints; 2],
    waist_q: [f32; 3],
    mode_pr: u8,
    mode_machine: u8,
    at: Duration,
}

#[derive(Debug, Clone, Copy)]
struct HandPose {
    q: GroupJoints,
    dq: GroupJoints,
}

/// The G1 arm + Dex3 hand controller: `Idle → RampIn → Tracking ⇄ Holding → RampOut → Idle`.
///
/// Feed it `on_lowstate` (every `rt/lowstate` sample), `on_hand_pose` (every Dex3 state) and
/// `on_chunk` (every policy chunk), call `tick` at `rate_hz` and publish what it returns.
/// Each tick's target is clamped inside the joint limits and rate-limited to `max_velocity`;
/// engaging and releasing ramp the arm_sdk weight; a silent policy freezes then releases the
/// arms, and a silent robot (stale lowstate) releases them.
#[derive(Debug, Clone)]
pub struct Controller {
    config: ControlConfig,
    limits: Limits,
    /// Nominal seconds between ticks: the rate limit and the velocity feed-forward use it, not
    /// the measured gap, so a late tick never licenses a bigger step.
    period_s: f32,
    lowstate: Option<Measured>,
    hand_pose: [Option<HandPose>; 2],
    phase: Phase,
    phase_since: Duration,
    /// The weight of the last tick.
    weight: f32,
    /// The weight the current ramp-out started from.
    ramp_out_from: f32,
    last_chunk_at: Duration,
    /// Per group (`Group::ALL` order): what to follow; `None` holds the current command.
    plan: [Option<Trajectory>; 4],
    /// Per group: the pose the ramp-in blends from (measured at engage).
    engage_pose: [GroupJoints; 4],
    /// Per group: the last command, `None` for a group not commanded.
    cmd: [Option<GroupJoints>; 4],
    /// The waist pose measured at engage, held throughout, and its last command.
    waist_hold: [f32; 3],
    waist_cmd: [f32; 3],
    hand_warned: [bool; 2],
    pending: Vec<ControlEvent>,
}

impl Controller {
    /// A controller in `Idle`; fails if the config breaks a bound.
    pub fn new(config: ControlConfig) -> Result<Self, ConfigError> {
        let limits = config.validate()?;
        let period_s = (1.0 / config.rate_hz) as f32;
        Ok(Self {
            config,
            limits,
            period_s,
            lowstate: None,
            hand_pose: [None; 2],
            phase: Phase::Idle,
            phase_since: Duration::ZERO,
            weight: 0.0,
            ramp_out_from: 0.0,
            last_chunk_at: Duration::ZERO,
            plan: Default::default(),
            engage_pose: [[0.0; GROUP_DIM]; 4],
            cmd: [None; 4],
            waist_hold: [0.0; 3],
            waist_cmd: [0.0; 3],
            hand_warned: [false; 2],
            pending: Vec::new(),
        })
    }

    pub fn config(&self) -> &ControlConfig {
        &self.config
    }

    pub fn limits(&self) -> &Limits {
        &self.limits
    }

    pub fn phase(&self) -> Phase {
        self.phase
    }

    /// The arm_sdk weight of the last tick.
    pub fn weight(&self) -> f32 {
        self.weight
    }

    /// Takes a `rt/lowstate` sample. A corrupt one (CRC) or one with a non-finite body joint
    /// is refused and the previous one stays in force (and ages).
    pub fn on_lowstate(&mut self, state: &LowState, now: Duration) -> Result<(), LowStateRejected> {
        if !state.crc_ok() {
            return Err(LowStateRejected::BadCrc {
                found: state.crc,
                computed: state.compute_crc(),
            });
        }
        for (motor, m) in state.motor_state[..BODY_MOTORS].iter().enumerate() {
            for (field, value) in [("q", m.q), ("dq", m.dq)] {
                if !value.is_finite() {
                    return Err(LowStateRejected::NonFinite {
                        motor,
                        field,
                        value,
                    });
                }
            }
        }
        let arm = |g: Group, f: fn(&gaze2act_unitree::hg::MotorState) -> f32| -> GroupJoints {
            let motors = g.arm_motors().unwrap_or_default();
            motors.map(|i| f(&state.motor_state[i]))
        };
        self.lowstate = Some(Measured {
            arm_q: [arm(Group::LeftArm, |m| m.q), arm(Group::RightArm, |m| m.q)],
            arm_dq: [
                arm(Group::LeftArm, |m| m.dq),
                arm(Group::RightArm, |m| m.dq),
            ],
            waist_q: WAIST_MOTORS.map(|i| state.motor_state[i].q),
            mode_pr: state.mode_pr,
            mode_machine: state.mode_machine,
            at: now,
        });
        Ok(())
    }

    /// Takes a Dex3 hand's measured pose (the node decodes `HandState_`). A hand is commanded
    /// only once its pose is known, so that its first command is where it is.
    pub fn on_hand_pose(
        &mut self,
        side: Side,
        q: GroupJoints,
        dq: GroupJoints,
        _now: Duration,
    ) -> Result<(), HandPoseRejected> {
        if let Some((joint, &value)) = q
            .iter()
            .chain(&dq)
            .enumerate()
            .find(|(_, v)| !v.is_finite())
        {
            return Err(HandPoseRejected {
                side,
                joint: joint % GROUP_DIM,
                value,
            });
        }
        self.hand_pose[side.index()] = Some(HandPose { q, dq });
        Ok(())
    }

    /// Takes an action chunk: checked whole first (a rejected chunk changes nothing), then its
    /// step t is due at `now + t·dt`. Groups it does not carry hold their current command.
    /// From `Idle` it engages, if a lowstate fresher than `lowstate_timeout_ms` exists.
    pub fn on_chunk(
        &mut self,
        chunk: &ActionChunk,
        now: Duration,
    ) -> Result<Accepted, ChunkRejected> {
        let mut steps = validate(chunk, &self.limits, self.config.reject_beyond_rad)?;
        let engaged = match self.phase {
            Phase::RampOut => return Err(ChunkRejected::RampingOut),
            Phase::Idle => {
                self.engage(now)?;
                true
            }
            Phase::Holding => {
                self.set_phase(Phase::Tracking, now);
                self.pending.push(ControlEvent::Resumed);
                false
            }
            Phase::RampIn | Phase::Tracking => false,
        };
        let mut groups = Vec::new();
        for g in Group::ALL {
            let i = g.index();
            self.plan[i] = match steps[i].take() {
                Some(rows) => {
                    groups.push(g);
                    Some(Trajectory::new(now, chunk.dt, rows))
                }
                None => self.cmd[i].map(Trajectory::hold),
            };
        }
        self.last_chunk_at = now;
        Ok(Accepted {
            phase: self.phase,
            engaged,
            groups,
        })
    }

    /// Releases the arms: from any active phase, ramp out. Idle or already ramping out: nothing.
    pub fn stop(&mut self, now: Duration) {
        if matches!(self.phase, Phase::RampIn | Phase::Tracking | Phase::Holding) {
            self.start_ramp_out(now, RampOutReason::Stopped);
        }
    }

    /// Runs the watchdogs and produces this period's commands.
    pub fn tick(&mut self, now: Duration) -> Tick {
        self.supervise(now);
        let Some(measured) = self.lowstate.filter(|_| self.phase.is_active()) else {
            self.weight = 0.0;
            return Tick {
                arm_sdk: None,
                hands: [None, None],
                phase: self.phase,
                weight: 0.0,
                events: std::mem::take(&mut self.pending),
            };
        };
        self.engage_late_hands();

        let elapsed = now.saturating_sub(self.phase_since).as_secs_f64();
        let (alpha, weight, done) = match self.phase {
            Phase::RampIn => {
                let s = elapsed / self.config.ramp_in_s;
                let a = smoothstep(s);
                (a, a, s >= 1.0)
            }
            Phase::RampOut => {
                // Falling at the rate of a full ramp-out, from wherever the weight was.
                let span = self.config.ramp_out_s * f64::from(self.ramp_out_from);
                let s = if span > 0.0 { elapsed / span } else { 1.0 };
                let w = if s >= 1.0 {
                    0.0
                } else {
                    self.ramp_out_from * (1.0 - smoothstep(s))
                };
                (1.0, w, s >= 1.0)
            }
            Phase::Tracking | Phase::Holding | Phase::Idle => (1.0, 1.0, false),
        };

        let mut dq = [[0.0; GROUP_DIM]; 4];
        for g in Group::ALL {
            let i = g.index();
            let Some(prev) = self.cmd[i] else { continue };
            let target = self.plan[i].as_ref().map_or(prev, |t| t.at(now));
            let desired = match self.phase {
                Phase::RampIn => lerp(&self.engage_pose[i], &target, alpha),
                Phase::Tracking => target,
                Phase::Holding | Phase::RampOut | Phase::Idle => prev,
            };
            let clamped = self
                .limits
                .clamp_group(g, desired, self.config.limit_margin_rad);
            let vmax = if g.is_hand() {
                self.config.max_velocity.hand
            } else {
                self.config.max_velocity.arm
            };
            let (q, v) = self.rate_limit(&prev, &clamped, vmax);
            self.cmd[i] = Some(q);
            dq[i] = v;
        }
        let waist_target: [f32; 3] = std::array::from_fn(|j| {
            self.limits.waist[j].clamp_inside(self.waist_hold[j], self.config.limit_margin_rad)
        });
        let (waist_q, waist_dq) =
            self.rate_limit(&self.waist_cmd, &waist_target, self.config.max_velocity.arm);
        self.waist_cmd = waist_q;

        let arm_sdk = self.arm_sdk(&measured, &dq, &waist_dq, weight);
        let hands = Side::BOTH.map(|side| self.hand_cmd(side));
        self.weight = weight;
        if done {
            match self.phase {
                Phase::RampIn => {
                    self.set_phase(Phase::Tracking, now);
                    self.pending.push(ControlEvent::Tracking);
                }
                Phase::RampOut => self.release(now),
                _ => {}
            }
        }
        Tick {
            arm_sdk: Some(arm_sdk),
            hands,
            phase: self.phase,
            weight,
            events: std::mem::take(&mut self.pending),
        }
    }

    /// The measured joints in the G1 layout: both arms (lowstate motors 15–28), then the hands
    /// whose pose has arrived; `None` before the first lowstate.
    pub fn robot_state(&self, stamp_ns: u64) -> Option<RobotState> {
        let m = self.lowstate.as_ref()?;
        let mut groups = vec![
            (Group::LeftArm.name(), GROUP_DIM),
            (Group::RightArm.name(), GROUP_DIM),
        ];
        let mut positions = [m.arm_q[0], m.arm_q[1]].concat();
        let mut velocities = [m.arm_dq[0], m.arm_dq[1]].concat();
        for side in Side::BOTH {
            if let Some(pose) = &self.hand_pose[side.index()] {
                groups.push((Group::hand(side).name(), GROUP_DIM));
                positions.extend_from_slice(&pose.q);
                velocities.extend_from_slice(&pose.dq);
            }
        }
        Some(RobotState {
            layout: JointLayout::new(groups),
            positions,
            velocities,
            stamp_ns,
        })
    }

    /// Starts the ramp-in from the measured pose, or says why not.
    fn engage(&mut self, now: Duration) -> Result<(), ChunkRejected> {
        let timeout_ms = self.config.lowstate_timeout_ms;
        let m = match self.lowstate {
            None => {
                return Err(ChunkRejected::NoLowState {
                    age_ms: None,
                    timeout_ms,
                });
            }
            Some(m) => m,
        };
        let age_ms = millis(now.saturating_sub(m.at));
        if age_ms > timeout_ms {
            return Err(ChunkRejected::NoLowState {
                age_ms: Some(age_ms),
                timeout_ms,
            });
        }
        for side in Side::BOTH {
            let arm = Group::arm(side).index();
            self.engage_pose[arm] = m.arm_q[side.index()];
            self.cmd[arm] = Some(m.arm_q[side.index()]);
            let hand = Group::hand(side).index();
            let pose = self.hand_pose[side.index()].map(|p| p.q);
            self.engage_pose[hand] = pose.unwrap_or([0.0; GROUP_DIM]);
            self.cmd[hand] = pose;
        }
        self.waist_hold = m.waist_q;
        self.waist_cmd = m.waist_q;
        self.hand_warned = [false; 2];
        self.weight = 0.0;
        self.set_phase(Phase::RampIn, now);
        self.pending.push(ControlEvent::Engaged {
            hands: Side::BOTH.map(|s| self.hand_pose[s.index()].is_some()),
        });
        Ok(())
    }

    /// The lowstate and chunk watchdogs.
    fn supervise(&mut self, now: Duration) {
        if !matches!(self.phase, Phase::RampIn | Phase::Tracking | Phase::Holding) {
            return;
        }
        let age_ms = self
            .lowstate
            .map_or(u64::MAX, |m| millis(now.saturating_sub(m.at)));
        if age_ms > self.config.lowstate_timeout_ms {
            self.start_ramp_out(now, RampOutReason::LowStateStale { age_ms });
            return;
        }
        let silent_ms = millis(now.saturating_sub(self.last_chunk_at));
        if silent_ms >= self.config.release_after_ms {
            self.start_ramp_out(now, RampOutReason::Watchdog { silent_ms });
        } else if self.phase == Phase::Tracking && silent_ms >= self.config.hold_after_ms {
            self.set_phase(Phase::Holding, now);
            self.pending.push(ControlEvent::Holding { silent_ms });
        }
    }

    /// Hands whose pose arrived after engaging join from their measured pose (rate-limited,
    /// no blend weight exists for the Dex3); hands still without a pose are warned about once.
    fn engage_late_hands(&mut self) {
        if self.phase == Phase::RampOut {
            return;
        }
        for side in Side::BOTH {
            let hand = Group::hand(side).index();
            if self.cmd[hand].is_some() {
                continue;
            }
            match self.hand_pose[side.index()] {
                Some(pose) => {
                    self.engage_pose[hand] = pose.q;
                    self.cmd[hand] = Some(pose.q);
                    self.pending.push(ControlEvent::HandEngaged { side });
                }
                None if !self.hand_warned[side.index()] => {
                    self.hand_warned[side.index()] = true;
                    self.pending.push(ControlEvent::HandNotCommanded { side });
                }
                None => {}
            }
        }
    }

    fn start_ramp_out(&mut self, now: Duration, reason: RampOutReason) {
        self.ramp_out_from = self.weight;
        self.set_phase(Phase::RampOut, now);
        self.pending.push(ControlEvent::RampOut { reason });
    }

    /// After the final weight-0 command: forget everything commanded.
    fn release(&mut self, now: Duration) {
        self.set_phase(Phase::Idle, now);
        self.plan = Default::default();
        self.cmd = [None; 4];
        self.pending.push(ControlEvent::Idle);
    }

    fn set_phase(&mut self, phase: Phase, now: Duration) {
        self.phase = phase;
        self.phase_since = now;
    }

    /// Moves from `prev` towards `target` by at most `vmax · period` per joint; returns the
    /// command and its velocity feed-forward.
    fn rate_limit<const N: usize>(
        &self,
        prev: &[f32; N],
        target: &[f32; N],
        vmax: f32,
    ) -> ([f32; N], [f32; N]) {
        let step = vmax * self.period_s;
        let q: [f32; N] =
            std::array::from_fn(|j| prev[j] + (target[j] - prev[j]).clamp(-step, step));
        let dq = std::array::from_fn(|j| (q[j] - prev[j]) / self.period_s);
        (q, dq)
    }

    fn arm_sdk(
        &self,
        m: &Measured,
        dq: &[GroupJoints; 4],
        waist_dq: &[f32; 3],
        weight: f32,
    ) -> LowCmd {
        let mut cmd = LowCmd {
            mode_pr: m.mode_pr,
            mode_machine: m.mode_machine,
            ..LowCmd::default()
        };
        let g = &self.config.gains;
        for (j, &slot) in WAIST_MOTORS.iter().enumerate() {
            cmd.motor_cmd[slot] = motor(self.waist_cmd[j], waist_dq[j], g.waist);
        }
        for arm in [Group::LeftArm, Group::RightArm] {
            let (Some(q), Some(slots)) = (self.cmd[arm.index()], arm.arm_motors()) else {
                continue;
            };
            for (j, slot) in slots.into_iter().enumerate() {
                let gains = match arm_joint_kind(j) {
                    ArmJointKind::ShoulderElbow => g.shoulder_elbow,
                    ArmJointKind::Wrist => g.wrist,
                };
                cmd.motor_cmd[slot] = motor(q[j], dq[arm.index()][j], gains);
            }
        }
        cmd.motor_cmd[ARM_SDK_WEIGHT_SLOT].q = weight;
        cmd.seal();
        cmd
    }

    fn hand_cmd(&self, side: Side) -> Option<HandCmd> {
        let q = self.cmd[Group::hand(side).index()]?;
        let gains = self.config.gains.hand;
        let motor_cmd = (0..DEX3_MOTORS)
            .map(|i| MotorCmd {
                mode: dex3_mode(i as u8, 0x01, false),
                q: q[i],
                dq: 0.0,
                tau: 0.0,
                kp: gains.kp,
                kd: gains.kd,
                reserve: 0,
            })
            .collect();
        Some(HandCmd {
            motor_cmd,
            reserve: [0; 4],
        })
    }
}

/// An enabled body motor's PD target.
fn motor(q: f32, dq: f32, gains: Gains) -> MotorCmd {
    MotorCmd {
        mode: 1,
        q,
        dq,
        tau: 0.0,
        kp: gains.kp,
        kd: gains.kd,
        reserve: 0,
    }
}

/// 0→1 with zero slope at both ends, so the weight starts and stops without a jerk.
fn smoothstep(s: f64) -> f32 {
    let s = s.clamp(0.0, 1.0);
    (s * s * (3.0 - 2.0 * s)) as f32
}

fn millis(d: Duration) -> u64 {
    u64::try_from(d.as_millis()).unwrap_or(u64::MAX)
}
