//! Demonstrations from recorded sessions (`dataset.source: recordings`): MCAP files the recorder
//! wrote with the prompted frames, the tracked targets and the robot state.
//!
//! Each prompted frame with a robot state from the same moment (within `max_skew_ms`) and
//! `action_horizon` later states becomes one demonstration: the observation at the frame, and
//! as actions the joint positions the robot went through next (the demonstrator's motion, as
//! LeRobot and GR00T build chunks from teleoperation). The targets are the latest `targets`
//! message of that frame or before it. The last `eval_fraction` of each file (in time) is held
//! out, so that held-out frames are not neighbours of training ones.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use gaze2act_messages::{Image, Message, RobotState, Targets};
use gaze2act_policy::messages::{check_state_layout, observation};
use gaze2act_policy::{Demonstration, InputsConfig};
use gaze2act_recording::{RecordedMessage, RecordingReader};
use serde::{Deserialize, Serialize};

/// `dataset:` settings for recordings; every key but `paths` optional.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RecordingsConfig {
    /// MCAP files (relative to the config file's folder).
    pub paths: Vec<PathBuf>,
    /// The instruction where the recording has no `instruction` message yet.
    pub instruction: String,
    pub image_topic: String,
    pub targets_topic: String,
    pub state_topic: String,
    pub instruction_topic: String,
    /// Frame and state stamps further apart than this are not one moment.
    pub max_skew_ms: f64,
    /// Use every n-th usable frame (neighbouring frames are near duplicates).
    pub stride: usize,
    /// Share of each file (its end) held out for scoring.
    pub eval_fraction: f64,
}

impl Default for RecordingsConfig {
    fn default() -> Self {
        Self {
            paths: Vec::new(),
            instruction: "pick up the object".into(),
            image_topic: "prompted_image".into(),
            targets_topic: "targets".into(),
            state_topic: "robot_state".into(),
            instruction_topic: "instruction".into(),
            max_skew_ms: 100.0,
            stride: 1,
            eval_fraction: 0.2,
        }
    }
}

/// What loading found, per run.
#[derive(Debug, Default, Serialize)]
pub struct RecordingsReport {
    pub source: &'static str,
    pub files: usize,
    pub frames: usize,
    pub demonstrations: usize,
    /// Frames without a robot state within `max_skew_ms`.
    pub no_state: usize,
    /// Frames whose state is followed by fewer than `action_horizon` states.
    pub no_future: usize,
    /// Messages that did not decode (each logged with the reason).
    pub undecodable: usize,
}

pub struct Loaded {
    pub train: Vec<Demonstration>,
    pub eval: Vec<Demonstration>,
    pub report: RecordingsReport,
}

pub fn load(
    config: &RecordingsConfig,
    horizon: usize,
    inputs: &InputsConfig,
    base_dir: Option<&Path>,
) -> Result<Loaded> {
    if config.paths.is_empty() {
        bail!("dataset.paths: list at least one MCAP recording");
    }
    if !(0.0..1.0).contains(&config.eval_fraction) {
        bail!("dataset.eval_fraction must be in [0, 1)");
    }
    let mut loaded = Loaded {
        train: Vec::new(),
        eval: Vec::new(),
        report: RecordingsReport {
            source: "recordings",
            ..RecordingsReport::default()
        },
    };
    for path in &config.paths {
        let path = match base_dir {
            Some(dir) if path.is_relative() => dir.join(path),
            _ => path.clone(),
        };
        let mut demos = load_file(&path, config, horizon, inputs, &mut loaded.report)
            .with_context(|| format!("dataset {}", path.display()))?;
        let held = (demos.len() as f64 * config.eval_fraction).round() as usize;
        loaded.eval.extend(demos.split_off(demos.len() - held));
        loaded.train.extend(demos);
        loaded.report.files += 1;
    }
    loaded.report.demonstrations = loaded.train.len() + loaded.eval.len();
    Ok(loaded)
}

fn load_file(
    path: &Path,
    config: &RecordingsConfig,
    horizon: usize,
    inputs: &InputsConfig,
    report: &mut RecordingsReport,
) -> Result<Vec<Demonstration>> {
    let (mut messages, damage) = RecordingReader::open(path)?.read_all()?;
    if let Some(d) = damage {
        tracing::warn!(path = %path.display(), "recording is damaged at byte {}: {}; using what precedes it", d.offset, d.reason);
    }
    messages.sort_by_key(|m| m.log_time_ns);
    let mut dropped = |m: &RecordedMessage, error: &dyn std::fmt::Display| {
        report.undecodable += 1;
        tracing::warn!(
            topic = m.topic,
            log_time_ns = m.log_time_ns,
            "message dropped: {error}"
        );
    };
    let mut states: Vec<RobotState> = Vec::new();
    let mut targets: Vec<Targets> = Vec::new();
    let mut frames: Vec<(Image, String)> = Vec::new();
    let mut instruction = config.instruction.clone();
    for m in &messages {
        let (array, params) = (m.array.as_ref(), &m.parameters);
        if m.topic == config.state_topic {
            match RobotState::decode(&m.topic, array, params) {
                Ok(s) => {
                    check_state_layout(&s, inputs)?;
                    states.push(s);
                }
                Err(e) => dropped(m, &e),
            }
        } else if m.topic == config.targets_topic {
            match Targets::decode(&m.topic, array, params) {
                Ok(t) => targets.push(t),
                Err(e) => dropped(m, &e),
            }
        } else if m.topic == config.image_topic {
            match Image::decode(&m.topic, array, params) {
                Ok(f) => frames.push((f, instruction.clone())),
                Err(e) => dropped(m, &e),
            }
        } else if m.topic == config.instruction_topic {
            match gaze2act_messages::instruction_text(array) {
                Some(text) => instruction = text.to_owned(),
                None => dropped(m, &"an instruction is one UTF-8 string"),
            }
        }
    }
    report.frames += frames.len();
    if frames.is_empty() || states.is_empty() {
        bail!(
            "{} `{}` frames and {} `{}` states: record both (and `{}`) to train from it",
            frames.len(),
            config.image_topic,
            states.len(),
            config.state_topic,
            config.targets_topic
        );
    }
    states.sort_by_key(|s| s.stamp_ns);
    targets.sort_by_key(|t| t.stamp_ns);
    let skew = (config.max_skew_ms * 1e6) as u64;
    let mut demos = Vec::new();
    let mut usable = 0usize;
    for (frame, text) in &frames {
        let at = states.partition_point(|s| s.stamp_ns < frame.stamp_ns);
        let nearest = [at.checked_sub(1), Some(at)]
            .into_iter()
            .flatten()
            .filter(|&i| i < states.len())
            .min_by_key(|&i| states[i].stamp_ns.abs_diff(frame.stamp_ns));
        let Some(k) = nearest.filter(|&i| states[i].stamp_ns.abs_diff(frame.stamp_ns) <= skew)
        else {
            report.no_state += 1;
            continue;
        };
        if k + horizon >= states.len() {
            report.no_future += 1;
            continue;
        }
        usable += 1;
        if !(usable - 1).is_multiple_of(config.stride.max(1)) {
            continue;
        }
        let latest = targets.partition_point(|t| t.stamp_ns <= frame.stamp_ns);
        let frame_targets = latest.checked_sub(1).map(|i| &targets[i]);
        let observation = observation(frame, &states[k], frame_targets, text, inputs)
            .with_context(|| format!("frame seq {}", frame.seq))?;
        let actions = states[k + 1..=k + horizon]
            .iter()
            .flat_map(|s| s.positions.iter().copied())
            .collect();
        demos.push(Demonstration {
            observation,
            actions,
        });
    }
    Ok(demos)
}
