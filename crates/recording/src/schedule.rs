//! [`ReplaySchedule`]: when each recorded message is due, and how late it actually went out.

use std::time::{Duration, Instant};

use crate::error::RecordingError;

/// Sleeping stops this much before the due time and the rest is spun, so wake-up jitter of the
/// OS sleep does not show up as lateness.
const SPIN_MARGIN: Duration = Duration::from_micros(200);

/// Replay timing: message `i` is due at `start + (log_time_i - log_time_0) / speed`, where
/// `start` is the moment the first message (of each loop pass) was asked for.
///
/// `speed == 0` means as fast as possible: nothing waits, nothing is skipped.
///
/// ```
/// use gaze2act_recording::ReplaySchedule;
///
/// let mut schedule = ReplaySchedule::new(2.0)?; // twice real time
/// for log_time_ns in [0, 10_000_000, 20_000_000] {
///     schedule.wait_until_due(log_time_ns); // sleeps 0, 5, 5 ms
///     // send the message here
/// }
/// assert_eq!(schedule.lateness().count(), 3);
/// # Ok::<(), gaze2act_recording::RecordingError>(())
/// ```
#[derive(Debug, Clone)]
pub struct ReplaySchedule {
    speed: f64,
    origin: Option<(u64, Instant)>,
    lateness: LatenessStats,
}

impl ReplaySchedule {
    /// `speed`: 1.0 = real time, 2.0 = twice as fast, 0 = as fast as possible.
    pub fn new(speed: f64) -> Result<Self, RecordingError> {
        if !speed.is_finite() || speed < 0.0 {
            return Err(RecordingError::InvalidOption {
                option: "speed",
                reason: format!("{speed} is not a finite number ≥ 0"),
            });
        }
        Ok(Self {
            speed,
            origin: None,
            lateness: LatenessStats::default(),
        })
    }

    /// The replay speed.
    pub fn speed(&self) -> f64 {
        self.speed
    }

    /// Starts a new pass (for looping): the next message is due immediately and the ones after
    /// it relative to it.
    pub fn restart(&mut self) {
        self.origin = None;
    }

    /// When the message logged at `log_time_ns` is due; `None` at speed 0. The first call of a
    /// pass fixes the origin at `now`. A message logged before the origin is due at the origin.
    pub fn due(&mut self, log_time_ns: u64, now: Instant) -> Option<Instant> {
        if self.speed == 0.0 {
            return None;
        }
        let (origin_ns, origin_at) = *self.origin.get_or_insert((log_time_ns, now));
        let offset_ns = log_time_ns.saturating_sub(origin_ns) as f64 / self.speed;
        Some(origin_at + Duration::from_nanos(offset_ns.min(u64::MAX as f64) as u64))
    }

    /// When this pass's first message was due (`None` before it, and at speed 0).
    pub fn origin(&self) -> Option<Instant> {
        self.origin.map(|(_, at)| at)
    }

    /// Sleeps until the message is due and returns how late it is now (zero at speed 0, when
    /// nothing is recorded). Call it right before sending.
    pub fn wait_until_due(&mut self, log_time_ns: u64) -> Duration {
        let Some(due) = self.due(log_time_ns, Instant::now()) else {
            return Duration::ZERO;
        };
        let now = Instant::now();
        if due > now + SPIN_MARGIN {
            std::thread::sleep(due - now - SPIN_MARGIN);
        }
        let mut now = Instant::now();
        while now < due {
            std::hint::spin_loop();
            now = Instant::now();
        }
        let late = now - due;
        self.lateness.record(late);
        late
    }

    /// Lateness of every message sent so far.
    pub fn lateness(&self) -> &LatenessStats {
        &self.lateness
    }
}

/// Lateness samples: how long after its due time each message went out.
#[derive(Debug, Clone, Default)]
pub struct LatenessStats {
    samples_ns: Vec<u64>,
}

impl LatenessStats {
    /// Adds one sample.
    pub fn record(&mut self, late: Duration) {
        self.samples_ns
            .push(u64::try_from(late.as_nanos()).unwrap_or(u64::MAX));
    }

    /// Number of samples.
    pub fn count(&self) -> usize {
        self.samples_ns.len()
    }

    /// Median lateness; `None` without samples.
    pub fn median(&self) -> Option<Duration> {
        self.quantile(0.5)
    }

    /// Largest lateness; `None` without samples.
    pub fn max(&self) -> Option<Duration> {
        self.samples_ns
            .iter()
            .max()
            .map(|&n| Duration::from_nanos(n))
    }

    /// The `q` quantile (0 ≤ q ≤ 1, nearest rank); `None` without samples.
    pub fn quantile(&self, q: f64) -> Option<Duration> {
        if self.samples_ns.is_empty() {
            return None;
        }
        let mut sorted = self.samples_ns.clone();
        sorted.sort_unstable();
        let rank = (q.clamp(0.0, 1.0) * (sorted.len() - 1) as f64).round() as usize;
        sorted.get(rank).map(|&n| Duration::from_nanos(n))
    }
}

impl std::fmt::Display for LatenessStats {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match (self.median(), self.quantile(0.99), self.max()) {
            (Some(p50), Some(p99), Some(max)) => write!(
                f,
                "lateness over {} messages: median {:.3} ms, p99 {:.3} ms, max {:.3} ms",
                self.count(),
                p50.as_secs_f64() * 1e3,
                p99.as_secs_f64() * 1e3,
                max.as_secs_f64() * 1e3
            ),
            _ => write!(f, "no lateness samples"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn due_times_scale_with_speed() -> Result<(), RecordingError> {
        let t0 = Instant::now();
        let mut s = ReplaySchedule::new(2.0)?;
        assert_eq!(s.due(1_000_000_000, t0), Some(t0));
        assert_eq!(
            s.due(1_100_000_000, t0),
            Some(t0 + Duration::from_millis(50))
        );
        // Earlier than the origin: due at once, never reordered into the past.
        assert_eq!(s.due(0, t0), Some(t0));
        s.restart();
        let t1 = t0 + Duration::from_secs(5);
        assert_eq!(s.due(1_100_000_000, t1), Some(t1));
        Ok(())
    }

    #[test]
    fn speed_zero_never_waits() -> Result<(), RecordingError> {
        let mut s = ReplaySchedule::new(0.0)?;
        let start = Instant::now();
        for i in 0..100u64 {
            assert_eq!(s.wait_until_due(i * 1_000_000_000), Duration::ZERO);
        }
        assert!(start.elapsed() < Duration::from_secs(1));
        assert_eq!(s.lateness().count(), 0);
        Ok(())
    }

    #[test]
    fn rejects_bad_speeds() {
        assert!(ReplaySchedule::new(-1.0).is_err());
        assert!(ReplaySchedule::new(f64::NAN).is_err());
    }

    #[test]
    fn real_time_waits_keep_relative_timing() -> Result<(), RecordingError> {
        let mut s = ReplaySchedule::new(1.0)?;
        let start = Instant::now();
        for i in 0..20u64 {
            s.wait_until_due(i * 5_000_000);
        }
        let elapsed = start.elapsed();
        assert!(elapsed >= Duration::from_millis(95), "{elapsed:?}");
        let median = s.lateness().median().ok_or(RecordingError::InvalidOption {
            option: "test",
            reason: "no samples".into(),
        })?;
        assert!(median < Duration::from_millis(5), "{median:?}");
        Ok(())
    }

    #[test]
    fn quantiles() {
        let mut l = LatenessStats::default();
        for ms in [5, 1, 3, 2, 4] {
            l.record(Duration::from_millis(ms));
        }
        assert_eq!(l.median(), Some(Duration::from_millis(3)));
        assert_eq!(l.max(), Some(Duration::from_millis(5)));
    }
}
