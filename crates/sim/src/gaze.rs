//! The eye-movement model: fixations with jitter and slow drift, saccades between targets.
//!
//! The model works on world-space gaze directions from the eye (the ego camera centre). During a
//! fixation the eye stays on the target point while the head moves (the vestibulo-ocular reflex),
//! plus an Ornstein–Uhlenbeck drift and white jitter. When the target changes, a saccade moves the
//! direction along a minimum-jerk profile; its duration follows the main sequence
//! (21 ms + 2.2 ms/°), clamped to `[saccade_min_ms, saccade_max_ms]`.

use nalgebra::{Unit, Vector3};
use rand::Rng;
use rand_chacha::ChaCha8Rng;

use crate::config::GazeModelConfig;

/// One standard normal draw (Box–Muller; two uniforms per draw keep the stream layout fixed).
pub(crate) fn standard_normal(rng: &mut ChaCha8Rng) -> f64 {
    let u1: f64 = 1.0 - rng.random::<f64>();
    let u2: f64 = rng.random::<f64>();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// The gaze direction at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct GazeState {
    /// World-space unit direction from the eye.
    pub direction: Unit<Vector3<f64>>,
    /// Whether a saccade is in flight.
    pub in_saccade: bool,
}

#[derive(Debug, Clone, Copy)]
struct Saccade {
    from: Unit<Vector3<f64>>,
    start_s: f64,
    duration_s: f64,
}

/// State of the eye-movement model.
#[derive(Debug, Clone)]
pub(crate) struct GazeModel {
    config: GazeModelConfig,
    /// Drift offsets (right, up), radians.
    drift: [f64; 2],
    /// Noise-free direction of the last update.
    last: Option<Unit<Vector3<f64>>>,
    /// Which scripted target the eye is on (`None`: the rest point).
    target_key: Option<usize>,
    saccade: Option<Saccade>,
}

impl GazeModel {
    pub(crate) fn new(config: &GazeModelConfig) -> Self {
        Self {
            config: config.clone(),
            drift: [0.0; 2],
            last: None,
            target_key: None,
            saccade: None,
        }
    }

    /// Saccade duration for an amplitude in degrees, seconds.
    pub(crate) fn saccade_duration_s(&self, amplitude_deg: f64) -> f64 {
        (21.0 + 2.2 * amplitude_deg).clamp(self.config.saccade_min_ms, self.config.saccade_max_ms)
            / 1000.0
    }

    /// Advances to `t_s` (`dt_s` after the previous call). `to_target` is the world direction from
    /// the eye to the point looked at, `target_key` identifies that point (a change starts a
    /// saccade at `switch_s`).
    pub(crate) fn update(
        &mut self,
        t_s: f64,
        dt_s: f64,
        to_target: &Vector3<f64>,
        target_key: Option<usize>,
        switch_s: f64,
        rng: &mut ChaCha8Rng,
    ) -> GazeState {
        let to = Unit::try_new(*to_target, 1e-9).unwrap_or(Vector3::x_axis());
        if target_key != self.target_key {
            if let Some(from) = self.last {
                let amplitude_deg = from.angle(&to).to_degrees();
                self.saccade = Some(Saccade {
                    from,
                    start_s: switch_s,
                    duration_s: self.saccade_duration_s(amplitude_deg),
                });
                // The landing of a saccade resets most of the accumulated drift.
                self.drift = [0.3 * self.drift[0], 0.3 * self.drift[1]];
            }
            self.target_key = target_key;
        }

        let mut in_saccade = false;
        let mut clean = to;
        if let Some(saccade) = self.saccade {
            let tau = (t_s - saccade.start_s) / saccade.duration_s;
            if tau < 1.0 {
                in_saccade = true;
                let s = min_jerk(tau.max(0.0));
                clean = saccade.from.try_slerp(&to, s, 1e-9).unwrap_or(to);
            } else {
                self.saccade = None;
            }
        }
        self.last = Some(clean);

        // Fixed draw order every step: drift (2), then jitter (2).
        let a = (-dt_s / self.config.drift_tau_s).exp();
        let drift_sigma = self.config.drift_deg.to_radians() * (1.0 - a * a).sqrt();
        for k in 0..2 {
            let n = standard_normal(rng);
            self.drift[k] = a * self.drift[k] + drift_sigma * n;
        }
        let jitter = self.config.jitter_deg.to_radians();
        let jx = jitter * standard_normal(rng);
        let jy = jitter * standard_normal(rng);
        let (dx, dy) = if in_saccade {
            (jx, jy)
        } else {
            (self.drift[0] + jx, self.drift[1] + jy)
        };
        GazeState {
            direction: perturb(&clean, dx, dy),
            in_saccade,
        }
    }
}

/// Minimum-jerk position profile on [0, 1].
fn min_jerk(tau: f64) -> f64 {
    let t = tau.clamp(0.0, 1.0);
    t * t * t * (10.0 - 15.0 * t + 6.0 * t * t)
}

/// Rotates `direction` by small angles to the right (`dx`) and up (`dy`), radians.
fn perturb(direction: &Unit<Vector3<f64>>, dx: f64, dy: f64) -> Unit<Vector3<f64>> {
    let right = Unit::try_new(direction.cross(&Vector3::z()), 1e-9).unwrap_or(Vector3::y_axis());
    let up = right.cross(direction);
    Unit::new_normalize(direction.into_inner() + dx.tan() * right.into_inner() + dy.tan() * up)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn run(config: &GazeModelConfig, seed: u64) -> Vec<(Unit<Vector3<f64>>, bool)> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut model = GazeModel::new(config);
        let eye = Vector3::zeros();
        let a = Vector3::new(1.0, 0.0, 0.0);
        let b = Vector3::new(1.0, 0.35, 0.0);
        (0..400)
            .map(|k| {
                let t = f64::from(k) * 0.005;
                let (target, key, start) = if t < 1.0 {
                    (a, Some(0), 0.0)
                } else {
                    (b, Some(1), 1.0)
                };
                let s = model.update(t, 0.005, &(target - eye), key, start, &mut rng);
                (s.direction, s.in_saccade)
            })
            .collect()
    }

    #[test]
    fn fixation_noise_is_small_and_saccade_is_brief() {
        let config = GazeModelConfig::default();
        let samples = run(&config, 3);
        let a = Vector3::x_axis();
        let errors: Vec<f64> = samples[20..200]
            .iter()
            .map(|(d, _)| d.angle(&a).to_degrees())
            .collect();
        let rms = (errors.iter().map(|e| e * e).sum::<f64>() / errors.len() as f64).sqrt();
        assert!(rms > 0.2 && rms < 1.5, "fixation rms error {rms}°");
        let saccade_samples = samples.iter().filter(|(_, s)| *s).count();
        let duration_ms = saccade_samples as f64 * 5.0;
        assert!(
            (30.0..=85.0).contains(&duration_ms),
            "saccade lasted {duration_ms} ms"
        );
        assert_eq!(run(&config, 3), samples, "same seed, same samples");
        assert_ne!(run(&config, 4), samples, "other seed, other samples");
    }

    #[test]
    fn min_jerk_profile_is_monotone() {
        let mut last = 0.0;
        for k in 0..=100 {
            let s = min_jerk(f64::from(k) / 100.0);
            assert!(s >= last);
            last = s;
        }
        assert!((last - 1.0).abs() < 1e-12);
    }
}
