//! The matcher's features and whole objects of a recent robot frame, computed on a worker thread between
//! triggers, so that a trigger pays only for the ego side and the matching (see
//! `docs/ARCHITECTURE.md`, "Grounding").
//!
//! Robot frames arrive at 30 Hz and a frame's features take longer than a frame period on a
//! 2-core CPU, so the worker takes a frame only when it is idle; frames in between are skipped.
//! A trigger uses the prepared frame when it is recent enough, else the latest frame and
//! computes its features itself. When preparing one frame takes longer than that
//! (`MAX_PREPARED_LAG_S`: a learned segmenter's automatic mode on a 2-core CPU), no prepared
//! frame could ever be used, so the worker stops rather than hold a core the policy needs.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, TrySendError};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use gaze2act_messages::Image;
use gaze2act_perception::{Grounder, PreparedMatches};

/// One robot frame with its matcher features and whole objects.
pub struct PreparedFrame {
    pub frame: Image,
    pub features: PreparedMatches,
}

pub struct PreparedRobot {
    to_worker: SyncSender<Image>,
    latest: Arc<Mutex<Option<Arc<PreparedFrame>>>>,
    /// The worker waits for a frame (so a frame is copied only for it to take; never again
    /// once it has stopped).
    idle: Arc<AtomicBool>,
}

impl PreparedRobot {
    /// Starts the worker; `None` when the grounder has no matcher (nothing to prepare).
    /// `max_lag`: the oldest prepared frame a trigger takes (the worker stops when it cannot
    /// keep up with it).
    pub fn start(grounder: Arc<Grounder>, max_lag: Duration) -> Option<Self> {
        if !grounder.has_matcher() {
            return None;
        }
        // Capacity 0: a send succeeds only while the worker waits for a frame.
        let (to_worker, frames) = std::sync::mpsc::sync_channel::<Image>(0);
        let latest = Arc::new(Mutex::new(None));
        let slot = Arc::clone(&latest);
        let idle = Arc::new(AtomicBool::new(false));
        let waiting = Arc::clone(&idle);
        std::thread::Builder::new()
            .name("prepare-robot".into())
            .spawn(move || {
                work(&grounder, &frames, &slot, &waiting, max_lag);
                waiting.store(false, Ordering::Release);
            })
            .ok()?;
        Some(Self {
            to_worker,
            latest,
            idle,
        })
    }

    /// Hands `frame` to the worker if it is idle (otherwise it is skipped). A stopped worker
    /// has said why; frames then go nowhere.
    pub fn offer(&self, frame: &Image) {
        if !self.idle.load(Ordering::Acquire) {
            return;
        }
        match self.to_worker.try_send(frame.clone()) {
            // Full: it became busy in between; Disconnected: it has just stopped.
            Ok(()) | Err(TrySendError::Full(_) | TrySendError::Disconnected(_)) => {}
        }
    }

    /// The most recently prepared frame.
    pub fn latest(&self) -> Option<Arc<PreparedFrame>> {
        self.latest
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .clone()
    }
}

/// Consecutive preparations slower than the lag a trigger accepts before the worker stops (one
/// slow call can be a cold start or a busy moment).
const SLOW_RUNS: u32 = 3;

fn work(
    grounder: &Grounder,
    frames: &Receiver<Image>,
    slot: &Mutex<Option<Arc<PreparedFrame>>>,
    idle: &AtomicBool,
    max_lag: Duration,
) {
    let mut slow = 0;
    loop {
        idle.store(true, Ordering::Release);
        let Ok(frame) = frames.recv() else { return };
        idle.store(false, Ordering::Release);
        let rgb = match frame.to_rgb8() {
            Ok(rgb) => rgb,
            Err(e) => {
                tracing::debug!(seq = frame.seq, "robot frame not prepared: {e}");
                continue;
            }
        };
        let started = Instant::now();
        match grounder.prepare_matches(&rgb) {
            Ok(Some(features)) => {
                *slot.lock().unwrap_or_else(|p| p.into_inner()) =
                    Some(Arc::new(PreparedFrame { frame, features }));
                let took = started.elapsed();
                slow = if took > max_lag { slow + 1 } else { 0 };
                if slow == SLOW_RUNS {
                    tracing::warn!(
                        "preparing a robot frame takes {} ms, longer than MAX_PREPARED_LAG_S \
                         ({} ms), so no prepared frame would ever be \
                         used: the worker stops and each trigger computes the robot side \
                         itself (raise MAX_PREPARED_LAG_S to keep preparing)",
                        took.as_millis(),
                        max_lag.as_millis()
                    );
                    return;
                }
            }
            Ok(None) => return,
            Err(e) => tracing::warn!(seq = frame.seq, "robot frame features failed: {e}"),
        }
    }
}

#[cfg(test)]
mod tests {
    use std::time::{Duration, Instant};

    use gaze2act_perception::GroundingConfig;
    use gaze2act_perception::matching::{LearnedMatcherConfig, MatcherConfig};

    use super::*;

    /// A textured 320×240 frame (the worker needs keypoints to find).
    fn frame(seq: u64) -> Image {
        let (w, h) = (320u32, 240u32);
        let data = (0..w * h)
            .flat_map(|i| {
                let (x, y) = (i % w, i / w);
                let v = (((x / 12 + y / 9) % 2) * 160 + (x * 7 + y * 3) % 64) as u8;
                [v, v / 2, 255 - v]
            })
            .collect();
        Image::from_rgb8(w, h, data, "robot/head", seq * 33_000_000, seq)
    }

    #[test]
    fn without_a_matcher_there_is_no_worker() {
        let grounder =
            Arc::new(Grounder::new(GroundingConfig::default()).expect("default grounder"));
        assert!(PreparedRobot::start(grounder, Duration::from_secs(1)).is_none());
    }

    fn xfeat_grounder() -> Arc<Grounder> {
        let config = GroundingConfig {
            matcher: MatcherConfig::Xfeat(LearnedMatcherConfig::default()),
            ..GroundingConfig::default()
        };
        Arc::new(Grounder::new(config).expect("xfeat weights (run scripts/setup.sh)"))
    }

    #[test]
    fn the_worker_prepares_offered_frames_and_skips_while_busy() {
        let prepared =
            PreparedRobot::start(xfeat_grounder(), Duration::from_secs(60)).expect("a worker");
        assert!(prepared.latest().is_none());
        offer_until_prepared(&prepared, &frame(1));
        let p = prepared.latest().expect("prepared");
        assert_eq!(p.features.dimensions(), (320, 240));
        assert!(p.features.image.keypoints > 16, "{:?}", p.features.image);
        // Offers of a burst of frames return at once; the last one offered while idle wins.
        let started = Instant::now();
        for seq in 2..40 {
            prepared.offer(&frame(seq));
        }
        assert!(
            started.elapsed() < Duration::from_millis(500),
            "offer blocked"
        );
        offer_until_prepared(&prepared, &frame(40));
        // A frame that does not decode is skipped, the worker keeps going.
        let mut broken = frame(41);
        broken.data.truncate(10);
        prepared.offer(&broken);
        offer_until_prepared(&prepared, &frame(42));
    }

    #[test]
    fn a_worker_slower_than_the_accepted_lag_stops() {
        // No preparation takes under a nanosecond: after SLOW_RUNS frames the worker is gone.
        let prepared =
            PreparedRobot::start(xfeat_grounder(), Duration::from_nanos(1)).expect("a worker");
        let deadline = Instant::now() + Duration::from_secs(60);
        let mut seq = 0;
        loop {
            seq += 1;
            match prepared.to_worker.try_send(frame(seq)) {
                Err(TrySendError::Disconnected(_)) => break,
                Ok(()) | Err(TrySendError::Full(_)) => {}
            }
            assert!(
                Instant::now() < deadline,
                "the worker is still taking frames"
            );
            std::thread::sleep(Duration::from_millis(20));
        }
        // Offers go nowhere (not even copied) and return at once; the last prepared frame
        // stays readable.
        assert!(!prepared.idle.load(Ordering::Acquire));
        prepared.offer(&frame(seq + 1));
        assert!(prepared.latest().is_some());
    }

    /// Offers `frame` until the worker has prepared it (it takes one only when idle).
    fn offer_until_prepared(prepared: &PreparedRobot, frame: &Image) {
        let deadline = Instant::now() + Duration::from_secs(60);
        while prepared.latest().is_none_or(|p| p.frame.seq != frame.seq) {
            prepared.offer(frame);
            assert!(
                Instant::now() < deadline,
                "frame {} was not prepared within 60 s",
                frame.seq
            );
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}
