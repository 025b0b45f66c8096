//! Fixation detection over recent gaze samples (velocity threshold, I-VT): the trigger uses the
//! fixation the user is holding, not one noisy sample.

use gaze2act_messages::PixelPoint;
use serde::{Deserialize, Serialize};

/// I-VT settings (`fixation:` in the perception config).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FixationConfig {
    /// Samples moving faster than this (ego pixels per second) are saccades. Default 400
    /// (about 85°/s in a 512-px, 110° view; raise it for larger images).
    pub max_velocity_px_s: f32,
    /// A fixation lasts at least this long, seconds. Default 0.1.
    pub min_duration_s: f32,
    /// The fixation must have ended no longer than this before the trigger, seconds. Default 0.5.
    pub max_age_s: f32,
    /// Samples with a confidence below this are ignored. Default 0.3.
    pub min_confidence: f32,
    /// Gaze samples kept, seconds. Default 3.
    pub history_s: f32,
}

impl Default for FixationConfig {
    fn default() -> Self {
        Self {
            max_velocity_px_s: 400.0,
            min_duration_s: 0.1,
            max_age_s: 0.5,
            min_confidence: 0.3,
            history_s: 3.0,
        }
    }
}

/// One gaze sample in ego-image pixels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GazePoint {
    pub point: PixelPoint,
    pub stamp_ns: u64,
    pub confidence: Option<f32>,
    /// The ego frame the sample belongs to.
    pub ego_seq: Option<u64>,
}

/// A detected fixation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fixation {
    /// Median of the fixation's samples.
    pub point: PixelPoint,
    pub start_ns: u64,
    pub end_ns: u64,
    pub samples: usize,
    /// `ego_seq` of the fixation's last sample, when known.
    pub ego_seq: Option<u64>,
}

/// Why no fixation could be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum NoFixation {
    #[error("no gaze samples in the last {0:.1} s")]
    NoSamples(f32),
    #[error(
        "no fixation of at least {min_s:.2} s ended within {max_age_s:.2} s before the trigger (the gaze was moving)"
    )]
    NotHeld { min_s: f32, max_age_s: f32 },
}

/// The recent gaze samples, newest last.
#[derive(Debug, Clone, Default)]
pub struct GazeHistory {
    config: FixationConfig,
    samples: Vec<GazePoint>,
}

impl GazeHistory {
    pub fn new(config: FixationConfig) -> Self {
        Self {
            config,
            samples: Vec::new(),
        }
    }

    /// Adds a sample; non-finite, low-confidence or out-of-order samples are ignored (returns
    /// whether it was kept).
    pub fn push(&mut self, sample: GazePoint) -> bool {
        if !sample.point.is_finite()
            || sample
                .confidence
                .is_some_and(|c| c.is_nan() || c < self.config.min_confidence)
            || self
                .samples
                .last()
                .is_some_and(|s| s.stamp_ns > sample.stamp_ns)
        {
            return false;
        }
        self.samples.push(sample);
        let keep_ns = (f64::from(self.config.history_s) * 1e9) as u64;
        let cutoff = sample.stamp_ns.saturating_sub(keep_ns);
        let drop = self.samples.partition_point(|s| s.stamp_ns < cutoff);
        self.samples.drain(..drop);
        true
    }

    pub fn len(&self) -> usize {
        self.samples.len()
    }

    pub fn is_empty(&self) -> bool {
        self.samples.is_empty()
    }

    /// The latest fixation held at `at_ns` (the trigger time).
    pub fn fixation_at(&self, at_ns: u64) -> Result<Fixation, NoFixation> {
        let c = &self.config;
        let recent: Vec<&GazePoint> = self
            .samples
            .iter()
            .filter(|s| s.stamp_ns <= at_ns)
            .collect();
        if recent.is_empty() {
            return Err(NoFixation::NoSamples(c.history_s));
        }
        let max_age_ns = (f64::from(c.max_age_s) * 1e9) as u64;
        let min_ns = (f64::from(c.min_duration_s) * 1e9) as u64;
        // Walk back from the newest sample, splitting into runs at saccades.
        let mut end = recent.len();
        while end > 0 {
            let last = recent[end - 1];
            if at_ns.saturating_sub(last.stamp_ns) > max_age_ns {
                break;
            }
            let mut start = end - 1;
            while start > 0 {
                let (a, b) = (recent[start - 1], recent[start]);
                let dt = (b.stamp_ns.saturating_sub(a.stamp_ns)) as f32 * 1e-9;
                let d = ((b.point.u - a.point.u).powi(2) + (b.point.v - a.point.v).powi(2)).sqrt();
                if dt <= 0.0 || d / dt > c.max_velocity_px_s {
                    break;
                }
                start -= 1;
            }
            let run = &recent[start..end];
            let span = run[run.len() - 1].stamp_ns - run[0].stamp_ns;
            if run.len() >= 2 && span >= min_ns {
                return Ok(Fixation {
                    point: median_point(run),
                    start_ns: run[0].stamp_ns,
                    end_ns: last.stamp_ns,
                    samples: run.len(),
                    ego_seq: last.ego_seq,
                });
            }
            end = start;
        }
        Err(NoFixation::NotHeld {
            min_s: c.min_duration_s,
            max_age_s: c.max_age_s,
        })
    }
}

fn median_point(run: &[&GazePoint]) -> PixelPoint {
    let median = |mut v: Vec<f32>| {
        v.sort_by(f32::total_cmp);
        v[v.len() / 2]
    };
    PixelPoint::new(
        median(run.iter().map(|s| s.point.u).collect()),
        median(run.iter().map(|s| s.point.v).collect()),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ms(t: u64) -> u64 {
        t * 1_000_000
    }

    fn sample(t_ms: u64, u: f32, v: f32) -> GazePoint {
        GazePoint {
            point: PixelPoint::new(u, v),
            stamp_ns: t_ms * 1_000_000,
            confidence: Some(0.9),
            ego_seq: Some(t_ms / 100),
        }
    }

    #[test]
    fn finds_the_held_fixation_after_a_saccade() {
        let mut h = GazeHistory::new(FixationConfig::default());
        // Fixation at (100, 100), saccade, fixation at (300, 200) with jitter.
        for i in 0..5 {
            h.push(sample(i * 30, 100.0 + (i % 2) as f32, 100.0));
        }
        for i in 0..6 {
            h.push(sample(
                200 + i * 30,
                300.0 + (i % 3) as f32,
                200.0 - (i % 2) as f32,
            ));
        }
        let f = h.fixation_at(ms(400)).unwrap();
        assert!(
            (f.point.u - 301.0).abs() <= 1.0 && (f.point.v - 200.0).abs() <= 1.0,
            "{f:?}"
        );
        assert_eq!(f.samples, 6);
        assert_eq!(f.ego_seq, Some(3));
    }

    #[test]
    fn moving_gaze_or_stale_samples_give_no_fixation() {
        let mut h = GazeHistory::new(FixationConfig::default());
        assert_eq!(h.fixation_at(ms(0)), Err(NoFixation::NoSamples(3.0)));
        for i in 0..10 {
            h.push(sample(i * 30, i as f32 * 30.0, 0.0)); // 1000 px/s smooth pursuit
        }
        assert!(matches!(
            h.fixation_at(ms(300)),
            Err(NoFixation::NotHeld { .. })
        ));
        let mut h = GazeHistory::new(FixationConfig::default());
        for i in 0..5 {
            h.push(sample(i * 30, 10.0, 10.0));
        }
        assert!(h.fixation_at(ms(120)).is_ok());
        assert!(
            h.fixation_at(ms(5_000)).is_err(),
            "a fixation 4.9 s old is stale"
        );
    }

    #[test]
    fn ignores_bad_samples() {
        let mut h = GazeHistory::new(FixationConfig::default());
        assert!(!h.push(sample(0, f32::NAN, 1.0)));
        let mut low = sample(10, 1.0, 1.0);
        low.confidence = Some(0.1);
        assert!(!h.push(low));
        assert!(h.push(sample(20, 1.0, 1.0)));
        assert!(!h.push(sample(5, 1.0, 1.0)), "out of order");
        assert_eq!(h.len(), 1);
    }
}
