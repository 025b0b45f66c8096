//! Head motion of the human: slow sway plus a smooth partial turn toward the gaze target.

use std::f64::consts::TAU;

use nalgebra::{UnitQuaternion, Vector3};
use rand::Rng;
use rand_chacha::ChaCha8Rng;

use crate::config::HeadConfig;

/// The head (ego camera body) pose: world position, and orientation whose x axis is the facing
/// direction (z up).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HeadPose {
    pub position: Vector3<f64>,
    pub orientation: UnitQuaternion<f64>,
}

/// Yaw (about world z, radians, 0 = +x) and pitch (radians, positive = looking down) of a
/// direction.
pub(crate) fn yaw_pitch(direction: &Vector3<f64>) -> (f64, f64) {
    let yaw = direction.y.atan2(direction.x);
    let pitch = (-direction.z).atan2(direction.x.hypot(direction.y));
    (yaw, pitch)
}

fn wrap_angle(a: f64) -> f64 {
    (a + std::f64::consts::PI).rem_euclid(TAU) - std::f64::consts::PI
}

/// Sinusoidal sway: 3 position axes + yaw, pitch, roll.
#[derive(Debug, Clone)]
struct Sway {
    frequency_hz: [f64; 6],
    phase: [f64; 6],
}

impl Sway {
    fn new(rng: &mut ChaCha8Rng) -> Self {
        let mut frequency_hz = [0.0; 6];
        let mut phase = [0.0; 6];
        for k in 0..6 {
            frequency_hz[k] = 0.12 + 0.33 * rng.random::<f64>();
            phase[k] = TAU * rng.random::<f64>();
        }
        Self {
            frequency_hz,
            phase,
        }
    }

    fn at(&self, k: usize, t: f64) -> f64 {
        (TAU * self.frequency_hz[k] * t + self.phase[k]).sin()
    }
}

/// The head model's state.
#[derive(Debug, Clone)]
pub(crate) struct HeadModel {
    config: HeadConfig,
    neutral: (f64, f64),
    yaw: f64,
    pitch: f64,
    sway: Sway,
}

impl HeadModel {
    pub(crate) fn new(config: &HeadConfig, rng: &mut ChaCha8Rng) -> Self {
        let base = Vector3::from(config.position);
        let neutral = yaw_pitch(&(Vector3::from(config.look_at) - base));
        Self {
            config: config.clone(),
            neutral,
            yaw: neutral.0,
            pitch: neutral.1,
            sway: Sway::new(rng),
        }
    }

    /// The pose at time `t_s`, `dt_s` after the previous call, turning toward the world point
    /// `target`.
    pub(crate) fn update(&mut self, t_s: f64, dt_s: f64, target: &Vector3<f64>) -> HeadPose {
        let base = Vector3::from(self.config.position);
        let (target_yaw, target_pitch) = yaw_pitch(&(target - base));
        let gain = self.config.follow_gain;
        let desired_yaw = self.neutral.0 + gain * wrap_angle(target_yaw - self.neutral.0);
        let desired_pitch = self.neutral.1 + gain * (target_pitch - self.neutral.1);
        let alpha = 1.0 - (-dt_s / self.config.follow_tau_s).exp();
        self.yaw += alpha * wrap_angle(desired_yaw - self.yaw);
        self.pitch += alpha * (desired_pitch - self.pitch);

        let s = self.config.sway_m;
        let offset = Vector3::new(
            s * self.sway.at(0, t_s),
            s * self.sway.at(1, t_s),
            0.5 * s * self.sway.at(2, t_s),
        );
        let a = self.config.sway_deg.to_radians();
        let yaw = self.yaw + a * self.sway.at(3, t_s);
        let pitch = self.pitch + a * self.sway.at(4, t_s);
        let roll = 0.5 * a * self.sway.at(5, t_s);
        HeadPose {
            position: base + offset,
            orientation: UnitQuaternion::from_euler_angles(roll, pitch, yaw),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn head_faces_its_look_at_point_and_turns_partially() {
        let config = HeadConfig {
            sway_m: 0.0,
            sway_deg: 0.0,
            ..HeadConfig::default()
        };
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let mut head = HeadModel::new(&config, &mut rng);
        let look_at = Vector3::from(config.look_at);
        let pose = head.update(0.0, 0.0, &look_at);
        let facing = pose.orientation * Vector3::x();
        let wanted = (look_at - pose.position).normalize();
        assert!((facing - wanted).norm() < 1e-9, "{facing:?} vs {wanted:?}");

        let side = look_at + Vector3::new(0.0, 0.5, 0.0);
        let mut pose = pose;
        for k in 1..50 {
            pose = head.update(f64::from(k) * 0.1, 0.1, &side);
        }
        let (yaw, _) = yaw_pitch(&(pose.orientation * Vector3::x()));
        let (full, _) = yaw_pitch(&(side - pose.position));
        let (neutral, _) = yaw_pitch(&(look_at - pose.position));
        let turned = wrap_angle(yaw - neutral) / wrap_angle(full - neutral);
        assert!(
            (turned - config.follow_gain).abs() < 0.05,
            "turned {turned}"
        );
    }
}
