//! [`RecordingWriter`]: appends dora messages to a chunked, crash-safe MCAP file.

use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use arrow::array::Array;
use dora_message::metadata::MetadataParameters;
use gaze2act_messages::DecodeError;

use crate::error::RecordingError;
use crate::format::{
    DATA_TYPE_KEY, FOXGLOVE_SUFFIX, MESSAGE_ENCODING, MIRRORS_KEY, PROFILE, SOURCE_KEY,
    encode_payload,
};
use crate::foxglove::{FoxgloveKind, is_image, to_foxglove};

/// Chunk compression.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Compression {
    /// Zstandard (the default): good ratio, fast enough for raw 640×480 frames at 30 Hz.
    #[default]
    Zstd,
    /// LZ4: faster, larger files.
    Lz4,
    /// Uncompressed chunks.
    None,
}

impl std::str::FromStr for Compression {
    type Err = RecordingError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.to_ascii_lowercase().as_str() {
            "zstd" => Ok(Self::Zstd),
            "lz4" => Ok(Self::Lz4),
            "none" | "" => Ok(Self::None),
            other => Err(RecordingError::InvalidOption {
                option: "compression",
                reason: format!("`{other}` is not one of zstd, lz4, none"),
            }),
        }
    }
}

/// Options of a [`RecordingWriter`], builder style.
///
/// ```no_run
/// use std::time::Duration;
/// use gaze2act_recording::{Compression, WriterOptions};
///
/// let writer = WriterOptions::new()
///     .compression(Compression::Lz4)
///     .chunk_size(4 << 20)
///     .flush_interval(Duration::from_millis(250))
///     .create("out/run.mcap")?;
/// # Ok::<(), gaze2act_recording::RecordingError>(())
/// ```
#[derive(Debug, Clone)]
pub struct WriterOptions {
    compression: Compression,
    chunk_size: u64,
    flush_interval: Duration,
    foxglove_images: bool,
}

impl Default for WriterOptions {
    fn default() -> Self {
        Self {
            compression: Compression::default(),
            chunk_size: Self::DEFAULT_CHUNK_SIZE,
            flush_interval: Self::DEFAULT_FLUSH_INTERVAL,
            foxglove_images: true,
        }
    }
}

impl WriterOptions {
    /// A chunk is closed once it holds more than this many bytes (8 MiB).
    pub const DEFAULT_CHUNK_SIZE: u64 = 8 << 20;
    /// A chunk is closed and the file flushed at least this often while messages arrive (0.5 s).
    pub const DEFAULT_FLUSH_INTERVAL: Duration = Duration::from_millis(500);

    /// The defaults: zstd, 8 MiB chunks, flushed every 0.5 s, Foxglove image mirrors on.
    pub fn new() -> Self {
        Self::default()
    }

    /// Chunk compression.
    pub fn compression(mut self, compression: Compression) -> Self {
        self.compression = compression;
        self
    }

    /// Close a chunk once it passes `bytes` (at least 1).
    pub fn chunk_size(mut self, bytes: u64) -> Self {
        self.chunk_size = bytes.max(1);
        self
    }

    /// Close the open chunk and flush the file at least this often. A crash (even SIGKILL)
    /// loses at most the messages of the last interval.
    pub fn flush_interval(mut self, interval: Duration) -> Self {
        self.flush_interval = interval;
        self
    }

    /// Also write each image topic as Foxglove `RawImage`/`CompressedImage` on
    /// `<topic>/foxglove` (default on).
    pub fn foxglove_images(mut self, enabled: bool) -> Self {
        self.foxglove_images = enabled;
        self
    }

    /// Creates (or truncates) the file, creating missing parent folders.
    pub fn create(self, path: impl AsRef<Path>) -> Result<RecordingWriter, RecordingError> {
        RecordingWriter::create_with(path.as_ref(), self)
    }
}

/// One dora message to record.
#[derive(Debug, Clone, Copy)]
pub struct MessageRecord<'a> {
    /// Topic name: the recorder's input id.
    pub topic: &'a str,
    /// The dora output it came from, `node/output` (stored in the channel metadata).
    pub source: &'a str,
    /// Receive time, ns since the UNIX epoch.
    pub log_time_ns: u64,
    /// The dora metadata timestamp (uhlc), ns since the UNIX epoch.
    pub publish_time_ns: u64,
    /// The dora metadata parameters.
    pub parameters: &'a MetadataParameters,
    /// The Arrow payload.
    pub array: &'a dyn Array,
}

/// What happened to the Foxglove mirror of a written message.
#[derive(Debug)]
#[non_exhaustive]
pub enum FoxgloveOutcome {
    /// The message is not an image (or mirrors are disabled).
    NotAnImage,
    /// The mirror was written on `<topic>/foxglove`.
    Written,
    /// The message looks like an image but does not decode as one; the dora message itself
    /// was recorded, only its Foxglove copy was skipped.
    Skipped(DecodeError),
}

/// Totals of a finished recording.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct WriteStats {
    /// Dora messages written (Foxglove mirrors not counted).
    pub messages: u64,
    /// Foxglove image mirrors written.
    pub foxglove_messages: u64,
    /// Size of the finished file in bytes.
    pub bytes: u64,
}

struct ChannelState {
    id: u16,
    next_sequence: u32,
}

impl ChannelState {
    fn next(&mut self) -> u32 {
        let s = self.next_sequence;
        self.next_sequence = self.next_sequence.wrapping_add(1);
        s
    }
}

type McapWriter = mcap::Writer<BufWriter<File>>;

/// Writes dora messages to an MCAP file (format: see the crate docs).
///
/// Chunks are buffered in memory and written whole, so the file on disk only ever ends in a
/// complete chunk or a partly written one that [`crate::RecordingReader`] detects and skips.
/// Call [`RecordingWriter::finish`] to write the summary; dropping an unfinished writer
/// finishes it too but can only log a failure.
pub struct RecordingWriter {
    path: PathBuf,
    writer: Option<McapWriter>,
    options: WriterOptions,
    /// Keyed by (topic, source, data type): a topic whose data type changes gets a new channel.
    channels: HashMap<(String, String, String), ChannelState>,
    foxglove_channels: HashMap<(String, FoxgloveKind), ChannelState>,
    schemas: HashMap<FoxgloveKind, u16>,
    last_flush: Instant,
    dirty: bool,
    messages: u64,
    foxglove_messages: u64,
}

impl RecordingWriter {
    /// Creates a writer with the default [`WriterOptions`].
    pub fn create(path: impl AsRef<Path>) -> Result<Self, RecordingError> {
        WriterOptions::default().create(path)
    }

    fn create_with(path: &Path, options: WriterOptions) -> Result<Self, RecordingError> {
        if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
            std::fs::create_dir_all(parent)
                .map_err(|e| RecordingError::io("create the folder of", path, e))?;
        }
        let file = File::create(path).map_err(|e| RecordingError::io("create", path, e))?;
        let compression = match options.compression {
            Compression::Zstd => Some(mcap::Compression::Zstd),
            Compression::Lz4 => Some(mcap::Compression::Lz4),
            Compression::None => None,
        };
        let mcap_options = mcap::WriteOptions::new()
            .profile(PROFILE)
            .compression(compression)
            .chunk_size(Some(options.chunk_size))
            // Buffered chunks: a chunk reaches the file only once it is complete.
            .disable_seeking(true)
            .compression_threads(0);
        let mut writer = mcap_options
            .create(BufWriter::with_capacity(1 << 20, file))
            .map_err(|source| mcap_err(path, "writing the header", source))?;
        writer
            .flush()
            .map_err(|source| mcap_err(path, "writing the header", source))?;
        Ok(Self {
            path: path.to_owned(),
            writer: Some(writer),
            options,
            channels: HashMap::new(),
            foxglove_channels: HashMap::new(),
            schemas: HashMap::new(),
            last_flush: Instant::now(),
            dirty: false,
            messages: 0,
            foxglove_messages: 0,
        })
    }

    /// The file being written.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Dora messages written so far.
    pub fn message_count(&self) -> u64 {
        self.messages
    }

    /// Records one message (and its Foxglove mirror if it is an image), then flushes if the
    /// flush interval has passed.
    pub fn write(
        &mut self,
        message: &MessageRecord<'_>,
    ) -> Result<FoxgloveOutcome, RecordingError> {
        let payload = encode_payload(message.array, message.parameters).map_err(|e| match e {
            crate::format::PayloadError::Parameters(source) => RecordingError::EncodeParameters {
                topic: message.topic.to_owned(),
                source,
            },
            crate::format::PayloadError::Arrow(source) => RecordingError::EncodePayload {
                topic: message.topic.to_owned(),
                source,
            },
            crate::format::PayloadError::Shape(reason) => RecordingError::EncodePayload {
                topic: message.topic.to_owned(),
                source: arrow::error::ArrowError::InvalidArgumentError(reason.to_owned()),
            },
        })?;
        let data_type = message.array.data_type().to_string();
        let (channel_id, sequence) = self.dora_channel(message.topic, message.source, data_type)?;
        self.write_raw(channel_id, sequence, message, &payload)?;
        self.messages += 1;

        let outcome = if self.options.foxglove_images && is_image(message.parameters) {
            match to_foxglove(
                message.topic,
                message.array,
                message.parameters,
                message.publish_time_ns,
            ) {
                Ok(image) => {
                    let (id, seq) = self.foxglove_channel(message.topic, image.kind)?;
                    self.write_raw(id, seq, message, &image.bytes)?;
                    self.foxglove_messages += 1;
                    FoxgloveOutcome::Written
                }
                Err(e) => FoxgloveOutcome::Skipped(e),
            }
        } else {
            FoxgloveOutcome::NotAnImage
        };
        self.flush_if_due()?;
        Ok(outcome)
    }

    /// Closes the open chunk and flushes the file if the flush interval has passed since the
    /// last flush. Call it periodically when no messages arrive; returns whether it flushed.
    pub fn flush_if_due(&mut self) -> Result<bool, RecordingError> {
        if self.dirty && self.last_flush.elapsed() >= self.options.flush_interval {
            self.flush()?;
            return Ok(true);
        }
        Ok(false)
    }

    /// Closes the open chunk and flushes the file now.
    pub fn flush(&mut self) -> Result<(), RecordingError> {
        let path = self.path.clone();
        let writer = self.writer_mut()?;
        writer
            .flush()
            .map_err(|source| mcap_err(&path, "flushing a chunk", source))?;
        self.last_flush = Instant::now();
        self.dirty = false;
        Ok(())
    }

    /// Writes the last chunk and the summary section and closes the file.
    pub fn finish(mut self) -> Result<WriteStats, RecordingError> {
        self.finish_inner()
    }

    fn finish_inner(&mut self) -> Result<WriteStats, RecordingError> {
        let Some(mut writer) = self.writer.take() else {
            return Err(RecordingError::InvalidOption {
                option: "finish",
                reason: "the writer was already finished".to_owned(),
            });
        };
        writer
            .finish()
            .map_err(|source| mcap_err(&self.path, "writing the summary", source))?;
        let mut buffered = writer.into_inner();
        buffered
            .flush()
            .map_err(|e| RecordingError::io("write", &self.path, e))?;
        let file = buffered.get_ref();
        let bytes = file
            .metadata()
            .map_err(|e| RecordingError::io("stat", &self.path, e))?
            .len();
        Ok(WriteStats {
            messages: self.messages,
            foxglove_messages: self.foxglove_messages,
            bytes,
        })
    }

    fn writer_mut(&mut self) -> Result<&mut McapWriter, RecordingError> {
        self.writer
            .as_mut()
            .ok_or_else(|| RecordingError::InvalidOption {
                option: "write",
                reason: "the writer was already finished".to_owned(),
            })
    }

    fn write_raw(
        &mut self,
        channel_id: u16,
        sequence: u32,
        message: &MessageRecord<'_>,
        data: &[u8],
    ) -> Result<(), RecordingError> {
        let header = mcap::records::MessageHeader {
            channel_id,
            sequence,
            log_time: message.log_time_ns,
            publish_time: message.publish_time_ns,
        };
        let path = self.path.clone();
        self.writer_mut()?
            .write_to_known_channel(&header, data)
            .map_err(|source| mcap_err(&path, "writing a message", source))?;
        self.dirty = true;
        tracing::trace!(
            topic = message.topic,
            sequence,
            bytes = data.len(),
            "recorded"
        );
        Ok(())
    }

    fn dora_channel(
        &mut self,
        topic: &str,
        source: &str,
        data_type: String,
    ) -> Result<(u16, u32), RecordingError> {
        let key = (topic.to_owned(), source.to_owned(), data_type);
        if let Some(state) = self.channels.get_mut(&key) {
            return Ok((state.id, state.next()));
        }
        let metadata = BTreeMap::from([
            (SOURCE_KEY.to_owned(), key.1.clone()),
            (DATA_TYPE_KEY.to_owned(), key.2.clone()),
        ]);
        let path = self.path.clone();
        let id = self
            .writer_mut()?
            .add_channel(0, topic, MESSAGE_ENCODING, &metadata)
            .map_err(|source| mcap_err(&path, "adding a channel", source))?;
        let mut state = ChannelState {
            id,
            next_sequence: 0,
        };
        let seq = state.next();
        self.channels.insert(key, state);
        Ok((id, seq))
    }

    fn foxglove_channel(
        &mut self,
        topic: &str,
        kind: FoxgloveKind,
    ) -> Result<(u16, u32), RecordingError> {
        let key = (topic.to_owned(), kind);
        if let Some(state) = self.foxglove_channels.get_mut(&key) {
            return Ok((state.id, state.next()));
        }
        let path = self.path.clone();
        let schema_id = match self.schemas.get(&kind) {
            Some(&id) => id,
            None => {
                let schema = kind.schema().ok_or_else(|| RecordingError::InvalidOption {
                    option: "foxglove_images",
                    reason: "the foxglove crate has no schema for its image types".to_owned(),
                })?;
                let id = self
                    .writer_mut()?
                    .add_schema(&schema.name, &schema.encoding, &schema.data)
                    .map_err(|source| mcap_err(&path, "adding a schema", source))?;
                self.schemas.insert(kind, id);
                id
            }
        };
        let metadata = BTreeMap::from([(MIRRORS_KEY.to_owned(), topic.to_owned())]);
        let id = self
            .writer_mut()?
            .add_channel(
                schema_id,
                &format!("{topic}{FOXGLOVE_SUFFIX}"),
                "protobuf",
                &metadata,
            )
            .map_err(|source| mcap_err(&path, "adding a channel", source))?;
        let mut state = ChannelState {
            id,
            next_sequence: 0,
        };
        let seq = state.next();
        self.foxglove_channels.insert(key, state);
        Ok((id, seq))
    }
}

impl Drop for RecordingWriter {
    fn drop(&mut self) {
        if self.writer.is_some()
            && let Err(e) = self.finish_inner()
        {
            tracing::error!(path = %self.path.display(), error = %e, "recording not finished cleanly");
        }
    }
}

fn mcap_err(path: &Path, action: &'static str, source: mcap::McapError) -> RecordingError {
    RecordingError::Mcap {
        path: path.to_owned(),
        action,
        source,
    }
}
