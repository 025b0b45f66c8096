//! MCAP recording and replay of dora messages.
//!
//! [`RecordingWriter`] stores every dora message exactly (Arrow payload, metadata parameters,
//! times) in a chunked, crash-safe MCAP file; [`RecordingReader`] streams them back, recovering
//! the readable prefix of unfinished or damaged files; [`summarize`] gives per-topic statistics;
//! [`ReplaySchedule`] is the replayer's timing and [`StampMap`] re-stamps a replay onto the live
//! clock. The crate knows nothing of the dora runtime:
//! the `recorder` and `replayer` nodes and the `gaze2act recording` CLI are thin shells on it.
//!
//! # File format
//!
//! Plain MCAP (profile `gaze2act-dora`), readable by any MCAP tool:
//!
//! * **One channel per recorded topic.** Topic = the recorder's input id. Message encoding
//!   [`MESSAGE_ENCODING`] (`dora-arrow-ipc`), no schema (schema id 0: the payload describes
//!   itself). Channel metadata: [`SOURCE_KEY`] (`dora.source`) = the dora output it came from,
//!   `node/output`; [`DATA_TYPE_KEY`] (`dora.data_type`) = the Arrow data type as Arrow
//!   displays it (e.g. `UInt8`). If a topic's data type changes, a second channel with the
//!   same topic and the new type is added.
//! * **Message data** = an Arrow IPC *stream* (schema message, one record batch, end marker)
//!   of a record batch with one nullable column [`PAYLOAD_COLUMN`] (`payload`) holding the
//!   payload array exactly. The Arrow schema's custom metadata key [`PARAMETERS_KEY`]
//!   (`dora.parameters`) holds the dora `MetadataParameters` as JSON in `Parameter`'s own serde
//!   form, e.g. `{"width":{"Integer":640},"encoding":{"String":"rgb8"}}`; non-finite floats are
//!   stored as bit patterns (`{"FloatBits":…}`, `{"ListFloatBits":[…]}`) so that every variant,
//!   `Timestamp` included, round-trips bit for bit.
//! * **Times**: `log_time` = receive time at the recorder, `publish_time` = the dora metadata
//!   (uhlc) timestamp, both ns since the UNIX epoch. `sequence` counts 0, 1, 2, … per channel.
//! * **Foxglove mirrors.** A message whose parameters have `encoding` ∈ {rgb8, bgr8, mono8,
//!   jpeg} is also written on `<topic>/foxglove` ([`FOXGLOVE_SUFFIX`]) as protobuf
//!   `foxglove.RawImage` (raw encodings) or `foxglove.CompressedImage` (`format: "jpeg"`),
//!   same times, channel metadata `dora.mirrors` = the topic. A frame that does not decode as a
//!   [`gaze2act_messages::Image`] is still recorded on its dora channel; only the mirror is
//!   skipped ([`FoxgloveOutcome::Skipped`] names the topic and field).
//! * **Chunks**: zstd (default), lz4 or none; a chunk is closed when it passes the chunk size
//!   (default 8 MiB) and, with the file flushed, at least every flush interval (default 0.5 s).
//!   Chunks are built in memory and written whole, with CRCs. Schema and channel records are
//!   written inside the chunk of their first message and repeated in the summary.
//!
//! # Crash safety and recovery
//!
//! A writer killed at any point (SIGKILL included) leaves a file that is complete up to its
//! last flushed chunk. [`RecordingReader`] never needs the summary: it reads records linearly
//! and decodes a chunk only after its CRC checks, so it returns every message of every complete
//! chunk before the first truncated, corrupt or missing record, then reports
//! [`RecordingError::Damaged`] with the byte offset and the reason. It never returns a message
//! from a damaged chunk and never panics on bad input.
//!
//! # Example
//!
//! ```
//! use std::sync::Arc;
//! use arrow::array::{ArrayRef, Float32Array};
//! use gaze2act_recording::{MessageRecord, RecordingReader, RecordingWriter};
//! use gaze2act_messages::{MetadataParameters, Parameter};
//!
//! let dir = tempfile::tempdir()?;
//! let path = dir.path().join("gaze.mcap");
//! let mut writer = RecordingWriter::create(&path)?;
//! let gaze: ArrayRef = Arc::new(Float32Array::from(vec![320.5, 240.0]));
//! let params = MetadataParameters::from([("stamp_ns".to_owned(), Parameter::Integer(7))]);
//! writer.write(&MessageRecord {
//!     topic: "gaze",
//!     source: "aria-capture/gaze",
//!     log_time_ns: 1_000,
//!     publish_time_ns: 900,
//!     parameters: &params,
//!     array: gaze.as_ref(),
//! })?;
//! writer.finish()?;
//!
//! let (messages, damage) = RecordingReader::open(&path)?.read_all()?;
//! assert!(damage.is_none());
//! assert_eq!(messages[0].topic, "gaze");
//! assert_eq!(messages[0].parameters, params);
//! assert_eq!(messages[0].array.to_data(), gaze.to_data());
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

mod bench;
mod chunk;
mod error;
mod format;
mod foxglove;
mod info;
mod params;
mod reader;
mod restamp;
mod scan;
mod schedule;
#[cfg(test)]
mod test_util;
mod writer;

pub use bench::{ReplayBenchOptions, ReplayBenchReport, bench_replay};
pub use error::{Damage, RecordingError};
pub use format::{
    DATA_TYPE_KEY, FOXGLOVE_SUFFIX, MESSAGE_ENCODING, MIRRORS_KEY, PARAMETERS_KEY, PAYLOAD_COLUMN,
    PROFILE, PayloadError, SOURCE_KEY, decode_payload, encode_payload,
};
pub use foxglove::is_image;
pub use info::{RecordingInfo, TopicInfo, summarize};
pub use params::{parameters_from_json, parameters_to_json};
pub use reader::{RecordedMessage, RecordingReader, decode_message};
pub use restamp::{RECORDED_STAMP_KEY, Restamper, STAMP_KEY, StampMap};
pub use scan::{ChannelInfo, RawMessage};
pub use schedule::{LatenessStats, ReplaySchedule};
pub use writer::{
    Compression, FoxgloveOutcome, MessageRecord, RecordingWriter, WriteStats, WriterOptions,
};

/// Nanoseconds since the UNIX epoch, now: the session clock (`gaze2act_messages::clock`).
pub use gaze2act_messages::clock::now_ns;
