//! `cargo run --release -p gaze2act-recording --example bench_replay -- [FRAMES] [zstd|lz4|none]`:
//! the maximum replay rate of 640×480 rgb8 frames through encode → IPC → MCAP → decode.

use gaze2act_recording::{ReplayBenchOptions, bench_replay};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let mut options = ReplayBenchOptions::default();
    if let Some(frames) = args.next() {
        options.frames = frames.parse()?;
    }
    if let Some(compression) = args.next() {
        options.compression = compression.parse()?;
    }
    println!("{}", bench_replay(&options)?);
    Ok(())
}
