//! The matcher's features and whole objects of a recent robot frame, computed on a worker thread between
//! triggers, so that a trigger pays only for the ego side and the matching (see
//! `docs/ARCHITECTURE.md`, "Grounding").
//!
//! Robot frames arrive at 30 Hz and a frame's features take longer than a frame period on a
//! 2-core CPU, so the worker takes a frame only when it is idle; frames in between are skipped.
//! A trigger uses the prepared frame when it is recent enough, else the latest frame and
//! computes its features itself.

use std::sync::mpsc::{Receiver, SyncSender, TrySendError};
use std::sync::{Arc, Mutex};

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
}

impl PreparedRobot {
    /// Starts the worker; `None` when the grounder has no matcher (nothing to prepare).
    pub fn start(grounder: Arc<Grounder>) -> Option<Self> {
        if !grounder.has_matcher() {
            return None;
        }
        // Capacity 0: a send succeeds only while the worker waits for a frame.
        let (to_worker, frames) = std::sync::mpsc::sync_channel::<Image>(0);
        let latest = Arc::new(Mutex::new(None));
        let slot = Arc::clone(&latest);
        std::thread::Builder::new()
            .name("prepare-robot".into())
            .spawn(move || work(&grounder, &frames, &slot))
            .ok()?;
        Some(Self { to_worker, latest })
    }

    /// Hands `frame` to the worker if it is idle (otherwise it is skipped).
    pub fn offer(&self, frame: &Image) {
        match self.to_worker.try_send(frame.clone()) {
            Ok(()) | Err(TrySendError::Full(_)) => {}
            Err(TrySendError::Disconnected(_)) => {
                tracing::debug!("robot feature worker has stopped")
            }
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

fn work(grounder: &Grounder, frames: &Receiver<Image>, slot: &Mutex<Option<Arc<PreparedFrame>>>) {
    for frame in frames {
        let rgb = match frame.to_rgb8() {
            Ok(rgb) => rgb,
            Err(e) => {
                tracing::debug!(seq = frame.seq, "robot frame not prepared: {e}");
                continue;
            }
        };
        match grounder.prepare_matches(&rgb) {
            Ok(Some(features)) => {
                *slot.lock().unwrap_or_else(|p| p.into_inner()) =
                    Some(Arc::new(PreparedFrame { frame, features }));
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
        assert!(PreparedRobot::start(grounder).is_none());
    }

    #[test]
    fn the_worker_prepares_offered_frames_and_skips_while_busy() {
        let config = GroundingConfig {
            matcher: MatcherConfig::Xfeat(LearnedMatcherConfig::default()),
            ..GroundingConfig::default()
        };
        let grounder =
            Arc::new(Grounder::new(config).expect("xfeat weights (run scripts/setup.sh)"));
        let prepared = PreparedRobot::start(grounder).expect("a worker");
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
