//! `gaze2act`: the offline tools of the gaze2act system.
//!
//! One verb per job, each with examples in its `--help`:
//! - `gaze2act recording info|frames|report` — inspect MCAP recordings; report what the
//!   perception stages did in one.
//! - `gaze2act ground` — ground a gaze point in the robot view (one case or a batch).
//! - `gaze2act bench replay` — measure the record/replay path without dora.
//! - `gaze2act segment` — draw the masks the configured segmenter finds in an image.
//! - `gaze2act render` — draw the visual prompt of a mask (and fixation) onto an image.
//! - `gaze2act bench render` — time the prompt renderer on a synthetic frame.
//! - `gaze2act eval cases|score` — make grounding evaluation cases and score `ground`'s answers.
//! - `gaze2act policy info`, `gaze2act bench policy` — the policy's sizes and chunk latency.
//! - `gaze2act train` — train the policy (simulated ambiguous-target task, or recordings).
//! - `gaze2act g1 play` — play a file of action chunks on the G1 (or g1-sim) with the actuator's
//!   safety; `gaze2act bench g1-stream` times its command stream.
//! - `gaze2act aria project` — Aria eye gaze to an RGB pixel with a device's calibration.
//! - `gaze2act voice detect` — spot keywords in a recording (how a keyword is tuned).

mod aria_cmd;
mod bench_cmd;
mod bench_g1;
mod bench_ground;
mod bench_models;
mod bench_policy;
mod bench_render;
mod bench_segment;
mod bench_timing;
mod bench_track;
mod eval;
mod g1_cmd;
mod ground_cmd;
mod policy_cmd;
mod recording_cmd;
mod render_cmd;
mod report_cmd;
mod segment_cmd;
mod signed_args;
mod train;
mod voice_cmd;

use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(
    name = "gaze2act",
    version,
    about = "Offline tools of the gaze2act gaze-to-action system"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Inspect MCAP recordings made by the recorder node.
    Recording(recording_cmd::RecordingArgs),
    /// Ground a gaze point of an ego image in a robot image (mask + point + score).
    Ground(ground_cmd::GroundArgs),
    /// Benchmarks of the offline-measurable paths; prints medians and the machine.
    Bench(bench_cmd::BenchArgs),
    /// Draw the visual prompt (contour, heatmap) of a mask and fixation onto an image file.
    Render(render_cmd::RenderArgs),
    /// Draw the whole objects (or all candidates) the configured segmenter finds in an image.
    Segment(segment_cmd::SegmentArgs),
    /// Evaluate cross-view gaze grounding: make cases (sim suites, Middlebury stereo), score answers.
    Eval(eval::EvalArgs),
    /// Inspect the gaze-conditioned policy (parameter counts per module).
    Policy(policy_cmd::PolicyArgs),
    /// Train the policy on the simulated ambiguous-target task or on recordings.
    Train(train::TrainArgs),
    /// Drive the Unitree G1 (or g1-sim) from the command line: play action chunks.
    G1(g1_cmd::G1Args),
    /// Project Aria tools: eye gaze to an RGB pixel with a device's calibration.
    Aria(aria_cmd::AriaArgs),
    /// Voice trigger tools: spot keywords in a recording (tune thresholds), list microphones.
    Voice(voice_cmd::VoiceArgs),
}

fn main() -> std::process::ExitCode {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| "warn,gaze2act_unitree=info,rustdds=error,zenoh=error".into()),
        )
        .with_writer(std::io::stderr)
        .init();
    let result = match signed_args::parse::<Cli>().command {
        Command::Recording(args) => recording_cmd::run(args),
        Command::Aria(args) => aria_cmd::run(args),
        Command::Bench(args) => bench_cmd::run(args),
        Command::Ground(args) => ground_cmd::run(args),
        Command::Render(args) => render_cmd::run(args),
        Command::Segment(args) => segment_cmd::run(args),
        Command::Eval(args) => eval::run(args),
        Command::Policy(args) => policy_cmd::run(args),
        Command::Train(args) => train::run(args),
        Command::G1(args) => g1_cmd::run(args),
        Command::Voice(args) => voice_cmd::run(args),
    };
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
