//! `gaze2act bench`: repeatable measurements, reported as medians with the machine they ran on.

use anyhow::{Context, Result};
use clap::{Args, Subcommand};
use gaze2act_recording::{Compression, ReplayBenchOptions, bench_replay};

#[derive(Args)]
pub struct BenchArgs {
    #[command(subcommand)]
    bench: Bench,
}

#[derive(Subcommand)]
enum Bench {
    /// Maximum replay rate of camera frames through Arrow IPC + MCAP (no dora, no sleeping).
    ///
    /// Example: gaze2act bench replay --frames 300 --width 640 --height 480 --repeat 5
    Replay {
        /// Frames per run.
        #[arg(long, default_value_t = 300)]
        frames: usize,
        #[arg(long, default_value_t = 640)]
        width: u32,
        #[arg(long, default_value_t = 480)]
        height: u32,
        /// Chunk compression: zstd, lz4 or none.
        #[arg(long, default_value = "zstd")]
        compression: String,
        /// Runs; the medians over them are reported.
        #[arg(long, default_value_t = 5)]
        repeat: usize,
    },
    /// Time of drawing the visual prompt onto one frame, in process; one JSON line on stdout
    /// (`{"stage":"render","size":"640x480","iters":N,"median_ms":..,"p90_ms":..}`), the machine
    /// on stderr.
    ///
    /// Example: gaze2act bench render --size 640x480 --iters 500 --mode contour+heatmap --save-case /tmp/render-case
    Render(crate::bench_render::RenderBenchArgs),
    /// Time of following one slot's mask into one frame (`MaskTracker::update`), on a moving
    /// sequence made from a rendered simulated robot frame; one JSON line on stdout
    /// (`{"stage":"track",..}`), the case, a tracking check and the machine on stderr.
    ///
    /// Example: gaze2act bench track --size 640x480 --iters 300
    Track(crate::bench_track::TrackBenchArgs),
    /// Time of the configured segmenter's point prompt and automatic candidates on a rendered
    /// simulated robot frame, at a CPU thread count; one JSON line per mode
    /// (`{"stage":"segment-point/sim_sam/2t",..}`, `segment-automatic/…`), the masks' IoU with
    /// the object's ground truth and the machine on stderr.
    ///
    /// Example: gaze2act bench segment --config configs/perception-sim-sam.yml --threads 2
    Segment(crate::bench_segment::SegmentBenchArgs),
    /// Time of one grounding (a trigger) at 640×480, on a simulated scene's first trigger.
    ///
    /// Example: gaze2act bench ground --size 640x480 --iters 20
    Ground(crate::bench_ground::GroundBenchArgs),
    /// Time of one action chunk (4 flow-matching Euler steps, H = 50) of the policy's action
    /// head on random conditioning; one JSON line on stdout (`{"stage":"policy","size":"BxH",..}`:
    /// batch × horizon), the head's size and the machine on stderr.
    ///
    /// Example: gaze2act bench policy --preset small --iters 20
    Policy(crate::bench_policy::PolicyBenchArgs),
    /// Period error of the G1 actuator's command stream (controller + CRC + DDS) at a rate,
    /// sent and received over loopback; one JSON line on stdout (`{"stage":"g1-stream",
    /// "send":{"median_us",..,"p99_us"},"receive":{..}}`), the machine on stderr.
    ///
    /// Example: gaze2act bench g1-stream --rate 500 --seconds 10
    G1Stream(crate::bench_g1::G1StreamBenchArgs),
    /// Median time per image of each vision model (XFeat, LighterGlue, …) on a real photograph,
    /// at 1 and 2 CPU threads and on CUDA when libtorch sees a GPU; one JSON line per model,
    /// device and thread count (`{"stage":"xfeat/cpu/2t",..}`), the machine on stderr.
    ///
    /// Example: gaze2act bench models --size 640x480 --threads 1,2 --iters 10
    Models(crate::bench_models::ModelsBenchArgs),
}

pub fn run(args: BenchArgs) -> Result<()> {
    match args.bench {
        Bench::Render(args) => crate::bench_render::run(args),
        Bench::Track(args) => crate::bench_track::run(args),
        Bench::Segment(args) => crate::bench_segment::run(args),
        Bench::Ground(args) => crate::bench_ground::run(args),
        Bench::Policy(args) => crate::bench_policy::run(args),
        Bench::G1Stream(args) => crate::bench_g1::run(args),
        Bench::Models(args) => crate::bench_models::run(args),
        Bench::Replay {
            frames,
            width,
            height,
            compression,
            repeat,
        } => {
            let compression = match compression.as_str() {
                "zstd" => Compression::Zstd,
                "lz4" => Compression::Lz4,
                "none" => Compression::None,
                other => anyhow::bail!("unknown compression `{other}`: use zstd, lz4 or none"),
            };
            let options = ReplayBenchOptions {
                frames,
                width,
                height,
                compression,
                dir: None,
            };
            println!("machine: {}", machine());
            let mut reports = Vec::new();
            for i in 0..repeat.max(1) {
                let report =
                    bench_replay(&options).with_context(|| format!("bench run {}", i + 1))?;
                eprintln!("run {}/{}:\n{report}", i + 1, repeat.max(1));
                reports.push(report);
            }
            let median = |f: fn(&gaze2act_recording::ReplayBenchReport) -> f64| {
                median(reports.iter().map(f).collect())
            };
            println!(
                "median over {} runs of {frames} {width}×{height} rgb8 frames ({compression:?} chunks):",
                reports.len()
            );
            println!(
                "  encode→IPC→decode (memory):  {:8.1} frames/s",
                median(|r| r.ipc_round_trip_fps)
            );
            println!(
                "  record (IPC + MCAP write):   {:8.1} frames/s",
                median(|r| r.write_fps)
            );
            println!(
                "  replay (MCAP read + decode): {:8.1} frames/s",
                median(|r| r.read_fps)
            );
            Ok(())
        }
    }
}

pub(crate) fn median(mut values: Vec<f64>) -> f64 {
    values.sort_by(f64::total_cmp);
    let n = values.len();
    if n == 0 {
        return f64::NAN;
    }
    if n % 2 == 1 {
        values[n / 2]
    } else {
        (values[n / 2 - 1] + values[n / 2]) / 2.0
    }
}

/// CPU model and core count, so that quoted numbers say where they came from.
pub(crate) fn machine() -> String {
    let model = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split(':').nth(1))
                .map(|m| m.trim().to_owned())
        })
        .unwrap_or_else(|| "unknown CPU".into());
    let cores = std::thread::available_parallelism().map_or(0, |n| n.get());
    format!("{model}, {cores} cores available")
}
