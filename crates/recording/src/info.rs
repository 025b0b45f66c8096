//! [`summarize`]: per-topic counts, times and rates of a recording.

use std::collections::BTreeMap;
use std::fmt;
use std::path::{Path, PathBuf};

use crate::error::{Damage, RecordingError};
use crate::format::{DATA_TYPE_KEY, SOURCE_KEY};
use crate::reader::RecordingReader;

/// Statistics of one topic (all channels with that topic name).
#[derive(Debug, Clone, PartialEq)]
pub struct TopicInfo {
    /// Topic name.
    pub topic: String,
    /// Message encoding (`dora-arrow-ipc` for dora topics, `protobuf` for Foxglove mirrors).
    pub message_encoding: String,
    /// The dora sources (`node/output`) it was recorded from.
    pub sources: Vec<String>,
    /// The Arrow data types of its payloads (dora topics) or its schema name (others).
    pub data_types: Vec<String>,
    /// Number of messages.
    pub count: u64,
    /// Log time of the first message, ns since the UNIX epoch.
    pub first_log_time_ns: u64,
    /// Log time of the last message, ns since the UNIX epoch.
    pub last_log_time_ns: u64,
}

impl TopicInfo {
    /// Time from the first to the last message, in seconds.
    pub fn duration_s(&self) -> f64 {
        self.last_log_time_ns.saturating_sub(self.first_log_time_ns) as f64 * 1e-9
    }

    /// Mean message rate in Hz (`(count - 1) / duration`); `None` with fewer than two messages.
    pub fn rate_hz(&self) -> Option<f64> {
        let d = self.duration_s();
        (self.count >= 2 && d > 0.0).then(|| (self.count - 1) as f64 / d)
    }
}

/// What [`summarize`] found.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordingInfo {
    /// The file.
    pub path: PathBuf,
    /// File size in bytes.
    pub file_bytes: u64,
    /// Whether the file was complete (finished by its writer: summary, footer, end magic).
    pub complete: bool,
    /// Where reading stopped, for a recovered file.
    pub damage: Option<Damage>,
    /// Per-topic statistics, sorted by topic.
    pub topics: Vec<TopicInfo>,
}

impl RecordingInfo {
    /// Total number of messages (all channels).
    pub fn message_count(&self) -> u64 {
        self.topics.iter().map(|t| t.count).sum()
    }

    /// Log time of the first and last message of the file.
    pub fn time_range_ns(&self) -> Option<(u64, u64)> {
        let first = self.topics.iter().map(|t| t.first_log_time_ns).min()?;
        let last = self.topics.iter().map(|t| t.last_log_time_ns).max()?;
        Some((first, last))
    }

    /// Whole-file duration in seconds.
    pub fn duration_s(&self) -> f64 {
        self.time_range_ns()
            .map_or(0.0, |(a, b)| b.saturating_sub(a) as f64 * 1e-9)
    }

    /// The topic of that name.
    pub fn topic(&self, name: &str) -> Option<&TopicInfo> {
        self.topics.iter().find(|t| t.topic == name)
    }
}

/// Reads the whole file linearly (chunks are decompressed, payloads are not decoded) and
/// gathers per-topic statistics. Works on unfinished and damaged files, reporting the damage.
pub fn summarize(path: impl AsRef<Path>) -> Result<RecordingInfo, RecordingError> {
    let path = path.as_ref();
    let file_bytes = std::fs::metadata(path)
        .map_err(|e| RecordingError::io("stat", path, e))?
        .len();
    let mut reader = RecordingReader::open(path)?;
    let mut topics: BTreeMap<String, TopicInfo> = BTreeMap::new();
    while let Some(item) = reader.next_raw() {
        let raw = match item {
            Ok(raw) => raw,
            Err(e) => {
                tracing::warn!(error = %e, "skipping a message");
                continue;
            }
        };
        let channel = &raw.channel;
        let info = topics
            .entry(channel.topic.clone())
            .or_insert_with(|| TopicInfo {
                topic: channel.topic.clone(),
                message_encoding: channel.message_encoding.clone(),
                sources: Vec::new(),
                data_types: Vec::new(),
                count: 0,
                first_log_time_ns: raw.log_time_ns,
                last_log_time_ns: raw.log_time_ns,
            });
        if let Some(source) = channel.metadata.get(SOURCE_KEY)
            && !info.sources.contains(source)
        {
            info.sources.push(source.clone());
        }
        let data_type = channel
            .metadata
            .get(DATA_TYPE_KEY)
            .or(channel.schema_name.as_ref());
        if let Some(data_type) = data_type
            && !info.data_types.contains(data_type)
        {
            info.data_types.push(data_type.clone());
        }
        info.count += 1;
        info.first_log_time_ns = info.first_log_time_ns.min(raw.log_time_ns);
        info.last_log_time_ns = info.last_log_time_ns.max(raw.log_time_ns);
    }
    Ok(RecordingInfo {
        path: path.to_owned(),
        file_bytes,
        complete: reader.is_complete(),
        damage: reader.damage().cloned(),
        topics: topics.into_values().collect(),
    })
}

impl fmt::Display for RecordingInfo {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "file:     {} ({} bytes)",
            self.path.display(),
            self.file_bytes
        )?;
        match &self.damage {
            None if self.complete => writeln!(f, "status:   complete")?,
            None => writeln!(f, "status:   incomplete")?,
            Some(d) => writeln!(f, "status:   recovered (reading stopped {d})")?,
        }
        writeln!(
            f,
            "messages: {} on {} topics over {:.3} s",
            self.message_count(),
            self.topics.len(),
            self.duration_s()
        )?;
        let width = self
            .topics
            .iter()
            .map(|t| t.topic.len())
            .max()
            .unwrap_or(5)
            .max(5);
        writeln!(
            f,
            "{:<width$}  {:>8}  {:>9}  {:>10}  type / source",
            "topic", "messages", "rate Hz", "duration s"
        )?;
        for t in &self.topics {
            let rate = t.rate_hz().map_or("-".to_owned(), |r| format!("{r:.2}"));
            let mut kind = t.data_types.join(", ");
            if !t.sources.is_empty() {
                kind.push_str(&format!("  from {}", t.sources.join(", ")));
            }
            writeln!(
                f,
                "{:<width$}  {:>8}  {:>9}  {:>10.3}  {kind}",
                t.topic,
                t.count,
                rate,
                t.duration_s()
            )?;
        }
        Ok(())
    }
}
