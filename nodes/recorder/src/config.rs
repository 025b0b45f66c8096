//! Recorder configuration: output path and writer options from node args and env.

use std::path::PathBuf;
use std::time::Duration;

use anyhow::Context;
use gaze2act_recording::{Compression, WriterOptions};

/// Placeholder replaced by the start time (`YYYYmmdd-HHMMSS`, UTC) in the output path.
pub const TIMESTAMP_PLACEHOLDER: &str = "{timestamp}";

/// Where and how to record.
#[derive(Debug, Clone)]
pub struct RecorderConfig {
    /// The MCAP file to write (parent folders are created).
    pub output: PathBuf,
    /// Writer options (compression, chunk size, flush interval).
    pub writer: WriterOptions,
    /// How often the event loop wakes up to flush when no input arrives.
    pub flush_interval: Duration,
}

impl RecorderConfig {
    /// Output path: the first node argument, else env `OUTPUT`, else
    /// `out/recording-{timestamp}.mcap`; `{timestamp}` is replaced in any of them.
    /// Env `COMPRESSION` (zstd | lz4 | none), `CHUNK_SIZE` (bytes), `FLUSH_INTERVAL_MS`,
    /// `FOXGLOVE_IMAGES` (true | false).
    pub fn from_env(mut args: impl Iterator<Item = String>) -> anyhow::Result<Self> {
        let raw = args
            .next()
            .filter(|a| !a.is_empty())
            .or_else(|| std::env::var("OUTPUT").ok().filter(|s| !s.is_empty()))
            .unwrap_or_else(|| format!("out/recording-{TIMESTAMP_PLACEHOLDER}.mcap"));
        let output = PathBuf::from(raw.replace(TIMESTAMP_PLACEHOLDER, &utc_stamp()));
        let mut writer = WriterOptions::new();
        if let Ok(c) = std::env::var("COMPRESSION") {
            writer = writer.compression(c.parse::<Compression>().context("env COMPRESSION")?);
        }
        if let Ok(s) = std::env::var("CHUNK_SIZE") {
            let bytes: u64 = gaze2act_node_env::parse("CHUNK_SIZE", &s)?;
            writer = writer.chunk_size(bytes);
        }
        let mut flush_interval = WriterOptions::DEFAULT_FLUSH_INTERVAL;
        if let Ok(s) = std::env::var("FLUSH_INTERVAL_MS") {
            let ms: u64 = gaze2act_node_env::parse("FLUSH_INTERVAL_MS", &s)?;
            flush_interval = Duration::from_millis(ms.max(1));
        }
        writer = writer.flush_interval(flush_interval);
        if let Ok(s) = std::env::var("FOXGLOVE_IMAGES") {
            writer = writer.foxglove_images(gaze2act_node_env::parse_bool("FOXGLOVE_IMAGES", &s)?);
        }
        Ok(Self {
            output,
            writer,
            flush_interval,
        })
    }
}

/// `YYYYmmdd-HHMMSS` in UTC.
fn utc_stamp() -> String {
    chrono::Utc::now().format("%Y%m%d-%H%M%S").to_string()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn explicit_argument_wins_and_timestamp_is_filled() -> anyhow::Result<()> {
        let c = RecorderConfig::from_env(["out/run-{timestamp}.mcap".to_owned()].into_iter())?;
        let name = c.output.to_string_lossy().into_owned();
        assert!(
            name.starts_with("out/run-2") && name.ends_with(".mcap"),
            "{name}"
        );
        assert_eq!(name.len(), "out/run-20240101-000000.mcap".len());
        Ok(())
    }
}
