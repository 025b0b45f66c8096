//! [`Dex3StandIn`]: a **stand-in** for a Dex3-1 hand. Unitree's G1 MJCF has no hands, so nothing
//! here is hand physics: each of the 7 motors is a first-order position servo toward the last
//! valid `HandCmd` target, clamped to the Dex3 joint limits. It gives the actuator's Dex3 path a
//! peer that answers `rt/dex3/{left,right}/cmd` with plausible `…/state`, nothing more (no
//! contact, no load, no gains: `kp`/`kd`/`tau` of the command are ignored).

use gaze2act_g1_control::{G1_LIMITS, Group};
use gaze2act_unitree::hg::{DEX3_MOTORS, HandCmd, HandState, MotorState, dex3_mode};

/// Which hand.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HandSide {
    Left,
    Right,
}

/// Dex3-1 joint limits [lower, upper] (rad) in motor order (thumb 0–2, middle 0–1, index 0–1):
/// the actuator's own table (`gaze2act_g1_control::G1_LIMITS`, from Unitree's with-hand URDF),
/// so that the stand-in and the controller agree on where a hand can go.
pub fn dex3_limits(side: HandSide) -> [[f64; 2]; DEX3_MOTORS] {
    let group = match side {
        HandSide::Left => Group::LeftHand,
        HandSide::Right => Group::RightHand,
    };
    group.joint_names().map(|name| {
        G1_LIMITS
            .iter()
            .find(|(joint, _, _)| *joint == name)
            .map_or([0.0, 0.0], |&(_, lo, hi)| [f64::from(lo), f64::from(hi)])
    })
}

/// Why a hand command was dropped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum HandRejection {
    #[error("{0} motors, expected 7")]
    MotorCount(usize),
    #[error("non-finite target")]
    NonFinite,
}

/// One simulated Dex3 hand (see the module docs: a stand-in).
#[derive(Debug, Clone)]
pub struct Dex3StandIn {
    side: HandSide,
    time_constant_s: f64,
    q: [f64; DEX3_MOTORS],
    dq: [f64; DEX3_MOTORS],
    target: [f64; DEX3_MOTORS],
    rejected: u64,
    accepted: u64,
}

impl Dex3StandIn {
    /// At rest at the position closest to 0 inside the limits.
    pub fn new(side: HandSide, time_constant_s: f64) -> Self {
        let rest = dex3_limits(side).map(|[lo, hi]| 0.0f64.clamp(lo, hi));
        Self {
            side,
            time_constant_s,
            q: rest,
            dq: [0.0; DEX3_MOTORS],
            target: rest,
            rejected: 0,
            accepted: 0,
        }
    }

    pub fn side(&self) -> HandSide {
        self.side
    }

    pub fn limits(&self) -> [[f64; 2]; DEX3_MOTORS] {
        dex3_limits(self.side)
    }

    /// Takes a command: its 7 `q` become the (clamped) targets; a rejected one is counted.
    pub fn on_cmd(&mut self, cmd: &HandCmd) -> Result<(), HandRejection> {
        let result = if cmd.motor_cmd.len() != DEX3_MOTORS {
            Err(HandRejection::MotorCount(cmd.motor_cmd.len()))
        } else if cmd.motor_cmd.iter().any(|m| !m.q.is_finite()) {
            Err(HandRejection::NonFinite)
        } else {
            Ok(())
        };
        match result {
            Ok(()) => {
                let limits = self.limits();
                for (i, m) in cmd.motor_cmd.iter().enumerate() {
                    self.target[i] = f64::from(m.q).clamp(limits[i][0], limits[i][1]);
                }
                self.accepted += 1;
            }
            Err(_) => self.rejected += 1,
        }
        result
    }

    /// Advances `dt_s`: `q += (target − q)·(1 − e^(−dt/τ))` (exact for a first-order lag).
    pub fn step(&mut self, dt_s: f64) {
        if dt_s <= 0.0 {
            return;
        }
        let alpha = 1.0 - (-dt_s / self.time_constant_s).exp();
        for i in 0..DEX3_MOTORS {
            let delta = (self.target[i] - self.q[i]) * alpha;
            self.q[i] += delta;
            self.dq[i] = delta / dt_s;
        }
    }

    pub fn positions(&self) -> [f64; DEX3_MOTORS] {
        self.q
    }

    pub fn velocities(&self) -> [f64; DEX3_MOTORS] {
        self.dq
    }

    pub fn targets(&self) -> [f64; DEX3_MOTORS] {
        self.target
    }

    /// Commands dropped and taken so far.
    pub fn counts(&self) -> (u64, u64) {
        (self.rejected, self.accepted)
    }

    /// The hand's `HandState_`: 7 motor states (`mode` = motor id), no pressure pads, zero IMU.
    pub fn state(&self) -> HandState {
        let motor_state = (0..DEX3_MOTORS)
            .map(|i| MotorState {
                mode: dex3_mode(i as u8, 0, false),
                q: self.q[i] as f32,
                dq: self.dq[i] as f32,
                ..MotorState::default()
            })
            .collect();
        HandState {
            motor_state,
            press_sensor_state: Vec::new(),
            ..HandState::default()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use gaze2act_unitree::hg::MotorCmd;

    fn cmd(q: [f32; DEX3_MOTORS]) -> HandCmd {
        HandCmd {
            motor_cmd: q
                .iter()
                .map(|&q| MotorCmd {
                    q,
                    ..MotorCmd::default()
                })
                .collect(),
            reserve: [0; 4],
        }
    }

    #[test]
    fn converges_to_the_clamped_target() {
        let mut hand = Dex3StandIn::new(HandSide::Right, 0.05);
        hand.on_cmd(&cmd([0.5, 2.0, -0.5, 1.0, 3.0, -1.0, 0.2]))
            .expect("valid");
        let expected = [0.5, 0.7243, -0.5, 1.0, 1.7453, 0.0, 0.2];
        // One time constant: 63 % of the way.
        for _ in 0..25 {
            hand.step(0.002);
        }
        let frac = hand.positions()[0] / 0.5;
        assert!((frac - (1.0 - (-1.0f64).exp())).abs() < 1e-6, "{frac}");
        for _ in 0..475 {
            hand.step(0.002);
        }
        for (q, e) in hand.positions().iter().zip(expected) {
            assert!(
                (q - e).abs() < 1e-3,
                "{:?} vs {expected:?}",
                hand.positions()
            );
        }
        let limits = hand.limits();
        assert!(
            hand.positions()
                .iter()
                .zip(limits)
                .all(|(q, [lo, hi])| (lo..=hi).contains(q))
        );
    }

    #[test]
    fn bad_commands_are_dropped() {
        let mut hand = Dex3StandIn::new(HandSide::Left, 0.05);
        let mut short = cmd([0.1; DEX3_MOTORS]);
        short.motor_cmd.pop();
        assert_eq!(hand.on_cmd(&short), Err(HandRejection::MotorCount(6)));
        let mut nan = cmd([0.1; DEX3_MOTORS]);
        nan.motor_cmd[3].q = f32::NAN;
        assert_eq!(hand.on_cmd(&nan), Err(HandRejection::NonFinite));
        assert_eq!(hand.counts(), (2, 0));
        assert_eq!(
            hand.targets(),
            Dex3StandIn::new(HandSide::Left, 0.05).targets()
        );
        assert_eq!(hand.state().motor_state.len(), DEX3_MOTORS);
    }
}
