//! What the grounding node remembers between triggers, and how a trigger picks its inputs — plain
//! data, no dora, so that the choice is unit-tested.
//!
//! - Ego frames: a ring buffer of the last `ego_buffer` frames, kept encoded (a JPEG is ~40 kB, a
//!   raw 1408² frame 6 MB) and decoded only for the one a trigger selects.
//! - Gaze: the [`GazeHistory`] that the fixation detector reads.
//! - Robot frame: the latest one, kept encoded.

use std::collections::VecDeque;
use std::time::Duration;

use gaze2act_messages::{Gaze, Image, Trigger};
use gaze2act_perception::fixation::{Fixation, FixationConfig, GazeHistory, GazePoint, NoFixation};

/// Node-level settings (env vars, see README).
#[derive(Debug, Clone, PartialEq)]
pub struct SessionConfig {
    /// Ego frames kept (env `EGO_BUFFER`, default 60: 2 s of Aria RGB at 30 Hz).
    pub ego_buffer: usize,
    /// The ego frame used may be at most this much older than the fixation's end
    /// (env `MAX_EGO_AGE_S`, default 0.5 s).
    pub max_ego_age: Duration,
    /// The robot frame may be at most this much older than the trigger (env `MAX_ROBOT_AGE_S`,
    /// default 1 s); an older one means the robot camera stalled.
    pub max_robot_age: Duration,
}

impl Default for SessionConfig {
    fn default() -> Self {
        Self {
            ego_buffer: 60,
            max_ego_age: Duration::from_millis(500),
            max_robot_age: Duration::from_secs(1),
        }
    }
}

/// Why a trigger could not be grounded; the message names what was missing.
#[derive(Debug, Clone, PartialEq)]
pub enum Missing {
    Fixation(NoFixation),
    EgoFrame(String),
    RobotFrame(String),
}

impl std::fmt::Display for Missing {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Missing::Fixation(why) => write!(f, "no fixation: {why}"),
            Missing::EgoFrame(why) => write!(f, "no ego frame: {why}"),
            Missing::RobotFrame(why) => write!(f, "no robot frame: {why}"),
        }
    }
}

/// The inputs a trigger selected: the fixation, the ego frame it was made on, the robot frame
/// to ground it in.
#[derive(Debug, Clone, Copy)]
pub struct Selection<'a> {
    pub fixation: Fixation,
    pub ego: &'a Image,
    /// Whether `ego` is the frame named by the fixation's `ego_seq` (else: nearest earlier stamp).
    pub ego_by_seq: bool,
    pub robot: &'a Image,
}

/// The node's memory.
#[derive(Debug)]
pub struct Session {
    config: SessionConfig,
    ego: VecDeque<Image>,
    gaze: GazeHistory,
    robot: Option<Image>,
}

fn ns(d: Duration) -> u64 {
    u64::try_from(d.as_nanos()).unwrap_or(u64::MAX)
}

fn seconds(ns: u64) -> f64 {
    ns as f64 * 1e-9
}

impl Session {
    pub fn new(config: SessionConfig, fixation: FixationConfig) -> Self {
        Self {
            ego: VecDeque::with_capacity(config.ego_buffer.min(1024)),
            config,
            gaze: GazeHistory::new(fixation),
            robot: None,
        }
    }

    /// Keeps an ego frame, dropping the oldest beyond `ego_buffer`. A frame whose stamp goes
    /// back in time (a replay restarted, the device rebooted) starts the buffer over.
    pub fn push_ego(&mut self, frame: Image) {
        if self
            .ego
            .back()
            .is_some_and(|last| last.stamp_ns > frame.stamp_ns)
        {
            tracing::info!(
                seq = frame.seq,
                "ego frame stamps went back in time: clearing the ego buffer"
            );
            self.ego.clear();
        }
        self.ego.push_back(frame);
        while self.ego.len() > self.config.ego_buffer.max(1) {
            self.ego.pop_front();
        }
    }

    /// Adds a gaze sample; returns whether it was kept (see [`GazeHistory::push`]).
    pub fn push_gaze(&mut self, gaze: &Gaze) -> bool {
        self.gaze.push(GazePoint {
            point: gaze.point,
            stamp_ns: gaze.stamp_ns,
            confidence: gaze.confidence,
            ego_seq: gaze.ego_seq,
        })
    }

    /// Replaces the latest robot frame.
    pub fn push_robot(&mut self, frame: Image) {
        self.robot = Some(frame);
    }

    /// The newest robot frame.
    pub fn latest_robot(&self) -> Option<&Image> {
        self.robot.as_ref()
    }

    pub fn ego_frames(&self) -> usize {
        self.ego.len()
    }

    /// Picks the fixation held at the trigger, the ego frame it belongs to and the latest robot
    /// frame; or says what is missing.
    pub fn select(&self, trigger: &Trigger) -> Result<Selection<'_>, Missing> {
        let fixation = self
            .gaze
            .fixation_at(trigger.stamp_ns)
            .map_err(Missing::Fixation)?;
        let (ego, ego_by_seq) = self.ego_frame_for(&fixation)?;
        let robot = self.robot.as_ref().ok_or_else(|| {
            Missing::RobotFrame("none received yet (is robot_image connected?)".into())
        })?;
        self.check_robot_age(trigger, robot)?;
        Ok(Selection {
            fixation,
            ego,
            ego_by_seq,
            robot,
        })
    }

    /// [`Self::select`] with `robot` as the robot frame (one whose features are ready), when it
    /// is recent enough for the trigger.
    pub fn select_with<'a>(
        &'a self,
        trigger: &Trigger,
        robot: &'a Image,
    ) -> Result<Selection<'a>, Missing> {
        let mut selection = self.select(trigger)?;
        self.check_robot_age(trigger, robot)?;
        selection.robot = robot;
        Ok(selection)
    }

    fn check_robot_age(&self, trigger: &Trigger, robot: &Image) -> Result<(), Missing> {
        let age = trigger.stamp_ns.saturating_sub(robot.stamp_ns);
        if age > ns(self.config.max_robot_age) {
            return Err(Missing::RobotFrame(format!(
                "the latest (seq {}) is {:.2} s older than the trigger, more than MAX_ROBOT_AGE_S \
                 {:.2} s",
                robot.seq,
                seconds(age),
                self.config.max_robot_age.as_secs_f64()
            )));
        }
        Ok(())
    }

    /// The frame named by the fixation's `ego_seq`, else the newest one stamped at or before the
    /// fixation's end (and not older than `max_ego_age`).
    fn ego_frame_for(&self, fixation: &Fixation) -> Result<(&Image, bool), Missing> {
        if let Some(seq) = fixation.ego_seq
            && let Some(frame) = self.ego.iter().rev().find(|f| f.seq == seq)
        {
            return Ok((frame, true));
        }
        let Some(frame) = self
            .ego
            .iter()
            .rev()
            .find(|f| f.stamp_ns <= fixation.end_ns)
        else {
            return Err(Missing::EgoFrame(match self.ego.front() {
                None => "none received yet (is ego_image connected?)".into(),
                Some(oldest) => format!(
                    "the fixation ended at {:.3} s but the oldest of the {} buffered frames is \
                     from {:.3} s (raise EGO_BUFFER?)",
                    seconds(fixation.end_ns),
                    self.ego.len(),
                    seconds(oldest.stamp_ns)
                ),
            }));
        };
        let age = fixation.end_ns - frame.stamp_ns;
        if age > ns(self.config.max_ego_age) {
            return Err(Missing::EgoFrame(format!(
                "the newest frame before the fixation's end (seq {}) is {:.2} s older than it, \
                 more than MAX_EGO_AGE_S {:.2} s",
                frame.seq,
                seconds(age),
                self.config.max_ego_age.as_secs_f64()
            )));
        }
        Ok((frame, false))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use gaze2act_messages::PixelPoint;

    const MS: u64 = 1_000_000;

    fn frame(seq: u64, stamp_ms: u64) -> Image {
        Image::from_rgb8(2, 2, vec![0; 12], "cam", stamp_ms * MS, seq)
    }

    fn gaze(stamp_ms: u64, u: f32, ego_seq: Option<u64>) -> Gaze {
        Gaze {
            point: PixelPoint::new(u, 10.0),
            stamp_ns: stamp_ms * MS,
            confidence: Some(0.9),
            ego_seq,
            frame_id: None,
        }
    }

    fn trigger(stamp_ms: u64) -> Trigger {
        Trigger {
            keyword: "handover".into(),
            slot: 0,
            stamp_ns: stamp_ms * MS,
        }
    }

    /// Ten frames at 10 Hz with a steady gaze on each.
    fn steady(config: SessionConfig, with_seq: bool) -> Session {
        let mut s = Session::new(config, FixationConfig::default());
        for i in 0..10 {
            s.push_ego(frame(i, i * 100));
            s.push_gaze(&gaze(i * 100, 50.0, with_seq.then_some(i)));
            s.push_robot(frame(1000 + i, i * 100));
        }
        s
    }

    #[test]
    fn the_trigger_picks_the_fixations_ego_frame_and_the_latest_robot_frame() {
        let s = steady(SessionConfig::default(), true);
        let sel = s.select(&trigger(900)).expect("selection");
        assert_eq!(
            (sel.ego.seq, sel.ego_by_seq, sel.robot.seq),
            (9, true, 1009)
        );
        assert_eq!(sel.fixation.point, PixelPoint::new(50.0, 10.0));
        // An earlier trigger: the fixation ends at its time, so an earlier ego frame.
        let sel = s.select(&trigger(450)).expect("selection");
        assert_eq!(sel.ego.seq, 4);
    }

    #[test]
    fn without_ego_seq_the_nearest_earlier_frame_is_used() {
        let s = steady(SessionConfig::default(), false);
        let sel = s.select(&trigger(950)).expect("selection");
        assert_eq!((sel.ego.seq, sel.ego_by_seq), (9, false));
    }

    #[test]
    fn the_ring_buffer_keeps_the_newest_frames() {
        let config = SessionConfig {
            ego_buffer: 3,
            ..SessionConfig::default()
        };
        let s = steady(config, true);
        assert_eq!(s.ego_frames(), 3);
        // The fixation's frame (seq 9) is kept; a trigger whose fixation ended at frame 4 finds
        // only newer frames.
        assert!(s.select(&trigger(900)).is_ok());
        let err = s.select(&trigger(450)).expect_err("frame 4 is gone");
        assert!(
            matches!(&err, Missing::EgoFrame(m) if m.contains("EGO_BUFFER")),
            "{err}"
        );
        // Stamps going back in time start over.
        let mut s = steady(SessionConfig::default(), true);
        s.push_ego(frame(0, 0));
        assert_eq!(s.ego_frames(), 1);
    }

    #[test]
    fn each_missing_input_is_named() {
        let mut s = Session::new(SessionConfig::default(), FixationConfig::default());
        let err = s.select(&trigger(100)).expect_err("nothing yet");
        assert!(
            matches!(err, Missing::Fixation(NoFixation::NoSamples(_))),
            "{err}"
        );
        for i in 0..5 {
            s.push_gaze(&gaze(i * 50, 50.0, Some(i)));
        }
        let err = s.select(&trigger(200)).expect_err("no ego frame");
        assert!(
            err.to_string().starts_with("no ego frame: none received"),
            "{err}"
        );
        s.push_ego(frame(3, 150));
        let err = s.select(&trigger(200)).expect_err("no robot frame");
        assert!(err.to_string().starts_with("no robot frame: none"), "{err}");
        s.push_robot(frame(7, 0));
        assert!(s.select(&trigger(200)).is_ok());
        let err = s.select(&trigger(1_300)).expect_err("stale robot frame");
        // (the fixation is stale too by then; the fixation is checked first)
        assert!(matches!(err, Missing::Fixation(_)), "{err}");
        for i in 5..30 {
            s.push_gaze(&gaze(i * 50, 50.0, None));
        }
        s.push_ego(frame(20, 1_450));
        let err = s.select(&trigger(1_450)).expect_err("stale robot frame");
        assert!(err.to_string().contains("MAX_ROBOT_AGE_S"), "{err}");
    }

    #[test]
    fn a_moving_gaze_is_no_fixation() {
        let mut s = Session::new(SessionConfig::default(), FixationConfig::default());
        for i in 0..10 {
            s.push_ego(frame(i, i * 30));
            s.push_gaze(&gaze(i * 30, i as f32 * 40.0, Some(i)));
        }
        let err = s.select(&trigger(270)).expect_err("saccading");
        assert!(
            matches!(err, Missing::Fixation(NoFixation::NotHeld { .. })),
            "{err}"
        );
    }
}
