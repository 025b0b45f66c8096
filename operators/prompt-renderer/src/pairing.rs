//! Pairs each `targets` message with the robot frame its masks were computed for.
//!
//! The frames come straight from the camera, the targets after tracking, so the frames are ahead:
//! they wait in a buffer until their targets arrive (matched by `frame_seq`, else by stamp).
//! A frame whose targets never come is dropped when a newer frame is paired or the buffer is
//! full — a prompt is never drawn on a frame it was not computed for. Targets that arrive before
//! their frame (possible when the two come over different links, e.g. when a busy machine
//! delivers the camera's queue late) wait for it, as many as frames would.

use std::collections::VecDeque;

use gaze2act_messages::{Image, Targets};

/// The frame buffer and the early targets.
#[derive(Debug)]
pub struct Pairing {
    capacity: usize,
    frames: VecDeque<Image>,
    early: VecDeque<Targets>,
    /// Frames dropped without their targets.
    pub unpaired_frames: u64,
    /// Targets dropped because their frame was gone or never came.
    pub unpaired_targets: u64,
}

fn same_frame(frame: &Image, targets: &Targets) -> bool {
    match targets.frame_seq {
        Some(seq) => frame.seq == seq && frame.stamp_ns == targets.stamp_ns,
        None => frame.stamp_ns == targets.stamp_ns,
    }
}

impl Pairing {
    pub fn new(capacity: usize) -> Self {
        Self {
            capacity: capacity.max(1),
            frames: VecDeque::new(),
            early: VecDeque::new(),
            unpaired_frames: 0,
            unpaired_targets: 0,
        }
    }

    /// Frames waiting for their targets.
    pub fn waiting(&self) -> usize {
        self.frames.len()
    }

    /// A new robot frame: paired at once with targets that came first, else buffered.
    pub fn push_frame(&mut self, frame: Image) -> Option<(Image, Targets)> {
        if let Some(i) = self.early.iter().position(|t| same_frame(&frame, t)) {
            // Earlier early targets were for frames that will not come any more.
            self.unpaired_targets += i as u64;
            self.early.drain(..i);
            let targets = self.early.pop_front()?;
            return Some((frame, targets));
        }
        self.frames.push_back(frame);
        while self.frames.len() > self.capacity {
            self.frames.pop_front();
            self.unpaired_frames += 1;
        }
        None
    }

    /// A targets message: paired with its buffered frame (dropping the older, unpaired ones),
    /// or kept until the frame arrives, or dropped when its frame is already gone.
    pub fn push_targets(&mut self, targets: Targets) -> Option<(Image, Targets)> {
        if let Some(i) = self.frames.iter().position(|f| same_frame(f, &targets)) {
            self.unpaired_frames += i as u64;
            self.frames.drain(..i);
            let frame = self.frames.pop_front()?;
            return Some((frame, targets));
        }
        let newest = self.frames.back().map(|f| f.stamp_ns);
        if newest.is_some_and(|newest| targets.stamp_ns <= newest) {
            // Its frame was dropped (buffer full) or never came.
            self.unpaired_targets += 1;
            tracing::debug!(
                frame_seq = ?targets.frame_seq,
                stamp_ns = targets.stamp_ns,
                "targets for a frame no longer buffered: dropped (raise FRAME_BUFFER?)"
            );
            return None;
        }
        self.early.push_back(targets);
        // As deep as the frame buffer: either side may be the one running late.
        while self.early.len() > self.capacity {
            self.early.pop_front();
            self.unpaired_targets += 1;
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(seq: u64) -> Image {
        Image::from_rgb8(1, 1, vec![0; 3], "robot", seq * 100, seq)
    }

    fn targets(seq: u64) -> Targets {
        Targets {
            targets: vec![],
            stamp_ns: seq * 100,
            frame_seq: Some(seq),
            trigger_stamp_ns: None,
        }
    }

    #[test]
    fn targets_far_ahead_of_their_frames_all_wait() {
        // The camera's queue delivered late: 40 targets before any of their frames.
        let mut p = Pairing::new(50);
        for seq in 0..40 {
            assert!(p.push_targets(targets(seq)).is_none());
        }
        let paired = (0..40)
            .filter(|&seq| p.push_frame(frame(seq)).is_some())
            .count();
        assert_eq!((paired, p.unpaired_targets), (40, 0));
    }

    #[test]
    fn frames_wait_for_their_targets_and_older_unpaired_ones_are_dropped() {
        let mut p = Pairing::new(10);
        for seq in 0..5 {
            assert!(p.push_frame(frame(seq)).is_none());
        }
        let (f, t) = p.push_targets(targets(2)).expect("paired");
        assert_eq!((f.seq, t.frame_seq), (2, Some(2)));
        assert_eq!((p.unpaired_frames, p.waiting()), (2, 2));
        // Targets for a frame already dropped.
        assert!(p.push_targets(targets(1)).is_none());
        assert_eq!(p.unpaired_targets, 1);
        assert_eq!(p.push_targets(targets(3)).map(|(f, _)| f.seq), Some(3));
    }

    #[test]
    fn targets_that_come_first_wait_for_their_frame() {
        let mut p = Pairing::new(10);
        assert!(p.push_targets(targets(7)).is_none());
        assert!(p.push_targets(targets(8)).is_none());
        assert_eq!(p.push_frame(frame(7)).map(|(f, _)| f.seq), Some(7));
        assert_eq!(
            p.push_frame(frame(8)).map(|(_, t)| t.frame_seq),
            Some(Some(8))
        );
        assert_eq!(p.unpaired_targets, 0);
    }

    #[test]
    fn a_full_buffer_drops_the_oldest_frames() {
        let mut p = Pairing::new(3);
        for seq in 0..6 {
            p.push_frame(frame(seq));
        }
        assert_eq!((p.waiting(), p.unpaired_frames), (3, 3));
        assert!(p.push_targets(targets(1)).is_none());
        assert!(p.push_targets(targets(4)).is_some());
    }

    #[test]
    fn without_frame_seq_the_stamp_pairs() {
        let mut p = Pairing::new(3);
        p.push_frame(frame(1));
        let t = Targets {
            frame_seq: None,
            trigger_stamp_ns: None,
            ..targets(1)
        };
        assert!(p.push_targets(t).is_some());
    }
}
