//! Which ego frame a gaze sample belongs to, on the device clock.
//!
//! Gaze comes faster than frames (Aria: 30–60 Hz gaze, 10–30 Hz RGB) and the two streams
//! interleave in any order, so a sample waits until a frame at or after its time has arrived;
//! then it takes the nearer of the two frames around it. Samples farther than `max_skew_ns` from
//! every frame get no frame (`ego_seq` absent) rather than a wrong one.

use std::collections::VecDeque;

/// A released item and the `seq` of its frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Aligned<T> {
    pub item: T,
    pub ego_seq: Option<u64>,
}

#[derive(Debug)]
pub struct FrameAligner<T> {
    /// `(stamp_ns, seq)` of recent frames, oldest first.
    frames: VecDeque<(u64, u64)>,
    /// Gaze samples newer than every frame so far.
    pending: VecDeque<(u64, T)>,
    max_skew_ns: u64,
    max_frames: usize,
    max_pending: usize,
}

impl<T> FrameAligner<T> {
    pub fn new(max_skew_ns: u64) -> Self {
        Self {
            frames: VecDeque::new(),
            pending: VecDeque::new(),
            max_skew_ns,
            max_frames: 64,
            max_pending: 512,
        }
    }

    /// Records a frame; returns the samples it resolves. A frame older than the newest one
    /// (a replay that restarted) starts over, releasing what waited against the old frames.
    pub fn push_frame(&mut self, stamp_ns: u64, seq: u64) -> Vec<Aligned<T>> {
        let mut out = Vec::new();
        if self.frames.back().is_some_and(|&(last, _)| stamp_ns < last) {
            out.extend(self.flush());
            self.frames.clear();
        }
        self.frames.push_back((stamp_ns, seq));
        if self.frames.len() > self.max_frames {
            self.frames.pop_front();
        }
        while self.pending.front().is_some_and(|(t, _)| *t <= stamp_ns) {
            let (t, item) = self.pending.pop_front().expect("front exists");
            out.push(self.resolve(t, item));
        }
        out
    }

    /// Adds a sample; returns it at once when a frame at or after it is known.
    pub fn push_gaze(&mut self, stamp_ns: u64, item: T) -> Vec<Aligned<T>> {
        let newest = self.frames.back().map(|&(t, _)| t);
        if newest.is_some_and(|t| t >= stamp_ns) {
            return vec![self.resolve(stamp_ns, item)];
        }
        self.pending.push_back((stamp_ns, item));
        let mut out = Vec::new();
        // Frames stopped (the camera stream stalled): do not hold gaze back forever.
        while self.pending.len() > self.max_pending
            || self.pending.front().is_some_and(|(t, _)| {
                stamp_ns.saturating_sub(*t) > self.max_skew_ns.saturating_mul(4)
            })
        {
            let (t, item) = self.pending.pop_front().expect("front exists");
            out.push(self.resolve(t, item));
        }
        out
    }

    /// Releases every waiting sample against the frames known now (end of stream).
    pub fn flush(&mut self) -> Vec<Aligned<T>> {
        let pending = std::mem::take(&mut self.pending);
        pending
            .into_iter()
            .map(|(t, item)| self.resolve(t, item))
            .collect()
    }

    fn resolve(&self, stamp_ns: u64, item: T) -> Aligned<T> {
        let ego_seq = self
            .frames
            .iter()
            .map(|&(t, seq)| (t.abs_diff(stamp_ns), seq))
            .min_by_key(|&(gap, _)| gap)
            .filter(|&(gap, _)| gap <= self.max_skew_ns)
            .map(|(_, seq)| seq);
        Aligned { item, ego_seq }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    fn seqs(v: Vec<Aligned<&str>>) -> Vec<(&str, Option<u64>)> {
        v.into_iter().map(|a| (a.item, a.ego_seq)).collect()
    }

    #[test]
    fn a_sample_takes_the_nearer_frame_once_it_is_bracketed() {
        let mut a = FrameAligner::new(50 * MS);
        assert!(a.push_frame(0, 10).is_empty());
        assert!(a.push_gaze(20 * MS, "early").is_empty());
        assert!(a.push_gaze(40 * MS, "late").is_empty());
        let out = seqs(a.push_frame(50 * MS, 11));
        assert_eq!(out, vec![("early", Some(10)), ("late", Some(11))]);
        // Already bracketed: released at once.
        assert_eq!(seqs(a.push_gaze(30 * MS, "now")), vec![("now", Some(11))]);
    }

    #[test]
    fn samples_far_from_any_frame_get_none() {
        let mut a = FrameAligner::new(10 * MS);
        a.push_frame(0, 1);
        a.push_gaze(30 * MS, "gap");
        assert_eq!(seqs(a.push_frame(60 * MS, 2)), vec![("gap", None)]);
    }

    #[test]
    fn flush_and_restart_release_everything() {
        let mut a = FrameAligner::new(50 * MS);
        a.push_frame(100 * MS, 1);
        a.push_gaze(120 * MS, "tail");
        // The replay loops: the new frame is older than the last one.
        assert_eq!(seqs(a.push_frame(0, 1)), vec![("tail", Some(1))]);
        a.push_gaze(10 * MS, "end");
        assert_eq!(seqs(a.flush()), vec![("end", Some(1))]);
        assert!(a.flush().is_empty());
    }

    #[test]
    fn stalled_frames_do_not_hold_gaze_forever() {
        let mut a = FrameAligner::new(10 * MS);
        a.push_frame(0, 1);
        assert!(a.push_gaze(5 * MS, "a").is_empty());
        let out = seqs(a.push_gaze(100 * MS, "b"));
        assert_eq!(out, vec![("a", Some(1))]);
    }
}
