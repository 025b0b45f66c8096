//! The voice trigger's configuration: a YAML file (env `CONFIG`, default
//! `configs/voice-trigger.yml`) with env overrides `SOURCE`, `SOURCE_PATH`, `DEVICE`,
//! `REALTIME`, `DEBOUNCE_S`.

use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use gaze2act_voice::{DEFAULT_DICT, DEFAULT_MODEL, DEFAULT_THRESHOLD, Keyword, SpotterConfig};
use serde::Deserialize;

/// The highest slot a Trigger may address (what `gaze2act_messages::Trigger` accepts; a test
/// keeps the two in step).
pub const MAX_SLOT: u8 = 15;

/// Where triggers come from.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase", deny_unknown_fields)]
pub enum Source {
    /// Live speech from a microphone (cpal/ALSA); `device` by id (`hw:1,0`) or name, else the
    /// system default.
    Microphone {
        #[serde(default)]
        device: Option<String>,
    },
    /// Speech from a WAV or headerless .raw file (16 kHz mono s16le), for replays and tests.
    File {
        path: PathBuf,
        /// Play at the speed of speech (default) or decode as fast as possible.
        #[serde(default = "yes")]
        realtime: bool,
        /// Exit once the file is done (so that `dora run` can end); default: stay up until
        /// dora stops the dataflow, as a live source would.
        #[serde(default)]
        exit_at_end: bool,
    },
    /// Typed lines: a keyword or a slot number each. `path`: `/dev/tty` (default), `-` for
    /// stdin, a FIFO (reopened whenever its writer closes) or a plain file (read once).
    Keyboard {
        #[serde(default = "tty")]
        path: PathBuf,
    },
}

fn yes() -> bool {
    true
}

fn tty() -> PathBuf {
    PathBuf::from("/dev/tty")
}

/// One phrase and the target slot it selects.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct KeywordEntry {
    pub phrase: String,
    pub slot: u8,
    /// PocketSphinx's detection threshold (default [`DEFAULT_THRESHOLD`]).
    #[serde(default)]
    pub threshold: Option<f64>,
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
struct FileConfig {
    keywords: Vec<KeywordEntry>,
    #[serde(default = "default_debounce")]
    debounce_s: f64,
    #[serde(default)]
    model: Option<PathBuf>,
    #[serde(default)]
    dict: Option<PathBuf>,
    source: Source,
}

fn default_debounce() -> f64 {
    1.0
}

/// The node's settings, checked.
#[derive(Debug, Clone, PartialEq)]
pub struct TriggerConfig {
    pub keywords: Vec<KeywordEntry>,
    pub debounce_s: f64,
    pub model: PathBuf,
    pub dict: PathBuf,
    pub source: Source,
}

/// The env settings that override the file (each optional).
#[derive(Debug, Default, Clone)]
pub struct Overrides {
    pub source: Option<String>,
    pub source_path: Option<String>,
    pub device: Option<String>,
    pub realtime: Option<String>,
    pub debounce_s: Option<String>,
}

impl Overrides {
    pub fn from_env() -> Self {
        let var = gaze2act_node_env::var;
        Self {
            source: var("SOURCE"),
            source_path: var("SOURCE_PATH"),
            device: var("DEVICE"),
            realtime: var("REALTIME"),
            debounce_s: var("DEBOUNCE_S"),
        }
    }
}

impl TriggerConfig {
    /// Env `CONFIG` (default `configs/voice-trigger.yml`) with the env overrides applied.
    pub fn from_env() -> anyhow::Result<Self> {
        let path =
            gaze2act_node_env::var("CONFIG").unwrap_or_else(|| "configs/voice-trigger.yml".into());
        Self::load(Path::new(&path), &Overrides::from_env())
    }

    pub fn load(path: &Path, overrides: &Overrides) -> anyhow::Result<Self> {
        let text = std::fs::read_to_string(path).with_context(|| {
            format!("cannot read the voice-trigger config `{}`", path.display())
        })?;
        Self::parse(&text, overrides)
            .with_context(|| format!("invalid voice-trigger config `{}`", path.display()))
    }

    pub fn parse(yaml: &str, overrides: &Overrides) -> anyhow::Result<Self> {
        let file: FileConfig = serde_yaml::from_str(yaml)?;
        let mut source = file.source;
        if let Some(kind) = &overrides.source {
            // A new kind starts from that kind's defaults; SOURCE_PATH/DEVICE fill it in below.
            source = match kind.trim() {
                "microphone" => Source::Microphone { device: None },
                "file" => Source::File {
                    path: PathBuf::new(),
                    realtime: true,
                    exit_at_end: false,
                },
                "keyboard" => Source::Keyboard { path: tty() },
                other => bail!("env SOURCE={other:?}: expected microphone, file or keyboard"),
            };
        }
        match &mut source {
            Source::Microphone { device } => {
                if let Some(d) = &overrides.device {
                    *device = Some(d.clone());
                }
                refuse(&overrides.source_path, "SOURCE_PATH", "microphone")?;
                refuse(&overrides.realtime, "REALTIME", "microphone")?;
            }
            Source::File { path, realtime, .. } => {
                if let Some(p) = &overrides.source_path {
                    *path = PathBuf::from(p);
                }
                if let Some(r) = &overrides.realtime {
                    *realtime = gaze2act_node_env::parse_bool("REALTIME", r)?;
                }
                refuse(&overrides.device, "DEVICE", "file")?;
                if path.as_os_str().is_empty() {
                    bail!("the file source needs a path: set `source.path` or env SOURCE_PATH");
                }
            }
            Source::Keyboard { path } => {
                if let Some(p) = &overrides.source_path {
                    *path = PathBuf::from(p);
                }
                refuse(&overrides.device, "DEVICE", "keyboard")?;
                refuse(&overrides.realtime, "REALTIME", "keyboard")?;
            }
        }
        let debounce_s = match &overrides.debounce_s {
            Some(v) => gaze2act_node_env::parse("DEBOUNCE_S", v)?,
            None => file.debounce_s,
        };
        if !(debounce_s.is_finite() && debounce_s >= 0.0) {
            bail!("debounce_s {debounce_s} must be a number of seconds ≥ 0");
        }
        let config = Self {
            keywords: file.keywords,
            debounce_s,
            model: file.model.unwrap_or_else(|| DEFAULT_MODEL.into()),
            dict: file.dict.unwrap_or_else(|| DEFAULT_DICT.into()),
            source,
        };
        config.check_keywords()?;
        Ok(config)
    }

    fn check_keywords(&self) -> anyhow::Result<()> {
        let listens = !matches!(self.source, Source::Keyboard { .. });
        if listens && self.keywords.is_empty() {
            bail!("`keywords` is empty: list at least one phrase with its slot");
        }
        let mut seen = Vec::new();
        for k in &self.keywords {
            let phrase = gaze2act_voice::normalize_phrase(&k.phrase);
            if phrase.is_empty() {
                bail!("a keyword has an empty phrase");
            }
            if k.slot > MAX_SLOT {
                bail!(
                    "keyword {:?}: slot {} is above {MAX_SLOT}",
                    k.phrase,
                    k.slot
                );
            }
            if seen.contains(&phrase) {
                bail!("keyword {:?} is listed twice", k.phrase);
            }
            seen.push(phrase);
        }
        Ok(())
    }

    /// The spotter's settings for the listening sources.
    pub fn spotter(&self) -> SpotterConfig {
        SpotterConfig {
            keywords: self
                .keywords
                .iter()
                .map(|k| Keyword::new(&k.phrase, k.threshold.unwrap_or(DEFAULT_THRESHOLD)))
                .collect(),
            model: self.model.clone(),
            dict: self.dict.clone(),
            debounce_s: self.debounce_s,
        }
    }
}

fn refuse(value: &Option<String>, name: &str, kind: &str) -> anyhow::Result<()> {
    if value.is_some() {
        bail!("env {name} does not apply to the {kind} source");
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    const YAML: &str = "
keywords:
  - { phrase: handover, slot: 0, threshold: 1e-10 }
  - { phrase: Place  There, slot: 1 }
debounce_s: 0.5
source: { kind: microphone }
";

    #[test]
    fn max_slot_is_what_the_trigger_contract_accepts() {
        use gaze2act_messages::{Message as _, Trigger};
        let trigger = |slot| Trigger {
            keyword: "k".into(),
            slot,
            stamp_ns: 0,
        };
        assert!(trigger(MAX_SLOT).encode().is_ok());
        assert!(trigger(MAX_SLOT + 1).encode().is_err());
    }

    #[test]
    fn file_and_defaults() -> anyhow::Result<()> {
        let c = TriggerConfig::parse(YAML, &Overrides::default())?;
        assert_eq!(c.source, Source::Microphone { device: None });
        assert_eq!(c.debounce_s, 0.5);
        assert_eq!(c.model, PathBuf::from(DEFAULT_MODEL));
        let spotter = c.spotter();
        assert_eq!(spotter.keywords[0], Keyword::new("handover", 1e-10));
        assert_eq!(spotter.keywords[1].threshold, DEFAULT_THRESHOLD);
        Ok(())
    }

    #[test]
    fn env_overrides_switch_and_fill_the_source() -> anyhow::Result<()> {
        let o = Overrides {
            source: Some("file".into()),
            source_path: Some("a.raw".into()),
            realtime: Some("false".into()),
            debounce_s: Some("2".into()),
            ..Overrides::default()
        };
        let c = TriggerConfig::parse(YAML, &o)?;
        assert_eq!(
            c.source,
            Source::File {
                path: "a.raw".into(),
                realtime: false,
                exit_at_end: false
            }
        );
        assert_eq!(c.debounce_s, 2.0);
        let o = Overrides {
            device: Some("hw:1,0".into()),
            ..Overrides::default()
        };
        let c = TriggerConfig::parse(YAML, &o)?;
        assert_eq!(
            c.source,
            Source::Microphone {
                device: Some("hw:1,0".into())
            }
        );
        let keyboard = TriggerConfig::parse(
            "keywords: []\nsource: { kind: keyboard }\n",
            &Overrides::default(),
        )?;
        assert_eq!(keyboard.source, Source::Keyboard { path: tty() });
        Ok(())
    }

    #[test]
    fn mistakes_are_named() {
        let err = |yaml: &str, o: Overrides| {
            format!(
                "{:#}",
                TriggerConfig::parse(yaml, &o).expect_err("must be refused")
            )
        };
        let e = err(
            YAML,
            Overrides {
                source: Some("usb".into()),
                ..Overrides::default()
            },
        );
        assert!(e.contains("SOURCE") && e.contains("usb"), "{e}");
        let e = err(
            YAML,
            Overrides {
                source_path: Some("x".into()),
                ..Overrides::default()
            },
        );
        assert!(e.contains("SOURCE_PATH") && e.contains("microphone"), "{e}");
        let e = err(
            "keywords: [{ phrase: a, slot: 16 }]\nsource: { kind: microphone }\n",
            Overrides::default(),
        );
        assert!(e.contains("slot 16"), "{e}");
        let e = err(
            "keywords: []\nsource: { kind: microphone }\n",
            Overrides::default(),
        );
        assert!(e.contains("empty"), "{e}");
        let e = err(
            "keywords: [{ phrase: a, slot: 0 }]\nsource: { kind: file }\n",
            Overrides::default(),
        );
        assert!(e.contains("path"), "{e}");
        let e = err(
            "keywords: [{ phrase: a, slot: 0, treshold: 1 }]\nsource: { kind: microphone }\n",
            Overrides::default(),
        );
        assert!(e.contains("treshold"), "{e}");
        let e = err(
            "keywords: [{ phrase: a, slot: 0 }, { phrase: A, slot: 1 }]\nsource: { kind: keyboard }\n",
            Overrides::default(),
        );
        assert!(e.contains("twice"), "{e}");
    }
}
