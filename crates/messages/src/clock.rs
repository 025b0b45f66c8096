//! The session clock: every `stamp_ns` in a running graph is the host's UNIX time in
//! nanoseconds (docs/ARCHITECTURE.md, "One clock per session"). A simulator keeps its own time
//! beside it, in [`SIM_TIME_KEY`]; a device clock (the Aria glasses') is rebased onto the host's
//! before it leaves its node.

/// Metadata key of a simulator's own time (ns since its episode started) on the messages it
/// stamps on the session clock.
pub const SIM_TIME_KEY: &str = "sim_time_ns";

/// Stamps before this (2001-09-09) are not UNIX times of a live session: a simulator's or a
/// device's clock, counting from its own start.
const UNIX_PLAUSIBLE_NS: u64 = 1_000_000_000_000_000_000;

/// The session clock now: the host's UNIX time, ns (0 before 1970).
pub fn now_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| u64::try_from(d.as_nanos()).unwrap_or(u64::MAX))
}

/// Which clock a stamp looks like it is on, in words, relative to the host clock at `now_ns`:
/// for the error a stage gives when two inputs cannot be from one session.
///
/// ```
/// use gaze2act_messages::clock::describe_stamp;
/// let now = 1_800_000_000_000_000_000;
/// assert!(describe_stamp(now - 300_000_000, now).contains("0.3 s behind"));
/// assert!(describe_stamp(4_200_000_000, now).contains("not UNIX time"));
/// ```
pub fn describe_stamp(stamp_ns: u64, now_ns: u64) -> String {
    if stamp_ns < UNIX_PLAUSIBLE_NS {
        return format!(
            "{:.1} s: not UNIX time, a clock counting from its own start (a simulator's or a \
             device's, or a recording replayed with its recorded stamps)",
            stamp_ns as f64 * 1e-9
        );
    }
    let (ahead, delta) = if stamp_ns >= now_ns {
        (true, stamp_ns - now_ns)
    } else {
        (false, now_ns - stamp_ns)
    };
    let seconds = delta as f64 * 1e-9;
    let amount = if seconds < 120.0 {
        format!("{seconds:.1} s")
    } else if seconds < 2.0 * 86_400.0 {
        format!("{:.1} h", seconds / 3_600.0)
    } else {
        format!("{:.1} days", seconds / 86_400.0)
    };
    format!(
        "UNIX time, {amount} {} this host's clock",
        if ahead { "ahead of" } else { "behind" }
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_far_clocks() {
        let now = 1_800_000_000_000_000_000;
        let days = describe_stamp(now - 20 * 86_400 * 1_000_000_000, now);
        assert!(days.contains("20.0 days behind"), "{days}");
        let ahead = describe_stamp(now + 3 * 3_600 * 1_000_000_000, now);
        assert!(ahead.contains("3.0 h ahead"), "{ahead}");
        assert!(describe_stamp(0, now).contains("0.0 s: not UNIX time"));
        assert!(now_ns() > UNIX_PLAUSIBLE_NS);
    }
}
