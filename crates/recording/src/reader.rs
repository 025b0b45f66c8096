//! [`RecordingReader`]: streams the dora messages of a recording back, tolerating damage.

use std::fs::File;
use std::io::BufReader;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use arrow::array::ArrayRef;
use dora_message::metadata::MetadataParameters;

use crate::error::{Damage, RecordingError};
use crate::format::{MESSAGE_ENCODING, SOURCE_KEY, decode_payload};
use crate::scan::{ChannelInfo, RawMessage, ScanEnd, ScanError, Scanner, check_magic};

/// One recorded dora message, decoded.
#[derive(Debug, Clone)]
pub struct RecordedMessage {
    /// Topic: the recorder's input id.
    pub topic: String,
    /// The dora output it was received from (`node/output`), empty if unknown.
    pub source: String,
    /// Per-channel sequence number (0, 1, 2, … in recording order).
    pub sequence: u32,
    /// Receive time, ns since the UNIX epoch.
    pub log_time_ns: u64,
    /// Send time (the dora metadata timestamp), ns since the UNIX epoch.
    pub publish_time_ns: u64,
    /// The dora metadata parameters, exactly as received.
    pub parameters: MetadataParameters,
    /// The Arrow payload, exactly as received.
    pub array: ArrayRef,
}

impl RecordedMessage {
    /// The message as a [`crate::MessageRecord`] to write again (copy a recording, or edit one
    /// by changing fields: `MessageRecord { log_time_ns: t, ..m.as_record() }`).
    pub fn as_record(&self) -> crate::MessageRecord<'_> {
        crate::MessageRecord {
            topic: &self.topic,
            source: &self.source,
            log_time_ns: self.log_time_ns,
            publish_time_ns: self.publish_time_ns,
            parameters: &self.parameters,
            array: self.array.as_ref(),
        }
    }
}

/// Reads a recording linearly, chunk by chunk, without needing its summary.
///
/// Iterating yields every dora message (`dora-arrow-ipc` channels; Foxglove mirrors and other
/// channels are skipped) in recording order. A file that was not finished (crash, SIGKILL),
/// is truncated or corrupt yields every message of every complete chunk before the damage,
/// then one [`RecordingError::Damaged`] naming the byte offset and the reason, then ends.
/// A single message that does not decode yields a [`RecordingError::DecodePayload`] and
/// iteration goes on.
///
/// ```no_run
/// use gaze2act_recording::RecordingReader;
///
/// for item in RecordingReader::open("recordings/demo.mcap")? {
///     match item {
///         Ok(msg) => println!("{} #{} {:?}", msg.topic, msg.sequence, msg.array.data_type()),
///         Err(e) => eprintln!("{e}"),
///     }
/// }
/// # Ok::<(), gaze2act_recording::RecordingError>(())
/// ```
pub struct RecordingReader {
    path: PathBuf,
    scanner: Scanner<BufReader<File>>,
    reported_damage: bool,
}

impl RecordingReader {
    /// Opens a recording. Fails only if the file cannot be opened or is not MCAP at all
    /// (empty, or no MCAP magic); any later damage is reported while iterating.
    pub fn open(path: impl AsRef<Path>) -> Result<Self, RecordingError> {
        let path = path.as_ref();
        let file = File::open(path).map_err(|e| RecordingError::io("open", path, e))?;
        let file_len = file
            .metadata()
            .map_err(|e| RecordingError::io("stat", path, e))?
            .len();
        let mut reader = BufReader::with_capacity(1 << 20, file);
        check_magic(&mut reader).map_err(|reason| RecordingError::NotMcap {
            path: path.to_owned(),
            reason,
        })?;
        Ok(Self {
            path: path.to_owned(),
            scanner: Scanner::new(reader, file_len),
            reported_damage: false,
        })
    }

    /// The file being read.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The next stored message of any channel (Foxglove mirrors included), payload not decoded.
    /// `None` at the end of the file or at the first damage; see [`Self::damage`].
    pub fn next_raw(&mut self) -> Option<Result<RawMessage, RecordingError>> {
        self.scanner.next_message().map(|item| {
            item.map_err(|e| match e {
                ScanError::UnknownChannel {
                    channel_id,
                    sequence,
                    offset,
                } => RecordingError::UnknownChannel {
                    channel_id,
                    sequence,
                    offset,
                },
            })
        })
    }

    /// Where reading stopped early, once it has (`None` while reading and for complete files).
    pub fn damage(&self) -> Option<&Damage> {
        match self.scanner.end() {
            ScanEnd::Damaged(d) => Some(d),
            _ => None,
        }
    }

    /// Whether the whole file, summary and footer included, has been read without damage.
    pub fn is_complete(&self) -> bool {
        *self.scanner.end() == ScanEnd::Complete
    }

    /// The channels seen so far.
    pub fn channels(&self) -> Vec<Arc<ChannelInfo>> {
        let mut channels: Vec<_> = self.scanner.channels().cloned().collect();
        channels.sort_by_key(|c| c.id);
        channels
    }

    /// Reads everything: all decodable messages, plus the damage if the file was not complete.
    /// A message that fails to decode is an error here (unlike when iterating).
    pub fn read_all(self) -> Result<(Vec<RecordedMessage>, Option<Damage>), RecordingError> {
        let mut messages = Vec::new();
        let mut damage = None;
        for item in self {
            match item {
                Ok(m) => messages.push(m),
                Err(RecordingError::Damaged { offset, reason, .. }) => {
                    damage = Some(Damage { offset, reason });
                }
                Err(e) => return Err(e),
            }
        }
        Ok((messages, damage))
    }
}

/// Decodes a raw message of a `dora-arrow-ipc` channel.
pub fn decode_message(raw: RawMessage) -> Result<RecordedMessage, RecordingError> {
    let (array, parameters) =
        decode_payload(&raw.data).map_err(|e| RecordingError::DecodePayload {
            topic: raw.channel.topic.clone(),
            sequence: raw.sequence,
            reason: e.to_string(),
        })?;
    Ok(RecordedMessage {
        topic: raw.channel.topic.clone(),
        source: raw
            .channel
            .metadata
            .get(SOURCE_KEY)
            .cloned()
            .unwrap_or_default(),
        sequence: raw.sequence,
        log_time_ns: raw.log_time_ns,
        publish_time_ns: raw.publish_time_ns,
        parameters,
        array,
    })
}

impl Iterator for RecordingReader {
    type Item = Result<RecordedMessage, RecordingError>;

    fn next(&mut self) -> Option<Self::Item> {
        loop {
            match self.next_raw() {
                Some(Ok(raw)) if raw.channel.message_encoding == MESSAGE_ENCODING => {
                    return Some(decode_message(raw));
                }
                Some(Ok(_)) => continue,
                Some(Err(e)) => return Some(Err(e)),
                None => {
                    if self.reported_damage {
                        return None;
                    }
                    let damage = self.damage()?.clone();
                    self.reported_damage = true;
                    return Some(Err(RecordingError::Damaged {
                        path: self.path.clone(),
                        offset: damage.offset,
                        reason: damage.reason,
                    }));
                }
            }
        }
    }
}
