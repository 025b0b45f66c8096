//! Per-call timing of one in-process stage, reported as one JSON line that every `gaze2act bench
//! <stage>` (and the scripts comparing against other tools) prints the same way:
//! `{"stage":"render","size":"640x480","iters":200,"median_ms":0.05,"p90_ms":0.06}`.

use std::time::Instant;

use serde::Serialize;

/// Untimed calls before the measured ones (caches, lazy tables, branch predictors).
const WARMUP: usize = 5;

/// Summary of `iters` timed calls of one stage on frames of `size`.
#[derive(Debug, Clone, PartialEq)]
pub struct StageTiming {
    pub stage: String,
    pub size: (u32, u32),
    pub iters: usize,
    pub median_ms: f64,
    /// Nearest-rank 90th percentile.
    pub p90_ms: f64,
}

impl StageTiming {
    /// From per-call durations in milliseconds.
    pub fn from_samples(stage: &str, size: (u32, u32), mut samples_ms: Vec<f64>) -> Self {
        samples_ms.sort_by(f64::total_cmp);
        Self {
            stage: stage.to_owned(),
            size,
            iters: samples_ms.len(),
            median_ms: super::bench_cmd::median(samples_ms.clone()),
            p90_ms: nearest_rank(&samples_ms, 0.9),
        }
    }

    /// The one-line JSON form, keys in this order.
    pub fn json_line(&self) -> String {
        #[derive(Serialize)]
        struct Line<'a> {
            stage: &'a str,
            size: String,
            iters: usize,
            median_ms: f64,
            p90_ms: f64,
        }
        let line = Line {
            stage: &self.stage,
            size: format!("{}x{}", self.size.0, self.size.1),
            iters: self.iters,
            median_ms: round_us(self.median_ms),
            p90_ms: round_us(self.p90_ms),
        };
        serde_json::to_string(&line).unwrap_or_default()
    }
}

/// Times `iters` calls of `f` (after a few untimed ones), each on its own.
pub fn time_stage(stage: &str, size: (u32, u32), iters: usize, f: impl FnMut()) -> StageTiming {
    time_stage_warm(stage, size, iters, WARMUP, f)
}

/// [`time_stage`] with `warmup` untimed calls (fewer for stages that take seconds).
pub fn time_stage_warm(
    stage: &str,
    size: (u32, u32),
    iters: usize,
    warmup: usize,
    mut f: impl FnMut(),
) -> StageTiming {
    for _ in 0..warmup {
        f();
    }
    let samples = (0..iters.max(1))
        .map(|_| {
            let start = Instant::now();
            f();
            start.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    StageTiming::from_samples(stage, size, samples)
}

/// Prints the timing's JSON line on stdout and the machine on stderr.
pub fn report(timing: &StageTiming) {
    eprintln!("machine: {}", super::bench_cmd::machine());
    println!("{}", timing.json_line());
}

/// `sorted[⌈q·n⌉ - 1]`; NaN when empty.
pub(crate) fn nearest_rank(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let rank = ((q * sorted.len() as f64).ceil() as usize).clamp(1, sorted.len());
    sorted[rank - 1]
}

/// Milliseconds to 0.1 µs, so the JSON stays short.
fn round_us(ms: f64) -> f64 {
    (ms * 1e4).round() / 1e4
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn median_p90_and_line_format() {
        let t = StageTiming::from_samples("x", (640, 480), (1..=10).rev().map(f64::from).collect());
        assert_eq!((t.median_ms, t.p90_ms, t.iters), (5.5, 9.0, 10));
        assert_eq!(
            t.json_line(),
            r#"{"stage":"x","size":"640x480","iters":10,"median_ms":5.5,"p90_ms":9.0}"#
        );
    }

    #[test]
    fn time_stage_calls_f_iters_plus_warmup_times() {
        let mut n = 0;
        let t = time_stage("count", (1, 1), 7, || n += 1);
        assert_eq!((n, t.iters), (7 + WARMUP, 7));
    }
}
