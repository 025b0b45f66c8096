//! The control loop's clock: absolute deadlines, and how regular the wake-ups were.
//!
//! Deadlines are `start + k·period`, never `last wake + period`, so a late wake-up does not
//! push every later tick back (no drift). Sleeping is coarse (the OS wakes us up to a timer
//! slack late), so `Ticker::wait_next` sleeps until about a millisecond before the deadline and
//! spins the rest.

use std::time::{Duration, Instant};

/// How long before a deadline `Ticker::wait_next` stops sleeping and spins.
const SPIN_BEFORE: Duration = Duration::from_millis(1);

/// Deadlines without a clock: the `k`-th is `k·period` after the start (k = 1, 2, …).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Schedule {
    period_ns: u64,
    next: u64,
    overruns: u64,
}

impl Schedule {
    /// `period` is raised to 1 ns if zero.
    pub fn new(period: Duration) -> Self {
        Self {
            period_ns: u64::try_from(period.as_nanos()).unwrap_or(u64::MAX).max(1),
            next: 1,
            overruns: 0,
        }
    }

    pub fn period(&self) -> Duration {
        Duration::from_nanos(self.period_ns)
    }

    /// The deadline to wait for (time since the start), given the time since the start now;
    /// advances the schedule. A caller late by more than a period skips the deadlines it
    /// missed (each counted in `overruns`) and waits for the next one still ahead; one late by
    /// less gets the missed deadline (no wait) and catches up.
    pub fn next_deadline(&mut self, elapsed: Duration) -> Duration {
        let elapsed_ns = u64::try_from(elapsed.as_nanos()).unwrap_or(u64::MAX);
        let due = self.next.saturating_mul(self.period_ns);
        if elapsed_ns > due.saturating_add(self.period_ns) {
            let ahead = elapsed_ns / self.period_ns + 1;
            self.overruns += ahead - self.next;
            self.next = ahead;
        }
        let deadline = self.next.saturating_mul(self.period_ns);
        self.next += 1;
        Duration::from_nanos(deadline)
    }

    /// Deadlines skipped because the caller was more than a period late.
    pub fn overruns(&self) -> u64 {
        self.overruns
    }
}

/// A periodic wake-up on the real clock.
#[derive(Debug, Clone)]
pub struct Ticker {
    start: Instant,
    schedule: Schedule,
}

impl Ticker {
    /// Deadlines `period`, 2·`period`, … from now.
    pub fn new(period: Duration) -> Self {
        Self::starting_at(Instant::now(), period)
    }

    pub fn starting_at(start: Instant, period: Duration) -> Self {
        Self {
            start,
            schedule: Schedule::new(period),
        }
    }

    pub fn start(&self) -> Instant {
        self.start
    }

    /// Sleeps until about `SPIN_BEFORE` before the next deadline, spins until it, and returns
    /// the actual wake time (at or after the deadline).
    pub fn wait_next(&mut self) -> Instant {
        let deadline = self.start + self.schedule.next_deadline(self.start.elapsed());
        loop {
            let now = Instant::now();
            if now >= deadline {
                return now;
            }
            let left = deadline - now;
            if left > SPIN_BEFORE {
                std::thread::sleep(left - SPIN_BEFORE);
            } else {
                std::hint::spin_loop();
            }
        }
    }

    /// Deadlines skipped so far (see `Schedule::next_deadline`).
    pub fn overruns(&self) -> u64 {
        self.schedule.overruns()
    }
}

/// How far the gaps between wake-ups strayed from the nominal period, in microseconds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PeriodStats {
    /// Number of gaps (wake-ups − 1).
    pub periods: usize,
    pub median_us: f64,
    /// Nearest-rank 99th percentile: 99 % of gaps strayed at most this far.
    pub p99_us: f64,
    pub max_us: f64,
}

impl PeriodStats {
    /// From wake-up times (on any common epoch, ascending); `None` with fewer than two.
    pub fn from_wakes(wakes: &[Duration], nominal: Duration) -> Option<Self> {
        let nominal_us = nominal.as_secs_f64() * 1e6;
        let mut jitter: Vec<f64> = wakes
            .windows(2)
            .map(|w| {
                let gap_us = (w[1].as_secs_f64() - w[0].as_secs_f64()) * 1e6;
                (gap_us - nominal_us).abs()
            })
            .collect();
        if jitter.is_empty() {
            return None;
        }
        jitter.sort_by(f64::total_cmp);
        Some(Self {
            periods: jitter.len(),
            median_us: nearest_rank(&jitter, 0.5),
            p99_us: nearest_rank(&jitter, 0.99),
            max_us: jitter[jitter.len() - 1],
        })
    }
}

/// The smallest sample with at least fraction `p` of the samples at or below it.
fn nearest_rank(sorted: &[f64], p: f64) -> f64 {
    let rank = (p * sorted.len() as f64).ceil() as usize;
    sorted[rank.clamp(1, sorted.len()) - 1]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ms(v: u64) -> Duration {
        Duration::from_millis(v)
    }

    #[test]
    fn deadlines_are_absolute_and_a_late_caller_skips_ahead() {
        let mut s = Schedule::new(ms(4));
        assert_eq!(s.next_deadline(ms(0)), ms(4));
        // Woken 3 ms late: the next deadline is still on the grid.
        assert_eq!(s.next_deadline(ms(7)), ms(8));
        // Late by less than a period: the missed deadline, no skip.
        assert_eq!(s.next_deadline(ms(14)), ms(12));
        assert_eq!(s.overruns(), 0);
        // At 30 ms, deadline 16 is late by more than a period: 16, 20, 24, 28 are skipped.
        assert_eq!(s.next_deadline(ms(30)), ms(32));
        assert_eq!(s.overruns(), 4);
        assert_eq!(s.next_deadline(ms(32)), ms(36));
    }

    #[test]
    fn stats_of_a_synthetic_series() -> Result<(), String> {
        // 101 wake-ups, 100 gaps of 4000 µs ± k µs for k = 0..99 (alternating sign): the median
        // is 49 µs, the p99 98 µs, the max 99 µs.
        let mut t = Duration::ZERO;
        let mut wakes = vec![t];
        for k in 0..100u64 {
            let gap = if k % 2 == 0 { 4000 + k } else { 4000 - k };
            t += Duration::from_micros(gap);
            wakes.push(t);
        }
        let stats = PeriodStats::from_wakes(&wakes, ms(4)).ok_or("no stats")?;
        assert_eq!(stats.periods, 100);
        assert!((stats.median_us - 49.0).abs() < 1e-6, "{stats:?}");
        assert!((stats.p99_us - 98.0).abs() < 1e-6, "{stats:?}");
        assert!((stats.max_us - 99.0).abs() < 1e-6, "{stats:?}");
        assert_eq!(PeriodStats::from_wakes(&wakes[..1], ms(4)), None);
        Ok(())
    }

    #[test]
    fn wait_next_wakes_at_or_after_each_deadline() {
        let period = ms(2);
        let mut ticker = Ticker::new(period);
        let start = ticker.start();
        for k in 1..=10u32 {
            let woke = ticker.wait_next();
            // Never early (a loaded machine may skip deadlines, which only moves them later).
            assert!(woke >= start + period * k);
        }
    }
}
