//! The controller's settings (`configs/g1-actuator.yml`). Every key is optional and defaults to
//! the value documented here; unknown keys are errors. A `limits` table, when given, must list
//! every joint.

use std::collections::BTreeMap;
use std::path::Path;
use std::time::Duration;

use serde::{Deserialize, Serialize};

use crate::error::ConfigError;
use crate::limits::{JointRange, Limits, default_limit_table};

/// How the controller commands the G1's arms, waist and Dex3 hands.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ControlConfig {
    /// Command rate (Hz), in (0, 2000]. The robot reads `rt/arm_sdk` at 500 Hz; 250 is plenty
    /// for PD targets interpolated from 20–30 Hz policy chunks. Default 250.
    pub rate_hz: f64,
    /// Seconds over which the arm_sdk weight rises 0→1 at engage (smoothstep). Default 2.0.
    pub ramp_in_s: f64,
    /// Seconds over which the weight falls 1→0 when releasing (scaled by the weight it starts
    /// from). Default 2.0.
    pub ramp_out_s: f64,
    /// No accepted chunk for this long (ms): freeze at the last command (Holding). Default 200.
    pub hold_after_ms: u64,
    /// No accepted chunk for this long (ms): ramp out and release. Default 1000.
    pub release_after_ms: u64,
    /// A lowstate older than this (ms) is stale: refuse to engage, ramp out if active.
    /// The G1 publishes at 500 Hz, so 100 ms is 50 lost samples. Default 100.
    pub lowstate_timeout_ms: u64,
    /// PD gains per motor family.
    pub gains: GainsConfig,
    /// Rate limits of the commanded positions.
    pub max_velocity: MaxVelocity,
    /// Commands stay this far (rad) inside each joint's limits, off the hard stops. Default 0.02.
    pub limit_margin_rad: f32,
    /// A chunk with any target further than this (rad) outside a limit is rejected whole: such a
    /// target is not a policy near its range but a wrong layout or a broken policy. Default 0.5.
    pub reject_beyond_rad: f32,
    /// Joint position limits `[lower, upper]` (rad) by model joint name. Default: Unitree's
    /// (`G1_LIMITS`: the G1 MJCF for waist and arms, the with-hand URDF for the Dex3 hands).
    pub limits: BTreeMap<String, JointRange>,
}

/// A motor's PD gains: `kp` in N·m/rad, `kd` in N·m·s/rad.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Gains {
    pub kp: f32,
    pub kd: f32,
}

/// Gains per motor family; the defaults follow Unitree's arm_sdk and Dex3 examples.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GainsConfig {
    /// Shoulder pitch/roll/yaw and elbow. Default kp 80, kd 3.
    pub shoulder_elbow: Gains,
    /// Wrist roll/pitch/yaw. Default kp 40, kd 1.5.
    pub wrist: Gains,
    /// The waist, held at its engage-time pose. Default kp 60, kd 1.5.
    pub waist: Gains,
    /// Every Dex3 motor. Default kp 1.5, kd 0.2.
    pub hand: Gains,
}

/// Largest commanded joint speed (rad/s): a far target is approached at this speed.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MaxVelocity {
    /// Arm and waist joints. Default 3.0.
    pub arm: f32,
    /// Dex3 motors. Default 8.0.
    pub hand: f32,
}

impl Default for ControlConfig {
    fn default() -> Self {
        Self {
            rate_hz: 250.0,
            ramp_in_s: 2.0,
            ramp_out_s: 2.0,
            hold_after_ms: 200,
            release_after_ms: 1000,
            lowstate_timeout_ms: 100,
            gains: GainsConfig::default(),
            max_velocity: MaxVelocity::default(),
            limit_margin_rad: 0.02,
            reject_beyond_rad: 0.5,
            limits: default_limit_table(),
        }
    }
}

impl Default for GainsConfig {
    fn default() -> Self {
        Self {
            shoulder_elbow: Gains { kp: 80.0, kd: 3.0 },
            wrist: Gains { kp: 40.0, kd: 1.5 },
            waist: Gains { kp: 60.0, kd: 1.5 },
            hand: Gains { kp: 1.5, kd: 0.2 },
        }
    }
}

impl Default for MaxVelocity {
    fn default() -> Self {
        Self {
            arm: 3.0,
            hand: 8.0,
        }
    }
}

impl ControlConfig {
    /// Reads and validates a YAML config file.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
            path: path.to_owned(),
            source,
        })?;
        Self::from_yaml(&text, &path.display().to_string())
    }

    /// Parses and validates YAML text; `origin` names it in errors.
    pub fn from_yaml(text: &str, origin: &str) -> Result<Self, ConfigError> {
        let config: Self = serde_yaml::from_str(text).map_err(|source| ConfigError::Parse {
            origin: origin.to_owned(),
            source,
        })?;
        config.validate()?;
        Ok(config)
    }

    /// Checks every bound; returns the limits resolved per group.
    pub fn validate(&self) -> Result<Limits, ConfigError> {
        in_range("rate_hz", self.rate_hz, 0.0, 2000.0)?;
        in_range("ramp_in_s", self.ramp_in_s, 0.0, 60.0)?;
        in_range("ramp_out_s", self.ramp_out_s, 0.0, 60.0)?;
        if self.hold_after_ms == 0 {
            return Err(ConfigError::invalid("hold_after_ms", "must be positive"));
        }
        if self.release_after_ms <= self.hold_after_ms {
            return Err(ConfigError::invalid(
                "release_after_ms",
                format!(
                    "{} must be longer than hold_after_ms ({})",
                    self.release_after_ms, self.hold_after_ms
                ),
            ));
        }
        if self.lowstate_timeout_ms == 0 {
            return Err(ConfigError::invalid(
                "lowstate_timeout_ms",
                "must be positive",
            ));
        }
        let g = &self.gains;
        for (name, gains) in [
            ("shoulder_elbow", g.shoulder_elbow),
            ("wrist", g.wrist),
            ("waist", g.waist),
            ("hand", g.hand),
        ] {
            non_negative(&format!("gains.{name}.kp"), gains.kp)?;
            non_negative(&format!("gains.{name}.kd"), gains.kd)?;
        }
        for (name, v) in [
            ("max_velocity.arm", self.max_velocity.arm),
            ("max_velocity.hand", self.max_velocity.hand),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(ConfigError::invalid(
                    name,
                    format!("{v} rad/s must be positive"),
                ));
            }
        }
        non_negative("limit_margin_rad", self.limit_margin_rad)?;
        non_negative("reject_beyond_rad", self.reject_beyond_rad)?;
        Limits::from_table(&self.limits)
    }

    /// The nominal time between commands.
    pub fn period(&self) -> Duration {
        Duration::from_secs_f64(1.0 / self.rate_hz)
    }
}

/// `value` must be finite and in (low, high].
fn in_range(field: &str, value: f64, low: f64, high: f64) -> Result<(), ConfigError> {
    if value.is_finite() && value > low && value <= high {
        Ok(())
    } else {
        Err(ConfigError::invalid(
            field,
            format!("{value} is not in ({low}, {high}]"),
        ))
    }
}

fn non_negative(field: &str, value: f32) -> Result<(), ConfigError> {
    if value.is_finite() && value >= 0.0 {
        Ok(())
    } else {
        Err(ConfigError::invalid(
            field,
            format!("{value} must be finite and ≥ 0"),
        ))
    }
}
