//! The mask tracker's settings: the `tracker:` section of the perception YAML (env `CONFIG`) plus
//! node-level env keys.

use std::path::PathBuf;
use std::time::Duration;

use anyhow::{Context, bail};
use gaze2act_node_env::{parse, var};
use gaze2act_perception::{PerceptionConfig, TrackerConfig};

#[derive(Debug, Clone)]
pub struct NodeConfig {
    pub config_path: Option<PathBuf>,
    pub tracker: TrackerConfig,
    pub tracking: TrackingConfig,
}

/// Node-level settings of [`crate::tracking::Tracking`].
#[derive(Debug, Clone, PartialEq)]
pub struct TrackingConfig {
    /// Decoded robot frames kept so that a target is set on the frame it was grounded on
    /// (env `FRAME_BUFFER`, default 8).
    pub frame_buffer: usize,
    /// With the `trigger` input connected: how long the frames after a trigger wait for that
    /// trigger's grounding before tracking goes on without it (env `SYNC_TIMEOUT_S`, default 10).
    pub sync_timeout: Duration,
    /// At most this many frames wait for a grounding; beyond it the oldest is tracked anyway
    /// (env `MAX_HELD_FRAMES`, default 300).
    pub max_held_frames: usize,
}

impl Default for TrackingConfig {
    fn default() -> Self {
        Self {
            frame_buffer: 8,
            sync_timeout: Duration::from_secs(10),
            max_held_frames: 300,
        }
    }
}

impl NodeConfig {
    pub fn from_env() -> anyhow::Result<Self> {
        Self::from_sources(
            var("CONFIG").map(PathBuf::from),
            var("FRAME_BUFFER"),
            var("SYNC_TIMEOUT_S"),
            var("MAX_HELD_FRAMES"),
        )
    }

    fn from_sources(
        config_path: Option<PathBuf>,
        frame_buffer: Option<String>,
        sync_timeout: Option<String>,
        max_held: Option<String>,
    ) -> anyhow::Result<Self> {
        let tracker = match &config_path {
            Some(path) => {
                PerceptionConfig::from_yaml_file(path)
                    .with_context(|| format!("perception config (env CONFIG={})", path.display()))?
                    .tracker
            }
            None => TrackerConfig::default(),
        };
        tracker.validate()?;
        let mut tracking = TrackingConfig::default();
        if let Some(s) = frame_buffer {
            tracking.frame_buffer = parse("FRAME_BUFFER", &s)?;
        }
        if let Some(s) = sync_timeout {
            let secs: f64 = parse("SYNC_TIMEOUT_S", &s)?;
            tracking.sync_timeout = Duration::try_from_secs_f64(secs).map_err(|_| {
                anyhow::anyhow!("env SYNC_TIMEOUT_S={s:?} must be a number of seconds ≥ 0")
            })?;
        }
        if let Some(s) = max_held {
            tracking.max_held_frames = parse("MAX_HELD_FRAMES", &s)?;
        }
        if tracking.frame_buffer == 0 || tracking.max_held_frames == 0 {
            bail!("env FRAME_BUFFER and MAX_HELD_FRAMES must be ≥ 1");
        }
        Ok(Self {
            config_path,
            tracker,
            tracking,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn env_keys_and_their_errors() {
        let c = NodeConfig::from_sources(None, Some("3".into()), Some("0.5".into()), None)
            .expect("config");
        assert_eq!(c.tracking.frame_buffer, 3);
        assert_eq!(c.tracking.sync_timeout, Duration::from_millis(500));
        assert_eq!(c.tracker, TrackerConfig::default());
        assert!(NodeConfig::from_sources(None, Some("0".into()), None, None).is_err());
        let err = NodeConfig::from_sources(None, None, Some("soon".into()), None)
            .expect_err("bad timeout");
        assert!(format!("{err:#}").contains("SYNC_TIMEOUT_S"), "{err:#}");
    }
}
