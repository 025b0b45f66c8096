//! The tracker node's logic without dora: which frame a target is set on, what goes out per
//! frame, and the optional hold of frames while a trigger is being grounded.
//!
//! **Sync with triggers.** Grounding takes a while (seconds on a CPU), and meanwhile frames keep
//! coming. With the `trigger` input connected, the frames that arrive after a trigger wait (in
//! order, with any later triggers) until that trigger's `targets` arrive, so the new target is
//! set on the frame it was grounded on and tracked through every frame after it, the same at any
//! replay speed. Without it, frames are tracked as they come and a late grounding is set on the
//! frame it names if still buffered (else on the newest frame) and tracked from there.

use std::collections::{BTreeMap, VecDeque};
use std::time::Instant;

use gaze2act_messages::image_crate::RgbImage;
use gaze2act_messages::{Image, Target, TargetStatus, Targets, Trigger};
use gaze2act_perception::{Mask, MaskTracker, TrackedTarget};

use crate::config::TrackingConfig;

/// A decoded frame the tracker has processed.
struct Recent {
    seq: u64,
    stamp_ns: u64,
    rgb: RgbImage,
}

/// Something that arrived while the tracker waited for a grounding.
#[derive(Debug)]
enum Held {
    Frame(Image),
    Trigger(Trigger),
}

/// The trigger whose grounding the held frames wait for.
#[derive(Debug, Clone)]
struct Waiting {
    trigger: Trigger,
    since: Instant,
}

/// Counters for the end-of-run log.
#[derive(Debug, Default, Clone, PartialEq, Eq)]
pub struct Counts {
    pub frames: u64,
    pub sent: u64,
    pub targets_set: u64,
    pub ambiguous: u64,
    pub set_on_named_frame: u64,
    pub set_on_newer_frame: u64,
    pub sync_timeouts: u64,
    pub dropped: u64,
}

pub struct Tracking {
    config: TrackingConfig,
    tracker: MaskTracker,
    sync: bool,
    recent: VecDeque<Recent>,
    held: VecDeque<Held>,
    waiting: Option<Waiting>,
    /// Groundings that came for a trigger still held behind the one waited for, applied when
    /// the held frames reach that trigger: `(targets, trigger stamp)`.
    early: Vec<(Targets, u64)>,
    /// Ambiguous groundings, forwarded once with the next frame's targets.
    ambiguous: BTreeMap<u8, Target>,
    /// Each slot's grounding margin (the tracker does not re-score look-alikes).
    margins: BTreeMap<u8, f32>,
    pub counts: Counts,
}

impl Tracking {
    /// `sync`: hold frames after each trigger until its grounding arrives (see module docs).
    pub fn new(config: TrackingConfig, tracker: MaskTracker, sync: bool) -> Self {
        Self {
            config,
            tracker,
            sync,
            recent: VecDeque::new(),
            held: VecDeque::new(),
            waiting: None,
            early: Vec::new(),
            ambiguous: BTreeMap::new(),
            margins: BTreeMap::new(),
            counts: Counts::default(),
        }
    }

    /// When the current wait for a grounding gives up.
    pub fn deadline(&self) -> Option<Instant> {
        self.waiting
            .as_ref()
            .map(|w| w.since + self.config.sync_timeout)
    }

    /// Frames waiting for a grounding.
    pub fn held_frames(&self) -> usize {
        self.held
            .iter()
            .filter(|h| matches!(h, Held::Frame(_)))
            .count()
    }

    /// A robot frame: tracked now (→ its targets), or held behind a pending grounding.
    pub fn on_frame(&mut self, frame: Image) -> Vec<Targets> {
        if self.waiting.is_none() {
            return self.process(frame).into_iter().collect();
        }
        self.held.push_back(Held::Frame(frame));
        let mut out = Vec::new();
        while self.held_frames() > self.config.max_held_frames {
            tracing::warn!(
                max = self.config.max_held_frames,
                "too many frames wait for a grounding: tracking the oldest without it \
                 (raise MAX_HELD_FRAMES?)"
            );
            match self.held.pop_front() {
                Some(Held::Frame(f)) => out.extend(self.process(f)),
                Some(Held::Trigger(t)) => {
                    // Skipped over; its grounding will be applied when it comes.
                    tracing::debug!(slot = t.slot, "not waiting for a trigger held too long");
                }
                None => break,
            }
        }
        out
    }

    /// A trigger (sync mode only): later frames wait for its grounding.
    pub fn on_trigger(&mut self, trigger: Trigger, now: Instant) {
        if !self.sync {
            return;
        }
        if self.waiting.is_some() {
            self.held.push_back(Held::Trigger(trigger));
        } else {
            tracing::debug!(
                slot = trigger.slot,
                keyword = trigger.keyword,
                "waiting for grounding"
            );
            self.waiting = Some(Waiting {
                trigger,
                since: now,
            });
        }
    }

    /// A `targets` message from grounding: sets (or, when ambiguous, clears) its slots; if it
    /// answers the trigger being waited for, the held frames go on.
    /// `targets.trigger_stamp_ns` names the trigger it answers, when grounding set it.
    pub fn on_targets(&mut self, targets: &Targets, now: Instant) -> Vec<Targets> {
        let trigger_stamp_ns = targets.trigger_stamp_ns;
        if let Some(stamp) = trigger_stamp_ns
            && self
                .held
                .iter()
                .any(|h| matches!(h, Held::Trigger(t) if t.stamp_ns == stamp))
        {
            self.early.push((targets.clone(), stamp));
            return Vec::new();
        }
        for target in &targets.targets {
            self.apply(target, targets);
        }
        // The grounding's answer to the awaited trigger, grounded or not (an empty answer
        // names the trigger it gives up on).
        let answers = self
            .waiting
            .as_ref()
            .is_some_and(|w| match trigger_stamp_ns {
                Some(s) => s == w.trigger.stamp_ns,
                None => targets.slot(w.trigger.slot).is_some(),
            });
        if answers {
            self.waiting = None;
            return self.release(now);
        }
        Vec::new()
    }

    /// Gives up waiting once the deadline passed (the grounding failed or is too slow).
    pub fn on_timeout(&mut self, now: Instant) -> Vec<Targets> {
        match (&self.waiting, self.deadline()) {
            (Some(w), Some(deadline)) if now >= deadline => {
                tracing::warn!(
                    slot = w.trigger.slot,
                    keyword = w.trigger.keyword,
                    timeout_s = self.config.sync_timeout.as_secs_f64(),
                    held = self.held_frames(),
                    "no grounding for the trigger in time (it failed or is slow): tracking on \
                     without it"
                );
                self.counts.sync_timeouts += 1;
                self.waiting = None;
                self.release(now)
            }
            _ => Vec::new(),
        }
    }

    /// No grounding will come any more (the `targets` input closed, or the node stops):
    /// tracks every held frame.
    pub fn flush(&mut self, now: Instant) -> Vec<Targets> {
        self.sync = false;
        self.waiting = None;
        self.release(now)
    }

    /// Tracks held frames in order until the next held trigger.
    fn release(&mut self, now: Instant) -> Vec<Targets> {
        let mut out = Vec::new();
        while let Some(item) = self.held.pop_front() {
            match item {
                Held::Frame(frame) => out.extend(self.process(frame)),
                Held::Trigger(trigger) => {
                    if let Some(i) = self.early.iter().position(|(_, s)| *s == trigger.stamp_ns) {
                        let (targets, _) = self.early.remove(i);
                        for target in &targets.targets {
                            self.apply(target, &targets);
                        }
                    } else if self.sync {
                        self.waiting = Some(Waiting {
                            trigger,
                            since: now,
                        });
                        break;
                    }
                }
            }
        }
        out
    }

    fn apply(&mut self, target: &Target, targets: &Targets) {
        let slot = target.slot;
        match target.status {
            TargetStatus::Ambiguous | TargetStatus::Lost => {
                tracing::info!(
                    slot,
                    status = target.status.as_str(),
                    "slot cleared: its grounding is not to be acted on"
                );
                self.tracker.clear(slot);
                self.margins.remove(&slot);
                self.counts.ambiguous += 1;
                self.ambiguous.insert(slot, target.clone());
            }
            TargetStatus::Grounded | TargetStatus::Tracked | TargetStatus::Held => {
                self.ambiguous.remove(&slot);
                let named = self.recent.iter().rev().find(|r| {
                    targets.frame_seq.is_none_or(|s| s == r.seq) && r.stamp_ns == targets.stamp_ns
                });
                let (frame, on_named) = match named {
                    Some(r) => (r, true),
                    None => match self.recent.back() {
                        Some(r) => (r, false),
                        None => {
                            tracing::warn!(slot, "target dropped: no robot frame received yet");
                            self.counts.dropped += 1;
                            return;
                        }
                    },
                };
                if !on_named {
                    tracing::info!(
                        slot,
                        named_seq = ?targets.frame_seq,
                        used_seq = frame.seq,
                        "the grounded frame is no longer buffered: setting the target on the \
                         newest frame (raise FRAME_BUFFER, or connect `trigger` to sync)"
                    );
                }
                let (seq, stamp) = (frame.seq, frame.stamp_ns);
                let mask = Mask::from_rle(&target.mask);
                match self
                    .tracker
                    .set_target(slot, &frame.rgb, mask, target.point, stamp)
                {
                    Ok(()) => {
                        self.counts.targets_set += 1;
                        if on_named {
                            self.counts.set_on_named_frame += 1;
                        } else {
                            self.counts.set_on_newer_frame += 1;
                        }
                        self.margins.insert(slot, target.margin);
                        tracing::info!(slot, seq, score = target.score, "tracking slot");
                    }
                    Err(e) => {
                        self.counts.dropped += 1;
                        tracing::warn!(slot, seq, "target dropped: {e}");
                    }
                }
            }
        }
    }

    /// Tracks one frame; `None` (logged) when it does not decode.
    fn process(&mut self, frame: Image) -> Option<Targets> {
        let rgb = match frame.to_rgb8() {
            Ok(rgb) => rgb,
            Err(e) => {
                self.counts.dropped += 1;
                tracing::warn!(seq = frame.seq, "robot frame dropped: {e}");
                return None;
            }
        };
        self.counts.frames += 1;
        let tracked = match self.tracker.update(&rgb, frame.stamp_ns) {
            Ok(t) => t,
            Err(e) => {
                let slots: Vec<u8> = self.tracker.slots().collect();
                tracing::warn!(
                    seq = frame.seq,
                    ?slots,
                    "tracking failed, slots cleared: {e}"
                );
                for slot in slots {
                    self.tracker.clear(slot);
                    self.margins.remove(&slot);
                }
                Vec::new()
            }
        };
        let mut targets: Vec<Target> = tracked.iter().filter_map(|t| self.to_target(t)).collect();
        targets.extend(std::mem::take(&mut self.ambiguous).into_values());
        targets.sort_by_key(|t| t.slot);
        self.recent.push_back(Recent {
            seq: frame.seq,
            stamp_ns: frame.stamp_ns,
            rgb,
        });
        while self.recent.len() > self.config.frame_buffer {
            self.recent.pop_front();
        }
        self.counts.sent += 1;
        Some(Targets {
            targets,
            stamp_ns: frame.stamp_ns,
            frame_seq: Some(frame.seq),
            trigger_stamp_ns: None,
        })
    }

    fn to_target(&self, t: &TrackedTarget) -> Option<Target> {
        let mask = match t.mask.to_rle() {
            Ok(m) => m,
            Err(e) => {
                tracing::warn!(slot = t.slot, "tracked mask cannot be encoded: {e}");
                return None;
            }
        };
        Some(Target {
            slot: t.slot,
            status: t.status,
            mask,
            bbox: t.bbox,
            point: t.point.filter(|p| p.is_finite()),
            point_in_mask: t.point_in_mask,
            score: if t.score.is_finite() { t.score } else { 0.0 },
            margin: self.margins.get(&t.slot).copied().unwrap_or(0.0),
            stamp_ns: t.last_seen_ns,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    use gaze2act_messages::{PixelPoint, RleMask};
    use gaze2act_perception::TrackerConfig;

    const W: u32 = 96;
    const H: u32 = 72;
    const FRAME_NS: u64 = 100_000_000;

    /// A textured background with a red square at `x0` (16×16 px from row 24).
    fn rgb(x0: u32) -> Vec<u8> {
        let mut data = Vec::with_capacity((W * H * 3) as usize);
        for y in 0..H {
            for x in 0..W {
                let inside = (x0..x0 + 16).contains(&x) && (24..40).contains(&y);
                let px = if inside {
                    [220, 30 + ((x + y) % 7) as u8 * 4, 30]
                } else {
                    let v = 90 + ((x * 7 + y * 13) % 40) as u8;
                    [v, v, v + 10]
                };
                data.extend_from_slice(&px);
            }
        }
        data
    }

    fn frame(seq: u64) -> Image {
        // The square moves 2 px per frame.
        Image::from_rgb8(W, H, rgb(20 + 2 * seq as u32), "robot", seq * FRAME_NS, seq)
    }

    /// `targets` as grounding's answer to the trigger stamped `trigger_stamp_ns`.
    fn answering(mut targets: Targets, trigger_stamp_ns: u64) -> Targets {
        targets.trigger_stamp_ns = Some(trigger_stamp_ns);
        targets
    }

    fn grounded(seq: u64, slot: u8, status: TargetStatus) -> Targets {
        let x0 = 20 + 2 * seq as u32;
        let bits: Vec<u8> = (0..W * H)
            .map(|i| u8::from((x0..x0 + 16).contains(&(i % W)) && (24..40).contains(&(i / W))))
            .collect();
        let mask = RleMask::from_bitmap(W, H, &bits).expect("mask");
        Targets {
            targets: vec![Target {
                slot,
                status,
                bbox: mask.bbox().expect("bbox"),
                mask,
                point: Some(PixelPoint::new(x0 as f32 + 8.0, 32.0)),
                point_in_mask: true,
                score: 0.9,
                margin: 0.1,
                stamp_ns: seq * FRAME_NS,
            }],
            stamp_ns: seq * FRAME_NS,
            frame_seq: Some(seq),
            trigger_stamp_ns: None,
        }
    }

    fn trigger(seq: u64, slot: u8) -> Trigger {
        Trigger {
            keyword: "handover".into(),
            slot,
            stamp_ns: seq * FRAME_NS,
        }
    }

    fn tracking(sync: bool, config: TrackingConfig) -> Tracking {
        let tracker = MaskTracker::new(TrackerConfig::default()).expect("tracker");
        Tracking::new(config, tracker, sync)
    }

    fn statuses(out: &[Targets], slot: u8) -> Vec<Option<TargetStatus>> {
        out.iter().map(|t| t.slot(slot).map(|t| t.status)).collect()
    }

    #[test]
    fn in_sync_mode_frames_wait_for_the_grounding_and_are_all_tracked() {
        let now = Instant::now();
        let mut t = tracking(true, TrackingConfig::default());
        let mut out = Vec::new();
        for seq in 0..3 {
            out.extend(t.on_frame(frame(seq)));
        }
        assert_eq!(out.len(), 3, "one message per frame");
        assert!(out.iter().all(|m| m.targets.is_empty()));
        t.on_trigger(trigger(2, 0), now);
        for seq in 3..8 {
            assert!(t.on_frame(frame(seq)).is_empty(), "held");
        }
        assert_eq!(t.held_frames(), 5);
        let released = t.on_targets(
            &answering(grounded(2, 0, TargetStatus::Grounded), 2 * FRAME_NS),
            now,
        );
        assert_eq!(
            released.iter().map(|m| m.frame_seq).collect::<Vec<_>>(),
            (3..8).map(Some).collect::<Vec<_>>()
        );
        assert_eq!(statuses(&released, 0), vec![Some(TargetStatus::Tracked); 5]);
        // The square moved 10 px from the grounded frame: the tracked box followed it.
        let last = released[4].slot(0).expect("slot 0");
        assert!((last.bbox.x0 as i64 - 34).abs() <= 2, "{:?}", last.bbox);
        assert_eq!(last.margin, 0.1);
        assert_eq!(
            (t.counts.set_on_named_frame, t.counts.set_on_newer_frame),
            (1, 0)
        );
        // Not waiting any more: frames go straight through.
        assert_eq!(t.on_frame(frame(8)).len(), 1);
    }

    #[test]
    fn a_grounding_for_a_trigger_still_held_waits_for_its_frames() {
        let now = Instant::now();
        let mut t = tracking(true, TrackingConfig::default());
        t.on_frame(frame(0));
        // A trigger whose grounding never comes, then a real one.
        t.on_trigger(trigger(0, 1), now);
        t.on_frame(frame(1));
        t.on_trigger(trigger(1, 0), now);
        t.on_frame(frame(2));
        // The second trigger's grounding arrives first: kept until the frames reach it.
        let g = answering(grounded(1, 0, TargetStatus::Grounded), FRAME_NS);
        assert!(t.on_targets(&g, now).is_empty());
        let out = t.on_timeout(now + Duration::from_secs(11));
        assert_eq!(statuses(&out, 0), vec![None, Some(TargetStatus::Tracked)]);
        assert_eq!(t.counts.set_on_named_frame, 1);
        assert!(t.deadline().is_none());
    }

    #[test]
    fn a_not_grounded_answer_releases_the_frames_at_once() {
        let now = Instant::now();
        let mut t = tracking(true, TrackingConfig::default());
        t.on_frame(frame(0));
        t.on_trigger(trigger(0, 0), now);
        for seq in 1..4 {
            assert!(t.on_frame(frame(seq)).is_empty(), "held");
        }
        // The grounding's empty answer names the trigger it gives up on.
        let none = Targets {
            targets: Vec::new(),
            stamp_ns: 0,
            frame_seq: None,
            trigger_stamp_ns: Some(0),
        };
        let released = t.on_targets(&none, now);
        assert_eq!(
            released.iter().map(|m| m.frame_seq).collect::<Vec<_>>(),
            (1..4).map(Some).collect::<Vec<_>>()
        );
        assert!(t.deadline().is_none(), "no longer waiting");
    }

    #[test]
    fn an_ambiguous_grounding_clears_the_slot_and_is_forwarded_once() {
        let now = Instant::now();
        let mut t = tracking(false, TrackingConfig::default());
        t.on_frame(frame(0));
        t.on_targets(&grounded(0, 0, TargetStatus::Grounded), now);
        let out = t.on_frame(frame(1));
        assert_eq!(statuses(&out, 0), vec![Some(TargetStatus::Tracked)]);
        t.on_targets(&grounded(1, 0, TargetStatus::Ambiguous), now);
        let mut out = t.on_frame(frame(2));
        out.extend(t.on_frame(frame(3)));
        assert_eq!(statuses(&out, 0), vec![Some(TargetStatus::Ambiguous), None]);
    }

    #[test]
    fn a_grounding_that_never_comes_times_out() {
        let now = Instant::now();
        let config = TrackingConfig {
            sync_timeout: Duration::from_millis(50),
            ..TrackingConfig::default()
        };
        let mut t = tracking(true, config);
        t.on_frame(frame(0));
        t.on_trigger(trigger(0, 0), now);
        assert!(t.on_frame(frame(1)).is_empty());
        t.on_trigger(trigger(1, 1), now);
        assert_eq!(t.deadline(), Some(now + Duration::from_millis(50)));
        assert!(t.on_timeout(now).is_empty(), "not yet");
        let out = t.on_timeout(now + Duration::from_millis(60));
        assert_eq!(out.len(), 1);
        assert_eq!(t.counts.sync_timeouts, 1);
        // The second trigger was queued behind the first: now it is waited for.
        assert!(t.deadline().is_some());
        assert!(t.on_frame(frame(2)).is_empty());
        assert_eq!(t.flush(now).len(), 1);
        assert!(t.deadline().is_none());
    }

    #[test]
    fn a_late_grounding_is_set_on_the_named_frame_or_else_the_newest() {
        let now = Instant::now();
        let config = TrackingConfig {
            frame_buffer: 2,
            ..TrackingConfig::default()
        };
        let mut t = tracking(false, config);
        for seq in 0..4 {
            t.on_frame(frame(seq));
        }
        t.on_targets(&grounded(2, 0, TargetStatus::Grounded), now);
        assert_eq!(t.counts.set_on_named_frame, 1);
        t.on_targets(&grounded(0, 1, TargetStatus::Grounded), now);
        assert_eq!(t.counts.set_on_newer_frame, 1);
        let out = t.on_frame(frame(4));
        assert!(out[0].slot(0).is_some() && out[0].slot(1).is_some());
    }

    #[test]
    fn bad_frames_and_masks_are_dropped_not_fatal() {
        let now = Instant::now();
        let mut t = tracking(false, TrackingConfig::default());
        // No frame yet: nothing to set the target on.
        t.on_targets(&grounded(0, 0, TargetStatus::Grounded), now);
        assert_eq!(t.counts.dropped, 1);
        let mut bad = frame(0);
        bad.data.truncate(10);
        assert!(t.on_frame(bad).is_empty());
        // A mask of another size than the frame.
        t.on_frame(Image::from_rgb8(
            W / 2,
            H / 2,
            vec![0; (W * H * 3 / 4) as usize],
            "robot",
            0,
            0,
        ));
        t.on_targets(&grounded(0, 0, TargetStatus::Grounded), now);
        assert_eq!(t.counts.dropped, 3);
        assert_eq!(t.on_frame(frame(1)).len(), 1);
    }
}
