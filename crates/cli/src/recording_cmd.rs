//! `gaze2act recording …`: inspect MCAP recordings and dump their frames.

use std::collections::HashSet;
use std::path::PathBuf;

use anyhow::{Context, bail};
use gaze2act_messages::{Image, Message};
use gaze2act_recording::{RecordingError, RecordingReader, summarize};

/// Inspect MCAP recordings made by the `recorder` node.
#[derive(Debug, clap::Args)]
pub struct RecordingArgs {
    #[command(subcommand)]
    pub command: RecordingCommand,
}

/// The `recording` verbs.
#[derive(Debug, clap::Subcommand)]
pub enum RecordingCommand {
    /// Print each topic's message count, rate, duration and data type, the file's duration,
    /// and whether the file is complete or was recovered after a crash.
    #[command(after_help = "Example:\n  gaze2act recording info recordings/handover.mcap")]
    Info {
        /// The MCAP recording.
        file: PathBuf,
    },
    /// Write every image of TOPIC as a PNG `DIR/<seq>.png` (any encoding: rgb8, bgr8, mono8,
    /// jpeg), and print how many were written.
    #[command(
        after_help = "Example:\n  gaze2act recording frames recordings/handover.mcap robot_image out/frames"
    )]
    Frames {
        /// The MCAP recording.
        file: PathBuf,
        /// The image topic (a recorded topic name, not its `/foxglove` mirror).
        topic: String,
        /// Output folder (created if missing).
        dir: PathBuf,
    },
    /// Summarise what the perception stages did in a recorded session: per trigger the
    /// fixation, the chosen target and its match with the ground truth; per slot the tracking;
    /// plus the ego frame with the fixation and the prompted robot frame as PNGs.
    Report(crate::report_cmd::ReportArgs),
}

/// Runs a `recording` subcommand.
pub fn run(args: RecordingArgs) -> anyhow::Result<()> {
    match args.command {
        RecordingCommand::Info { file } => {
            let info = summarize(&file)
                .with_context(|| format!("cannot read recording `{}`", file.display()))?;
            print!("{info}");
            Ok(())
        }
        RecordingCommand::Frames { file, topic, dir } => frames(&file, &topic, &dir),
        RecordingCommand::Report(args) => crate::report_cmd::run(args),
    }
}

fn frames(file: &std::path::Path, topic: &str, dir: &std::path::Path) -> anyhow::Result<()> {
    let info =
        summarize(file).with_context(|| format!("cannot read recording `{}`", file.display()))?;
    let Some(topic_info) = info.topic(topic) else {
        let topics: Vec<&str> = info.topics.iter().map(|t| t.topic.as_str()).collect();
        bail!(
            "`{}` has no topic `{topic}`; it has {topics:?}",
            file.display()
        );
    };
    let total = topic_info.count;
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create `{}`", dir.display()))?;
    let (mut written, mut skipped) = (0u64, 0u64);
    let mut names = HashSet::new();
    for item in RecordingReader::open(file)? {
        let msg = match item {
            Ok(msg) if msg.topic == topic => msg,
            Ok(_) => continue,
            Err(RecordingError::Damaged { offset, reason, .. }) => {
                eprintln!(
                    "warning: {}: reading stopped at byte {offset}: {reason}",
                    file.display()
                );
                break;
            }
            Err(e) => {
                eprintln!("warning: {e}");
                continue;
            }
        };
        let index = written + skipped;
        let rgb = Image::decode(topic, msg.array.as_ref(), &msg.parameters)
            .and_then(|image| image.to_rgb8().map(|rgb| (image.seq, rgb)));
        let (seq, rgb) = match rgb {
            Ok(ok) => ok,
            Err(e) => {
                eprintln!("warning: message {index} skipped: {e}");
                skipped += 1;
                continue;
            }
        };
        // Frame counters repeat in looped replays; keep every frame.
        let mut name = format!("{seq:06}.png");
        if !names.insert(name.clone()) {
            name = format!("{seq:06}-{index}.png");
            names.insert(name.clone());
        }
        let path = dir.join(&name);
        rgb.save(&path)
            .with_context(|| format!("cannot write `{}`", path.display()))?;
        written += 1;
        if written % 50 == 0 {
            eprintln!("{written}/{total} frames");
        }
    }
    println!(
        "wrote {written} frames of `{topic}` to {}{}",
        dir.display(),
        if skipped > 0 {
            format!(" ({skipped} skipped)")
        } else {
            String::new()
        }
    );
    Ok(())
}
