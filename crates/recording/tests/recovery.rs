//! Reading unfinished, truncated, corrupt and foreign files.

mod common;

use std::io::Write;

use common::{TestResult, same, samples, write};
use gaze2act_recording::{
    MessageRecord, RecordingError, RecordingReader, WriterOptions, summarize,
};

/// Reads `bytes` as a recording: (messages, damage), or the open error.
fn read_bytes(
    dir: &std::path::Path,
    bytes: &[u8],
) -> Result<
    (
        Vec<gaze2act_recording::RecordedMessage>,
        Option<gaze2act_recording::Damage>,
    ),
    RecordingError,
> {
    let path = dir.join("cut.mcap");
    std::fs::write(&path, bytes).map_err(|e| RecordingError::Io {
        action: "write",
        path: path.clone(),
        source: e,
    })?;
    RecordingReader::open(&path)?.read_all()
}

#[test]
fn every_truncation_yields_a_prefix_and_says_where_it_stopped() -> TestResult {
    let dir = tempfile::tempdir()?;
    let path = dir.path().join("full.mcap");
    let samples = samples(12);
    // Small chunks: many chunk boundaries to cut across.
    write(&path, WriterOptions::new().chunk_size(600), &samples)?;
    let full = std::fs::read(&path)?;
    let mut best_so_far = 0usize;
    let mut damaged_cuts = 0usize;
    // Every offset over the first chunks, then a prime stride (and the very end).
    let cuts = (0..2000.min(full.len()))
        .chain((2000..full.len()).step_by(13))
        .chain(full.len().saturating_sub(64)..full.len());
    let mut tried = 0usize;
    for cut in cuts {
        tried += 1;
        match read_bytes(dir.path(), &full[..cut]) {
            Err(RecordingError::NotMcap { .. }) => assert!(cut < 8, "cut {cut} rejected"),
            Err(e) => return Err(format!("cut {cut}: {e}").into()),
            Ok((messages, damage)) => {
                let damage = damage.ok_or(format!("cut {cut}: no damage reported"))?;
                assert!(damage.offset <= cut as u64, "cut {cut}: {damage}");
                damaged_cuts += 1;
                for (i, msg) in messages.iter().enumerate() {
                    assert!(same(&samples[i], msg), "cut {cut}: message {i} is wrong");
                }
                // Longer files never give fewer messages.
                assert!(messages.len() >= best_so_far, "cut {cut}");
                best_so_far = messages.len();
            }
        }
    }
    assert!(damaged_cuts + 8 >= tried, "{damaged_cuts} of {tried}");
    // All messages are in the data section: cutting only the summary loses none.
    assert_eq!(best_so_far, samples.len());
    let (all, damage) = read_bytes(dir.path(), &full)?;
    assert_eq!((all.len(), damage), (samples.len(), None));
    Ok(())
}

#[test]
fn a_flipped_byte_never_yields_a_wrong_message() -> TestResult {
    let dir = tempfile::tempdir()?;
    let path = dir.path().join("full.mcap");
    let samples = samples(8);
    write(&path, WriterOptions::new().chunk_size(600), &samples)?;
    let full = std::fs::read(&path)?;
    for pos in (8..full.len()).step_by(11) {
        let mut bytes = full.clone();
        bytes[pos] ^= 0x5a;
        // Any outcome but a panic or a wrong message is fine.
        if let Ok((messages, _)) = read_bytes(dir.path(), &bytes) {
            for (i, msg) in messages.iter().enumerate() {
                assert!(
                    same(&samples[i], msg),
                    "flip at {pos}: message {i} is wrong"
                );
            }
        }
    }
    Ok(())
}

#[test]
fn an_unfinished_writer_leaves_every_flushed_chunk_readable() -> TestResult {
    let dir = tempfile::tempdir()?;
    let path = dir.path().join("crash.mcap");
    let samples = samples(5);
    let mut writer = WriterOptions::new().create(&path)?;
    for (i, s) in samples.iter().enumerate() {
        writer.write(&MessageRecord {
            topic: s.topic,
            source: s.source,
            log_time_ns: i as u64,
            publish_time_ns: i as u64,
            parameters: &s.parameters,
            array: s.array.as_ref(),
        })?;
        if i == 9 {
            writer.flush()?;
        }
    }
    // Simulate a crash: the writer never finishes and its buffers are lost.
    std::mem::forget(writer);
    let (messages, damage) = RecordingReader::open(&path)?.read_all()?;
    assert_eq!(messages.len(), 10);
    let damage = damage.ok_or("no damage reported")?;
    assert!(damage.reason.contains("not finished"), "{damage}");
    let info = summarize(&path)?;
    assert!(!info.complete);
    assert!(info.to_string().contains("recovered"), "{info}");
    Ok(())
}

#[test]
fn empty_and_garbage_files_are_rejected_cleanly() -> TestResult {
    let dir = tempfile::tempdir()?;
    let empty = dir.path().join("empty.mcap");
    std::fs::File::create(&empty)?;
    let err = RecordingReader::open(&empty)
        .err()
        .ok_or("empty file accepted")?;
    assert!(err.to_string().contains("empty"), "{err}");
    assert!(summarize(&empty).is_err());

    let garbage = dir.path().join("garbage.mcap");
    let mut f = std::fs::File::create(&garbage)?;
    f.write_all(
        &(0..4096u32)
            .map(|i| (i * 7919 % 251) as u8)
            .collect::<Vec<_>>(),
    )?;
    drop(f);
    assert!(matches!(
        RecordingReader::open(&garbage),
        Err(RecordingError::NotMcap { .. })
    ));

    // The magic followed by garbage: no messages, damage right after the magic.
    let mut bytes = mcap::MAGIC.to_vec();
    bytes.extend((0..4096u32).map(|i| (i * 31 % 256) as u8));
    let (messages, damage) = read_bytes(dir.path(), &bytes)?;
    assert!(messages.is_empty());
    assert_eq!(damage.map(|d| d.offset), Some(8));
    assert!(matches!(
        RecordingReader::open(dir.path().join("missing.mcap")),
        Err(RecordingError::Io { .. })
    ));
    Ok(())
}
