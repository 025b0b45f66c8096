//! Decoding one chunk with every length checked against the bytes actually there, so that a
//! corrupt chunk is an error, never a huge allocation or a panic.

use std::io::Read;

use mcap::records::{ChunkHeader, Record};

/// Largest uncompressed chunk accepted. Writers close chunks at their chunk size (8 MiB by
/// default) plus one message, so a larger claim is corruption, not data.
pub(crate) const MAX_CHUNK_UNCOMPRESSED: u64 = 512 << 20;

/// Decompresses the chunk, checks its size and CRC, and parses the records inside.
pub(crate) fn chunk_records(
    header: &ChunkHeader,
    data: &[u8],
) -> Result<Vec<Record<'static>>, String> {
    let size = header.uncompressed_size;
    if size > MAX_CHUNK_UNCOMPRESSED {
        return Err(format!(
            "chunk declares {size} uncompressed bytes (limit {MAX_CHUNK_UNCOMPRESSED})"
        ));
    }
    let plain = match header.compression.as_str() {
        "" => data.to_vec(),
        "zstd" => {
            let decoder =
                zstd::stream::read::Decoder::new(data).map_err(|e| format!("zstd chunk: {e}"))?;
            read_bounded(decoder, size).map_err(|e| format!("zstd chunk: {e}"))?
        }
        "lz4" => {
            let decoder = lz4::Decoder::new(data).map_err(|e| format!("lz4 chunk: {e}"))?;
            read_bounded(decoder, size).map_err(|e| format!("lz4 chunk: {e}"))?
        }
        other => return Err(format!("unsupported chunk compression `{other}`")),
    };
    if plain.len() as u64 != size {
        return Err(format!(
            "chunk decompresses to {} bytes, header says {size}",
            plain.len()
        ));
    }
    if header.uncompressed_crc != 0 {
        let crc = crc32fast::hash(&plain);
        if crc != header.uncompressed_crc {
            return Err(format!(
                "chunk CRC mismatch (stored {:08x}, computed {crc:08x})",
                header.uncompressed_crc
            ));
        }
    }
    let mut records = Vec::new();
    let mut rest = plain.as_slice();
    while !rest.is_empty() {
        if rest.len() < 9 {
            return Err("chunk ends inside a record header".to_owned());
        }
        let opcode = rest[0];
        let mut len = [0u8; 8];
        len.copy_from_slice(&rest[1..9]);
        let len = u64::from_le_bytes(len);
        let body_len = usize::try_from(len)
            .ok()
            .filter(|&l| l <= rest.len() - 9)
            .ok_or_else(|| {
                format!(
                    "record in chunk declares {len} bytes, {} remain",
                    rest.len() - 9
                )
            })?;
        let body = &rest[9..9 + body_len];
        let record = mcap::parse_record(opcode, body)
            .map_err(|e| format!("record {opcode:#04x} in chunk: {e}"))?;
        records.push(record.into_owned());
        rest = &rest[9 + body_len..];
    }
    Ok(records)
}

/// Reads at most `limit + 1` bytes (one more reveals a wrong size without reading on).
fn read_bounded(reader: impl Read, limit: u64) -> std::io::Result<Vec<u8>> {
    let mut out = Vec::with_capacity(usize::try_from(limit.min(64 << 20)).unwrap_or(0));
    reader.take(limit + 1).read_to_end(&mut out)?;
    Ok(out)
}
