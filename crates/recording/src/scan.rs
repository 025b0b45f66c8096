//! A linear, damage-tolerant MCAP record scanner with exact byte offsets.
//!
//! It walks the file record by record (`opcode u8, length u64 LE, body`), unpacks each chunk
//! whole (checking its CRC before any of its messages is released) and stops at the first
//! record that is truncated, malformed or fails its CRC, reporting a [`Damage`].

use std::collections::{HashMap, VecDeque};
use std::io::{ErrorKind, Read};
use std::sync::Arc;

use mcap::records::{Record, op};

use crate::error::Damage;

const RECORD_HEADER_LEN: usize = 9;

/// A channel as its MCAP channel record defines it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ChannelInfo {
    /// MCAP channel id.
    pub id: u16,
    /// Topic name.
    pub topic: String,
    /// Message encoding (`dora-arrow-ipc`, `protobuf`, …).
    pub message_encoding: String,
    /// Name of the channel's schema, if it has one (e.g. `foxglove.RawImage`).
    pub schema_name: Option<String>,
    /// Channel metadata (`dora.source`, `dora.data_type`, …).
    pub metadata: std::collections::BTreeMap<String, String>,
}

/// One message as stored, payload not decoded.
#[derive(Debug, Clone)]
pub struct RawMessage {
    /// The channel it was written on.
    pub channel: Arc<ChannelInfo>,
    /// Per-channel sequence number.
    pub sequence: u32,
    /// Receive time, ns since the UNIX epoch.
    pub log_time_ns: u64,
    /// Send time (dora metadata timestamp), ns since the UNIX epoch.
    pub publish_time_ns: u64,
    /// The stored bytes.
    pub data: Vec<u8>,
    /// Byte offset of the record holding it (the chunk, for chunked messages).
    pub record_offset: u64,
}

/// Where the scanner is in the file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ScanEnd {
    /// Still reading.
    Reading,
    /// Data section, summary, footer and end magic all read.
    Complete,
    /// Stopped early; every message before the damage was returned.
    Damaged(Damage),
}

/// An event other than a message that the caller should know about.
pub(crate) enum ScanError {
    UnknownChannel {
        channel_id: u16,
        sequence: u32,
        offset: u64,
    },
}

pub(crate) struct Scanner<R> {
    reader: R,
    offset: u64,
    file_len: u64,
    in_summary: bool,
    end: ScanEnd,
    schemas: HashMap<u16, String>,
    channels: HashMap<u16, Arc<ChannelInfo>>,
    pending: VecDeque<Result<RawMessage, ScanError>>,
}

/// Checks the leading magic. `Err` carries a human-readable reason.
pub(crate) fn check_magic(reader: &mut impl Read) -> Result<(), String> {
    let mut magic = [0u8; 8];
    let n = read_up_to(reader, &mut magic).map_err(|e| format!("read failed: {e}"))?;
    if n == 0 {
        return Err("the file is empty".to_owned());
    }
    if n < magic.len() || magic != mcap::MAGIC {
        return Err(format!("the first {n} bytes are not the MCAP magic"));
    }
    Ok(())
}

impl<R: Read> Scanner<R> {
    /// `reader` must be positioned just after the leading magic (see [`check_magic`]).
    pub(crate) fn new(reader: R, file_len: u64) -> Self {
        Self {
            reader,
            offset: mcap::MAGIC.len() as u64,
            file_len,
            in_summary: false,
            end: ScanEnd::Reading,
            schemas: HashMap::new(),
            channels: HashMap::new(),
            pending: VecDeque::new(),
        }
    }

    pub(crate) fn end(&self) -> &ScanEnd {
        &self.end
    }

    pub(crate) fn channels(&self) -> impl Iterator<Item = &Arc<ChannelInfo>> {
        self.channels.values()
    }

    /// The next message, `None` at the end of the file or at the first damage (see [`Self::end`]).
    pub(crate) fn next_message(&mut self) -> Option<Result<RawMessage, ScanError>> {
        loop {
            if let Some(m) = self.pending.pop_front() {
                return Some(m);
            }
            if self.end != ScanEnd::Reading {
                return None;
            }
            if let Err(reason) = self.step() {
                let offset = self.offset;
                tracing::debug!(offset, %reason, "recording damaged");
                self.end = ScanEnd::Damaged(Damage { offset, reason });
            }
        }
    }

    /// Reads one record. On `Err`, `self.offset` still points at the offending record.
    fn step(&mut self) -> Result<(), String> {
        let start = self.offset;
        let mut header = [0u8; RECORD_HEADER_LEN];
        let n =
            read_up_to(&mut self.reader, &mut header).map_err(|e| format!("read failed: {e}"))?;
        if n == 0 {
            return Err(if self.in_summary {
                "the file ends inside the summary section (no footer)".to_owned()
            } else {
                "the file ends without a data-end record or footer (recording was not finished)"
                    .to_owned()
            });
        }
        if n < RECORD_HEADER_LEN {
            return Err(format!("truncated record header ({n} of 9 bytes)"));
        }
        let opcode = header[0];
        let mut len_bytes = [0u8; 8];
        len_bytes.copy_from_slice(&header[1..]);
        let len = u64::from_le_bytes(len_bytes);
        if opcode == 0 || (0x10..0x80).contains(&opcode) {
            return Err(format!("invalid record opcode {opcode:#04x}"));
        }
        let remaining = self
            .file_len
            .saturating_sub(start + RECORD_HEADER_LEN as u64);
        if len > remaining {
            return Err(format!(
                "{} record declares {len} bytes but only {remaining} remain (truncated)",
                opcode_name(opcode)
            ));
        }
        let body_len =
            usize::try_from(len).map_err(|_| format!("record of {len} bytes is too large"))?;
        let mut body = vec![0u8; body_len];
        self.reader.read_exact(&mut body).map_err(|e| {
            if e.kind() == ErrorKind::UnexpectedEof {
                format!("{} record is truncated", opcode_name(opcode))
            } else {
                format!("read failed: {e}")
            }
        })?;
        self.handle(opcode, &body, start)?;
        self.offset = start + RECORD_HEADER_LEN as u64 + len;
        if self.end == ScanEnd::Complete {
            self.check_end_magic()?;
        }
        Ok(())
    }

    fn handle(&mut self, opcode: u8, body: &[u8], offset: u64) -> Result<(), String> {
        match opcode {
            op::CHUNK => {
                let record = mcap::parse_record(opcode, body).map_err(|e| format!("chunk: {e}"))?;
                let Record::Chunk { header, data } = record else {
                    return Err("chunk record did not parse as a chunk".to_owned());
                };
                // Check the whole chunk first: nothing of it is released unless all of it reads.
                let records = crate::chunk::chunk_records(&header, &data)?;
                for record in records {
                    self.handle_record(record, offset);
                }
            }
            op::DATA_END => self.in_summary = true,
            op::FOOTER => {
                self.in_summary = true;
                self.end = ScanEnd::Complete;
            }
            // The summary only repeats schemas and channels already seen in the data section.
            op::SCHEMA | op::CHANNEL | op::MESSAGE if !self.in_summary => {
                let record = mcap::parse_record(opcode, body)
                    .map_err(|e| format!("{}: {e}", opcode_name(opcode)))?;
                self.handle_record(record.into_owned(), offset);
            }
            _ => {}
        }
        Ok(())
    }

    fn handle_record(&mut self, record: Record<'static>, offset: u64) {
        match record {
            Record::Schema { header, .. } => {
                self.schemas.insert(header.id, header.name);
            }
            Record::Channel(channel) => {
                let info = ChannelInfo {
                    id: channel.id,
                    schema_name: self.schemas.get(&channel.schema_id).cloned(),
                    topic: channel.topic,
                    message_encoding: channel.message_encoding,
                    metadata: channel.metadata,
                };
                self.channels
                    .entry(info.id)
                    .or_insert_with(|| Arc::new(info));
            }
            Record::Message { header, data } => {
                let item = match self.channels.get(&header.channel_id) {
                    Some(channel) => Ok(RawMessage {
                        channel: channel.clone(),
                        sequence: header.sequence,
                        log_time_ns: header.log_time,
                        publish_time_ns: header.publish_time,
                        data: data.into_owned(),
                        record_offset: offset,
                    }),
                    None => Err(ScanError::UnknownChannel {
                        channel_id: header.channel_id,
                        sequence: header.sequence,
                        offset,
                    }),
                };
                self.pending.push_back(item);
            }
            _ => {}
        }
    }

    fn check_end_magic(&mut self) -> Result<(), String> {
        let mut magic = [0u8; 8];
        let n =
            read_up_to(&mut self.reader, &mut magic).map_err(|e| format!("read failed: {e}"))?;
        if n < magic.len() || magic != mcap::MAGIC {
            self.end = ScanEnd::Reading;
            return Err(format!(
                "footer is not followed by the end magic ({n} bytes)"
            ));
        }
        Ok(())
    }
}

fn opcode_name(opcode: u8) -> String {
    match opcode {
        op::HEADER => "header".into(),
        op::FOOTER => "footer".into(),
        op::SCHEMA => "schema".into(),
        op::CHANNEL => "channel".into(),
        op::MESSAGE => "message".into(),
        op::CHUNK => "chunk".into(),
        op::MESSAGE_INDEX => "message-index".into(),
        op::CHUNK_INDEX => "chunk-index".into(),
        op::STATISTICS => "statistics".into(),
        op::DATA_END => "data-end".into(),
        other => format!("opcode-{other:#04x}"),
    }
}

/// Reads until `buf` is full or EOF; returns the bytes read.
fn read_up_to(reader: &mut impl Read, buf: &mut [u8]) -> std::io::Result<usize> {
    let mut filled = 0;
    while filled < buf.len() {
        match reader.read(&mut buf[filled..]) {
            Ok(0) => break,
            Ok(n) => filled += n,
            Err(e) if e.kind() == ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(filled)
}
