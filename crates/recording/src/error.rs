//! The error type of this crate.

use std::path::PathBuf;

/// Everything that can go wrong while writing, reading or replaying a recording.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RecordingError {
    /// The file could not be created, opened, read or written.
    #[error("{action} `{path}`")]
    Io {
        /// What was being done ("create", "open", "write", …).
        action: &'static str,
        /// The file.
        path: PathBuf,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
    /// The file does not start like an MCAP file (empty, too short, or another format).
    #[error("`{path}` is not an MCAP recording: {reason}")]
    NotMcap {
        /// The file.
        path: PathBuf,
        /// What was found instead.
        reason: String,
    },
    /// The MCAP writer failed.
    #[error("MCAP writer failed on `{path}` while {action}")]
    Mcap {
        /// The file being written.
        path: PathBuf,
        /// What the writer was doing.
        action: &'static str,
        /// The underlying error.
        #[source]
        source: mcap::McapError,
    },
    /// A payload could not be encoded as an Arrow IPC stream.
    #[error("cannot encode the payload of topic `{topic}` as Arrow IPC")]
    EncodePayload {
        /// The topic.
        topic: String,
        /// The underlying error.
        #[source]
        source: arrow::error::ArrowError,
    },
    /// The metadata parameters of a message could not be serialised.
    #[error("cannot serialise the metadata parameters of topic `{topic}`")]
    EncodeParameters {
        /// The topic.
        topic: String,
        /// The underlying error.
        #[source]
        source: serde_json::Error,
    },
    /// A recorded message's payload is not a valid `dora-arrow-ipc` message.
    #[error("message {sequence} of topic `{topic}` has a bad payload: {reason}")]
    DecodePayload {
        /// The topic.
        topic: String,
        /// The MCAP sequence number of the message.
        sequence: u32,
        /// What was wrong.
        reason: String,
    },
    /// A message referenced a channel id that no channel record defined.
    #[error("message {sequence} at byte {offset} references unknown channel {channel_id}")]
    UnknownChannel {
        /// The channel id.
        channel_id: u16,
        /// The MCAP sequence number.
        sequence: u32,
        /// Byte offset of the record (of the chunk for messages inside a chunk).
        offset: u64,
    },
    /// The file is damaged or truncated; every message before `offset` was returned.
    #[error("`{path}` is damaged at byte {offset}: {reason}")]
    Damaged {
        /// The file.
        path: PathBuf,
        /// Where reading stopped.
        offset: u64,
        /// What was wrong.
        reason: String,
    },
    /// A replay or writer option is out of range.
    #[error("invalid option `{option}`: {reason}")]
    InvalidOption {
        /// The option.
        option: &'static str,
        /// Why it is rejected.
        reason: String,
    },
}

impl RecordingError {
    pub(crate) fn io(
        action: &'static str,
        path: impl Into<PathBuf>,
        source: std::io::Error,
    ) -> Self {
        Self::Io {
            action,
            path: path.into(),
            source,
        }
    }
}

/// Where and why reading a recording stopped before its regular end.
///
/// Every message stored before [`Damage::offset`] was read.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Damage {
    /// Byte offset of the first record that could not be read.
    pub offset: u64,
    /// What was wrong (truncated record, bad CRC, missing footer, …).
    pub reason: String,
}

impl std::fmt::Display for Damage {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "at byte {}: {}", self.offset, self.reason)
    }
}
