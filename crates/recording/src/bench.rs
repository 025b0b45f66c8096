//! [`bench_replay`]: how fast 640×480 rgb8 frames go through encode → Arrow IPC → MCAP → decode.

use std::fmt;
use std::path::PathBuf;
use std::time::Instant;

use dora_message::metadata::MetadataParameters;
use gaze2act_messages::{Image, Message};

use crate::error::RecordingError;
use crate::format::{decode_payload, encode_payload};
use crate::reader::RecordingReader;
use crate::writer::{Compression, MessageRecord, WriterOptions};

/// What [`bench_replay`] measures.
#[derive(Debug, Clone)]
pub struct ReplayBenchOptions {
    /// Number of frames.
    pub frames: usize,
    /// Frame width in pixels.
    pub width: u32,
    /// Frame height in pixels.
    pub height: u32,
    /// Chunk compression of the temporary recording.
    pub compression: Compression,
    /// Where the temporary recording is written (deleted afterwards); default the OS temp dir.
    pub dir: Option<PathBuf>,
}

impl Default for ReplayBenchOptions {
    fn default() -> Self {
        Self {
            frames: 300,
            width: 640,
            height: 480,
            compression: Compression::Zstd,
            dir: None,
        }
    }
}

/// Frames per second of each stage.
#[derive(Debug, Clone)]
pub struct ReplayBenchReport {
    /// The options measured.
    pub options: ReplayBenchOptions,
    /// Bytes of one frame.
    pub frame_bytes: usize,
    /// In memory: `Image::encode` → IPC encode → IPC decode → `Image::decode`.
    pub ipc_round_trip_fps: f64,
    /// Recording: IPC encode + MCAP write (compression, Foxglove mirror) + finish.
    pub write_fps: f64,
    /// Replay side: MCAP read (decompression) + IPC decode + `Image::decode`.
    pub read_fps: f64,
    /// Size of the recording.
    pub file_bytes: u64,
}

impl fmt::Display for ReplayBenchReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let o = &self.options;
        let mb = self.frame_bytes as f64 / 1e6;
        writeln!(
            f,
            "{} frames {}×{} rgb8 ({:.2} MB each), {:?} chunks, file {:.1} MB",
            o.frames,
            o.width,
            o.height,
            mb,
            o.compression,
            self.file_bytes as f64 / 1e6
        )?;
        writeln!(
            f,
            "  encode→IPC→decode (memory): {:8.1} frames/s ({:.0} MB/s)",
            self.ipc_round_trip_fps,
            self.ipc_round_trip_fps * mb
        )?;
        writeln!(
            f,
            "  record (IPC + MCAP write):  {:8.1} frames/s ({:.0} MB/s)",
            self.write_fps,
            self.write_fps * mb
        )?;
        write!(
            f,
            "  replay (MCAP read + decode): {:7.1} frames/s ({:.0} MB/s)",
            self.read_fps,
            self.read_fps * mb
        )
    }
}

/// Measures the maximum replay rate of synthetic camera frames, without dora.
pub fn bench_replay(options: &ReplayBenchOptions) -> Result<ReplayBenchReport, RecordingError> {
    let frames = options.frames.max(1);
    let (w, h) = (options.width.max(1), options.height.max(1));
    let frame_bytes = w as usize * h as usize * 3;
    let images: Vec<Image> = (0..frames.min(8))
        .map(|i| Image::from_rgb8(w, h, synthetic_frame(w, h, i as u32), "bench", 1, i as u64))
        .collect();
    let bench_err = |reason: String| RecordingError::InvalidOption {
        option: "bench",
        reason,
    };

    // 1. In memory.
    let start = Instant::now();
    for i in 0..frames {
        let encoded = images[i % images.len()]
            .encode()
            .map_err(|e| bench_err(e.to_string()))?;
        let bytes = encode_payload(&encoded.array, &encoded.parameters)
            .map_err(|e| bench_err(e.to_string()))?;
        let (array, params) = decode_payload(&bytes).map_err(|e| bench_err(e.to_string()))?;
        Image::decode("bench", array.as_ref(), &params).map_err(|e| bench_err(e.to_string()))?;
    }
    let ipc_round_trip_fps = frames as f64 / start.elapsed().as_secs_f64();

    // 2. Write a recording.
    let dir = options.dir.clone().unwrap_or_else(std::env::temp_dir);
    let path = dir.join(format!("gaze2act-bench-replay-{}.mcap", std::process::id()));
    let encoded: Vec<(arrow::array::ArrayRef, MetadataParameters)> = images
        .iter()
        .map(|img| img.encode().map(|e| (e.array, e.parameters)))
        .collect::<Result<_, _>>()
        .map_err(|e| bench_err(e.to_string()))?;
    let start = Instant::now();
    let mut writer = WriterOptions::new()
        .compression(options.compression)
        .create(&path)?;
    for i in 0..frames {
        let (array, parameters) = &encoded[i % encoded.len()];
        let t = i as u64 * 33_333_333;
        writer.write(&MessageRecord {
            topic: "image",
            source: "bench/image",
            log_time_ns: t,
            publish_time_ns: t,
            parameters,
            array: array.as_ref(),
        })?;
    }
    let stats = writer.finish()?;
    let write_fps = frames as f64 / start.elapsed().as_secs_f64();

    // 3. Read it back as the replayer does.
    let start = Instant::now();
    let mut read = 0usize;
    for item in RecordingReader::open(&path)? {
        let msg = item?;
        Image::decode(&msg.topic, msg.array.as_ref(), &msg.parameters)
            .map_err(|e| bench_err(e.to_string()))?;
        read += 1;
    }
    let read_fps = read as f64 / start.elapsed().as_secs_f64();
    let _ = std::fs::remove_file(&path);
    if read != frames {
        return Err(bench_err(format!("wrote {frames} frames, read {read}")));
    }
    Ok(ReplayBenchReport {
        options: ReplayBenchOptions {
            frames,
            ..options.clone()
        },
        frame_bytes,
        ipc_round_trip_fps,
        write_fps,
        read_fps,
        file_bytes: stats.bytes,
    })
}

/// A camera-like frame: smooth gradients plus low-amplitude noise (compresses like a real one).
fn synthetic_frame(w: u32, h: u32, seed: u32) -> Vec<u8> {
    let mut state = 0x9E37_79B9u32 ^ seed.wrapping_mul(0x85EB_CA6B);
    let mut data = Vec::with_capacity(w as usize * h as usize * 3);
    for y in 0..h {
        for x in 0..w {
            state ^= state << 13;
            state ^= state >> 17;
            state ^= state << 5;
            let noise = (state & 0x07) as u8;
            data.push(((x + seed) & 0xff) as u8 ^ noise);
            data.push((y & 0xff) as u8 ^ noise);
            data.push((((x + y) / 4) & 0xff) as u8 ^ noise);
        }
    }
    data
}
