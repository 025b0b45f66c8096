//! [`OnboardController`]: what the G1's own firmware does with the commands it receives, as far as
//! the actuator can tell — a model, not Unitree's code.
//!
//! - Its own controller holds a posture with fixed gains (on the real robot, the balance
//!   controller; here the base is welded, so holding the posture is all it does).
//! - `rt/arm_sdk` blends into it: weight `w = clamp(motor_cmd[29].q, 0, 1)`; for motors 12–28
//!   (waist and arms) target, velocity, gains and feed-forward torque are `lerp(own, arm_sdk, w)`.
//!   The last valid command persists when they stop, as on the robot.
//! - `rt/lowcmd` (debug mode): a valid one drives all 29 motors directly, overriding both, for
//!   `lowcmd_timeout` after it arrived.
//! - A command whose CRC fails or that has a non-finite value where it is used is dropped and
//!   counted (the real robot drops them too). The motors' `mode` byte is not modelled (as in
//!   Unitree's unitree_mujoco): every motor is always enabled.

use gaze2act_sim::{G1_MOTORS, JointCommand};
use gaze2act_unitree::hg::{LowCmd, MotorCmd};

/// First motor `rt/arm_sdk` commands (waist yaw); it commands 12..=28.
pub const ARM_SDK_FIRST_MOTOR: usize = 12;
/// The motor whose `q` carries the `rt/arm_sdk` weight (Unitree's `kNotUsedJoint`).
pub const ARM_SDK_WEIGHT_MOTOR: usize = 29;

/// Why a command was dropped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum Rejection {
    #[error("CRC mismatch")]
    BadCrc,
    #[error("non-finite value")]
    NonFinite,
}

/// Commands dropped so far, per topic and reason.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct DropCounts {
    pub arm_sdk_bad_crc: u64,
    pub arm_sdk_non_finite: u64,
    pub lowcmd_bad_crc: u64,
    pub lowcmd_non_finite: u64,
}

impl DropCounts {
    pub fn total(&self) -> u64 {
        self.arm_sdk_bad_crc
            + self.arm_sdk_non_finite
            + self.lowcmd_bad_crc
            + self.lowcmd_non_finite
    }
}

/// The robot's command arbitration: own controller, `rt/arm_sdk` blend, `rt/lowcmd` override.
#[derive(Debug, Clone)]
pub struct OnboardController {
    own: [JointCommand; G1_MOTORS],
    /// The last valid `rt/arm_sdk`: motors 12..=28 and the weight.
    arm_sdk: Option<([JointCommand; G1_MOTORS], f64)>,
    /// The last valid `rt/lowcmd` and its arrival time, s.
    lowcmd: Option<([JointCommand; G1_MOTORS], f64)>,
    lowcmd_timeout_s: f64,
    drops: DropCounts,
    accepted_arm_sdk: u64,
    accepted_lowcmd: u64,
}

fn joint_command(m: &MotorCmd) -> JointCommand {
    JointCommand {
        q: f64::from(m.q),
        dq: f64::from(m.dq),
        kp: f64::from(m.kp),
        kd: f64::from(m.kd),
        tau: f64::from(m.tau),
    }
}

/// The 29 motor commands of `cmd` after its CRC, rejecting non-finite values in `used`.
fn checked(
    cmd: &LowCmd,
    used: std::ops::RangeInclusive<usize>,
) -> Result<[JointCommand; G1_MOTORS], Rejection> {
    if cmd.compute_crc() != cmd.crc {
        return Err(Rejection::BadCrc);
    }
    let motors: [JointCommand; G1_MOTORS] =
        std::array::from_fn(|i| joint_command(&cmd.motor_cmd[i]));
    if motors[used].iter().all(JointCommand::is_finite) {
        Ok(motors)
    } else {
        Err(Rejection::NonFinite)
    }
}

impl OnboardController {
    /// `own`: the own controller's command per motor (posture and gains); `lowcmd_timeout_s`:
    /// how long a `rt/lowcmd` overrides after it arrived.
    pub fn new(own: [JointCommand; G1_MOTORS], lowcmd_timeout_s: f64) -> Self {
        Self {
            own,
            arm_sdk: None,
            lowcmd: None,
            lowcmd_timeout_s,
            drops: DropCounts::default(),
            accepted_arm_sdk: 0,
            accepted_lowcmd: 0,
        }
    }

    /// Takes a `rt/arm_sdk` sample; a rejected one is counted and changes nothing.
    pub fn on_arm_sdk(&mut self, cmd: &LowCmd) -> Result<(), Rejection> {
        let result = checked(cmd, ARM_SDK_FIRST_MOTOR..=G1_MOTORS - 1).and_then(|motors| {
            let w = f64::from(cmd.motor_cmd[ARM_SDK_WEIGHT_MOTOR].q);
            if w.is_finite() {
                Ok((motors, w.clamp(0.0, 1.0)))
            } else {
                Err(Rejection::NonFinite)
            }
        });
        match result {
            Ok(command) => {
                self.arm_sdk = Some(command);
                self.accepted_arm_sdk += 1;
                Ok(())
            }
            Err(rejection) => {
                match rejection {
                    Rejection::BadCrc => self.drops.arm_sdk_bad_crc += 1,
                    Rejection::NonFinite => self.drops.arm_sdk_non_finite += 1,
                }
                Err(rejection)
            }
        }
    }

    /// Takes a `rt/lowcmd` sample that arrived at `now_s`.
    pub fn on_lowcmd(&mut self, cmd: &LowCmd, now_s: f64) -> Result<(), Rejection> {
        match checked(cmd, 0..=G1_MOTORS - 1) {
            Ok(motors) => {
                self.lowcmd = Some((motors, now_s));
                self.accepted_lowcmd += 1;
                Ok(())
            }
            Err(rejection) => {
                match rejection {
                    Rejection::BadCrc => self.drops.lowcmd_bad_crc += 1,
                    Rejection::NonFinite => self.drops.lowcmd_non_finite += 1,
                }
                Err(rejection)
            }
        }
    }

    /// Whether a `rt/lowcmd` drives the motors at `now_s`.
    pub fn lowcmd_active(&self, now_s: f64) -> bool {
        self.lowcmd
            .is_some_and(|(_, at)| now_s - at <= self.lowcmd_timeout_s)
    }

    /// The `rt/arm_sdk` weight in effect (0 before any valid command).
    pub fn arm_sdk_weight(&self) -> f64 {
        self.arm_sdk.map_or(0.0, |(_, w)| w)
    }

    /// What each motor is driven with at `now_s`.
    pub fn commands(&self, now_s: f64) -> [JointCommand; G1_MOTORS] {
        if let Some((motors, _)) = self.lowcmd.filter(|_| self.lowcmd_active(now_s)) {
            return motors;
        }
        let mut out = self.own;
        if let Some((arm, w)) = &self.arm_sdk {
            for i in ARM_SDK_FIRST_MOTOR..G1_MOTORS {
                out[i] = self.own[i].lerp(&arm[i], *w);
            }
        }
        out
    }

    pub fn drops(&self) -> DropCounts {
        self.drops
    }

    /// Valid `rt/arm_sdk` and `rt/lowcmd` commands taken so far.
    pub fn accepted(&self) -> (u64, u64) {
        (self.accepted_arm_sdk, self.accepted_lowcmd)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn own() -> [JointCommand; G1_MOTORS] {
        std::array::from_fn(|i| JointCommand {
            q: 0.1 * i as f64,
            kp: 40.0,
            kd: 1.0,
            ..JointCommand::default()
        })
    }

    fn arm_sdk(q: f32, w: f32) -> LowCmd {
        let mut cmd = LowCmd::default();
        for m in &mut cmd.motor_cmd[ARM_SDK_FIRST_MOTOR..G1_MOTORS] {
            *m = MotorCmd {
                mode: 1,
                q,
                kp: 80.0,
                kd: 3.0,
                ..MotorCmd::default()
            };
        }
        cmd.motor_cmd[ARM_SDK_WEIGHT_MOTOR].q = w;
        cmd.seal();
        cmd
    }

    #[test]
    fn arm_sdk_blends_waist_and_arms_only() {
        let mut c = OnboardController::new(own(), 0.1);
        c.on_arm_sdk(&arm_sdk(2.0, 0.5)).expect("valid");
        let out = c.commands(0.0);
        assert_eq!(out[3], own()[3], "legs stay with the own controller");
        let expected = 1.8 + (2.0 - 1.8) * 0.5;
        assert!((out[18].q - expected).abs() < 1e-6, "{:?}", out[18]);
        assert!((out[18].kp - 60.0).abs() < 1e-9);
        assert!((out[12].kd - 2.0).abs() < 1e-9);
        // Weights beyond [0, 1] clamp.
        c.on_arm_sdk(&arm_sdk(2.0, 7.0)).expect("valid");
        assert!((c.commands(0.0)[18].q - 2.0).abs() < 1e-6);
        assert_eq!(c.arm_sdk_weight(), 1.0);
    }

    #[test]
    fn corrupt_and_non_finite_commands_are_dropped_and_counted() {
        let mut c = OnboardController::new(own(), 0.1);
        c.on_arm_sdk(&arm_sdk(1.0, 1.0)).expect("valid");
        let mut bad = arm_sdk(-1.0, 1.0);
        bad.crc ^= 1;
        assert_eq!(c.on_arm_sdk(&bad), Err(Rejection::BadCrc));
        let mut nan = arm_sdk(-1.0, 1.0);
        nan.motor_cmd[20].kd = f32::NAN;
        nan.seal();
        assert_eq!(c.on_arm_sdk(&nan), Err(Rejection::NonFinite));
        let mut nan_weight = arm_sdk(-1.0, f32::NAN);
        nan_weight.seal();
        assert_eq!(c.on_arm_sdk(&nan_weight), Err(Rejection::NonFinite));
        assert!(
            (c.commands(0.0)[18].q - 1.0).abs() < 1e-6,
            "the last valid one persists"
        );
        let drops = c.drops();
        assert_eq!((drops.arm_sdk_bad_crc, drops.arm_sdk_non_finite), (1, 2));
        // NaN in a leg motor does not matter to arm_sdk, but does to lowcmd.
        let mut legs_nan = arm_sdk(0.5, 1.0);
        legs_nan.motor_cmd[2].q = f32::NAN;
        legs_nan.seal();
        assert!(c.on_arm_sdk(&legs_nan).is_ok());
        assert_eq!(c.on_lowcmd(&legs_nan, 0.0), Err(Rejection::NonFinite));
    }

    #[test]
    fn lowcmd_overrides_while_fresh() {
        let mut c = OnboardController::new(own(), 0.1);
        c.on_arm_sdk(&arm_sdk(1.0, 1.0)).expect("valid");
        let mut low = LowCmd::default();
        for m in &mut low.motor_cmd[..G1_MOTORS] {
            m.q = -0.3;
            m.kp = 10.0;
        }
        low.seal();
        c.on_lowcmd(&low, 1.0).expect("valid");
        assert!(c.lowcmd_active(1.05));
        assert!(c.commands(1.05).iter().all(|m| (m.q + 0.3).abs() < 1e-6));
        assert!(!c.lowcmd_active(1.2));
        assert!(
            (c.commands(1.2)[18].q - 1.0).abs() < 1e-6,
            "back to arm_sdk"
        );
        assert_eq!(c.commands(1.2)[0], own()[0]);
    }
}
