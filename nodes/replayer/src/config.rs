//! Replayer configuration: a YAML file (env `CONFIG`) and/or env `FILE`, `SPEED`, `LOOP`,
//! `TOPICS`, `RESTAMP`, which override the file's keys.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::{Context, bail};
use serde::Deserialize;

/// What to replay and how.
#[derive(Debug, Clone, PartialEq)]
pub struct ReplayerConfig {
    /// The MCAP recording (relative paths: from the node's working directory, which `dora run`
    /// sets to the dataflow file's folder).
    pub file: PathBuf,
    /// 1.0 = real time relative to the first message's log time, 2.0 = twice as fast,
    /// 0 = as fast as possible (never skipping a message).
    pub speed: f64,
    /// Start over at the end instead of exiting (YAML key `loop`).
    pub looping: bool,
    /// How long to stay up after the last message so dora can deliver what is in flight
    /// (YAML key `linger_s`, env `LINGER_S`; default 0.5 s).
    pub linger: Duration,
    /// How long to wait before the first message, so that dora's startup handshake with the
    /// receivers is done and the first messages are not delayed (YAML key `start_delay_s`,
    /// env `START_DELAY_S`; default 1 s).
    pub start_delay: Duration,
    /// Recorded topics to replay; default all dora topics (not the `<topic>/foxglove` mirrors).
    pub topics: Option<Vec<String>>,
    /// Recorded topic -> output id (default: the topic name itself).
    pub rename: BTreeMap<String, String>,
    /// Which clock the replayed `stamp_ns` are on (YAML key `restamp`, env `RESTAMP`).
    pub restamp: Restamp,
}

/// Which clock replayed messages are stamped on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Restamp {
    /// The live clock (the default): each stamp becomes the host's UNIX time at which the
    /// message goes out, so that replayed frames pair with live stages' messages (one clock
    /// per session, docs/ARCHITECTURE.md). The recorded stamp is kept as `recorded_stamp_ns`.
    #[default]
    Live,
    /// The stamps as recorded (to reproduce a session's own timing offline, no live stage).
    Recorded,
}

impl std::str::FromStr for Restamp {
    type Err = anyhow::Error;
    fn from_str(s: &str) -> anyhow::Result<Self> {
        match s.trim().to_ascii_lowercase().as_str() {
            "live" => Ok(Self::Live),
            "recorded" => Ok(Self::Recorded),
            other => bail!("env RESTAMP={other:?}: expected `live` or `recorded`"),
        }
    }
}

/// The part of the config that may come from a YAML file, every key optional.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct PartialConfig {
    file: Option<PathBuf>,
    speed: Option<f64>,
    #[serde(rename = "loop")]
    looping: Option<bool>,
    linger_s: Option<f64>,
    start_delay_s: Option<f64>,
    topics: Option<Vec<String>>,
    #[serde(default)]
    rename: BTreeMap<String, String>,
    restamp: Option<Restamp>,
}

impl ReplayerConfig {
    /// Reads env `CONFIG` (a YAML file) first, then lets env `FILE`, `SPEED`, `LOOP`
    /// (`true`/`false`/`1`/`0`), `TOPICS` (comma-separated) and `RESTAMP` (`live`/`recorded`)
    /// override single keys.
    pub fn from_env() -> anyhow::Result<Self> {
        let var = gaze2act_node_env::var;
        let mut config = Self::from_sources(
            var("CONFIG").as_deref().map(Path::new),
            var("FILE"),
            var("SPEED"),
            var("LOOP"),
            var("TOPICS"),
            var("LINGER_S"),
            var("START_DELAY_S"),
        )?;
        if let Some(v) = var("RESTAMP") {
            config.restamp = v.parse()?;
        }
        Ok(config)
    }

    fn from_sources(
        config: Option<&Path>,
        file: Option<String>,
        speed: Option<String>,
        looping: Option<String>,
        topics: Option<String>,
        linger: Option<String>,
        start_delay: Option<String>,
    ) -> anyhow::Result<Self> {
        let mut partial = match config {
            Some(path) => {
                let text = std::fs::read_to_string(path)
                    .with_context(|| format!("cannot read replayer config `{}`", path.display()))?;
                serde_yaml::from_str::<PartialConfig>(&text)
                    .with_context(|| format!("invalid replayer config `{}`", path.display()))?
            }
            None => PartialConfig::default(),
        };
        if let Some(file) = file {
            partial.file = Some(file.into());
        }
        if let Some(s) = speed {
            partial.speed = Some(gaze2act_node_env::parse("SPEED", &s)?);
        }
        if let Some(s) = looping {
            partial.looping = Some(gaze2act_node_env::parse_bool("LOOP", &s)?);
        }
        if let Some(s) = linger {
            partial.linger_s = Some(gaze2act_node_env::parse("LINGER_S", &s)?);
        }
        if let Some(s) = start_delay {
            partial.start_delay_s = Some(gaze2act_node_env::parse("START_DELAY_S", &s)?);
        }
        if let Some(s) = topics {
            partial.topics = Some(s.split(',').map(|t| t.trim().to_owned()).collect());
        }
        let Some(file) = partial.file else {
            bail!("no recording given: set `file` in the CONFIG YAML or env FILE");
        };
        let speed = partial.speed.unwrap_or(1.0);
        if !speed.is_finite() || speed < 0.0 {
            bail!("speed {speed} must be a finite number ≥ 0 (0 = as fast as possible)");
        }
        let seconds = |key: &str, value: f64| {
            Duration::try_from_secs_f64(value)
                .map_err(|_| anyhow::anyhow!("{key} {value} must be a number of seconds ≥ 0"))
        };
        let linger = seconds("linger_s", partial.linger_s.unwrap_or(0.5))?;
        let start_delay = seconds("start_delay_s", partial.start_delay_s.unwrap_or(1.0))?;
        Ok(Self {
            file,
            speed,
            looping: partial.looping.unwrap_or(false),
            linger,
            start_delay,
            topics: partial.topics,
            rename: partial.rename,
            restamp: partial.restamp.unwrap_or_default(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn env_overrides_the_yaml_file() -> anyhow::Result<()> {
        let dir = tempfile::tempdir()?;
        let path = dir.path().join("replay.yml");
        std::fs::write(
            &path,
            "file: a.mcap\nspeed: 2.0\nloop: true\ntopics: [image]\nrename: { image: robot_image }\n",
        )?;
        let c = ReplayerConfig::from_sources(Some(&path), None, None, None, None, None, None)?;
        assert_eq!(c.file, PathBuf::from("a.mcap"));
        assert_eq!((c.speed, c.looping), (2.0, true));
        assert_eq!(
            c.rename.get("image").map(String::as_str),
            Some("robot_image")
        );
        let c = ReplayerConfig::from_sources(
            Some(&path),
            Some("b.mcap".into()),
            Some("0".into()),
            Some("false".into()),
            Some("gaze, image".into()),
            Some("0".into()),
            Some("0.25".into()),
        )?;
        assert_eq!(c.file, PathBuf::from("b.mcap"));
        assert_eq!((c.speed, c.looping), (0.0, false));
        assert_eq!(c.topics, Some(vec!["gaze".to_owned(), "image".to_owned()]));
        assert_eq!(c.restamp, Restamp::Live);
        Ok(())
    }

    #[test]
    fn restamp_is_live_unless_told_recorded() -> anyhow::Result<()> {
        let dir = tempfile::tempdir()?;
        let path = dir.path().join("replay.yml");
        std::fs::write(&path, "file: a.mcap\nrestamp: recorded\n")?;
        let c = ReplayerConfig::from_sources(Some(&path), None, None, None, None, None, None)?;
        assert_eq!(c.restamp, Restamp::Recorded);
        assert_eq!(" Live ".parse::<Restamp>()?, Restamp::Live);
        let err = "sim".parse::<Restamp>().err().map(|e| e.to_string());
        assert!(err.is_some_and(|e| e.contains("RESTAMP") && e.contains("recorded")));
        std::fs::write(&path, "file: a.mcap\nrestamp: wall\n")?;
        assert!(
            ReplayerConfig::from_sources(Some(&path), None, None, None, None, None, None).is_err()
        );
        Ok(())
    }

    #[test]
    fn rejects_missing_file_bad_speed_and_unknown_keys() -> anyhow::Result<()> {
        assert!(ReplayerConfig::from_sources(None, None, None, None, None, None, None).is_err());
        assert!(
            ReplayerConfig::from_sources(
                None,
                Some("a".into()),
                Some("-1".into()),
                None,
                None,
                None,
                None
            )
            .is_err()
        );
        let dir = tempfile::tempdir()?;
        let path = dir.path().join("replay.yml");
        std::fs::write(&path, "file: a.mcap\nsped: 2\n")?;
        assert!(
            ReplayerConfig::from_sources(Some(&path), None, None, None, None, None, None).is_err()
        );
        Ok(())
    }
}
