//! `gaze2act g1 play`: plays a file of action chunks on the G1 through the actuator's own
//! controller and safety (limits, velocity limit, ramps, watchdog), as an operator tries a
//! trajectory on the robot before a policy drives it.

use std::path::PathBuf;
use std::sync::mpsc;
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use clap::{Args, Subcommand};
use gaze2act_g1_actuator::chunks_file::{self, Timeline};
use gaze2act_g1_actuator::{ActuatorConfig, Command, Link, Update, control_loop};
use gaze2act_g1_control::{ChunkRejected, ControlEvent};

#[derive(Args)]
pub struct G1Args {
    #[command(subcommand)]
    command: G1Command,
}

#[derive(Subcommand)]
enum G1Command {
    /// Play a JSON file of action chunks, back to back, on the robot's arm_sdk and Dex3 topics:
    /// `[{"dt": s, "groups": {"left_arm": [[7 rad]…H], "right_hand": […], …}}, …]`.
    ///
    /// The arms ramp in from where they are, follow the file, then ramp out and go back to the
    /// robot's own controller. A chunk the controller refuses (beyond the limits, unknown
    /// group, …) aborts the play with the reason.
    ///
    /// Examples:
    ///   gaze2act g1 play wave.json --iface eth0
    ///   gaze2act g1 play wave.json --domain 1 --iface lo          # on g1-sim / Unitree's simulator
    ///   gaze2act g1 play wave.json --iface eth0 --dry-run         # read the robot, send nothing
    Play(PlayArgs),
}

#[derive(Args)]
struct PlayArgs {
    /// The chunks file.
    chunks: PathBuf,
    /// The actuator's settings (gains, limits, ramps, watchdog).
    #[arg(long, default_value = "configs/g1-actuator.yml")]
    config: PathBuf,
    /// DDS domain: 0 on the robot, 1 in simulation (default: the config's).
    #[arg(long)]
    domain: Option<u16>,
    /// Network interface on the robot's network, e.g. eth0 (default: the config's).
    #[arg(long)]
    iface: Option<String>,
    /// Command rate in Hz (default: the config's rate_hz).
    #[arg(long)]
    rate: Option<f64>,
    /// Log the commands instead of sending them; the robot's state is still read.
    #[arg(long)]
    dry_run: bool,
    /// How long to wait for the robot's first lowstate before giving up (s). A peer on
    /// CycloneDDS without the settings in crates/unitree/README.md announces itself only
    /// every 8 s on an interface without multicast.
    #[arg(long, default_value_t = 10.0)]
    wait_robot: f64,
}

pub fn run(args: G1Args) -> Result<()> {
    match args.command {
        G1Command::Play(args) => play(args),
    }
}

/// How often the player hands the controller a fresh chunk: well inside the 200 ms watchdog.
const FEED_EVERY: Duration = Duration::from_millis(50);
/// Each fed chunk covers this much of the file ahead.
const LOOKAHEAD_S: f64 = 0.5;

fn play(args: PlayArgs) -> Result<()> {
    let mut config = ActuatorConfig::load(&args.config)?;
    if let Some(d) = args.domain {
        config.dds.domain = d;
    }
    if let Some(i) = args.iface {
        config.dds.network_interface = Some(i);
    }
    if let Some(r) = args.rate {
        config.control.rate_hz = r;
        // Checked like the file's own value.
        gaze2act_g1_control::Controller::new(config.control.clone())
            .with_context(|| format!("--rate {r}"))?;
    }
    config.dry_run |= args.dry_run;
    let chunks = chunks_file::load(&args.chunks)?;
    let timeline = Timeline::new(&chunks).context("chunks with different groups")?;
    let dt = chunks.iter().map(|c| c.dt).fold(f64::INFINITY, f64::min);
    let horizon = ((LOOKAHEAD_S / dt).ceil() as usize).max(2);
    eprintln!(
        "playing {} chunks ({:.2} s) on domain {} ({}){}",
        chunks.len(),
        timeline.duration(),
        config.dds.domain,
        config
            .dds
            .network_interface
            .as_deref()
            .unwrap_or("all interfaces"),
        if config.dry_run { ", dry run" } else { "" }
    );

    let link = Link::open(&config.dds, config.dry_run)?;
    let (commands, inbox) = mpsc::channel();
    let (updates_tx, updates) = mpsc::channel();
    let loop_config = config.clone();
    let control = std::thread::spawn(move || {
        control_loop(&loop_config, link, inbox, |u| {
            let _ = updates_tx.send(u);
        })
    });

    let started = Instant::now();
    // The file's clock starts once the ramp-in is done; until then the first step is fed.
    let mut tracking_since: Option<Instant> = None;
    let mut engaged = false;
    let mut failure: Option<String> = None;
    let mut fed = 0u64;
    loop {
        for update in updates.try_iter() {
            match update {
                Update::Event(event) => {
                    eprintln!("{event}");
                    match event {
                        ControlEvent::Engaged { .. } => engaged = true,
                        ControlEvent::Tracking => tracking_since = Some(Instant::now()),
                        ControlEvent::RampOut { .. } if tracking_since.is_some() || engaged => {
                            failure
                                .get_or_insert_with(|| format!("the controller released: {event}"));
                        }
                        _ => {}
                    }
                }
                // Until the robot's state arrives, keep offering the first chunk.
                Update::Rejected(reason @ ChunkRejected::NoLowState { .. }) if !engaged => {
                    if started.elapsed().as_secs_f64() > args.wait_robot {
                        failure.get_or_insert(format!("{reason} (waited {} s)", args.wait_robot));
                    }
                }
                Update::Rejected(reason) => {
                    failure.get_or_insert(format!("chunk refused: {reason}"));
                }
                Update::DryRun {
                    phase,
                    weight,
                    arm_q,
                } => {
                    eprintln!("dry run: {phase:?} weight {weight:.2} arms {arm_q:.3?}");
                }
                Update::State(_) | Update::Accepted { .. } => {}
            }
        }
        if failure.is_some() {
            break;
        }
        let at = tracking_since.map_or(0.0, |t| t.elapsed().as_secs_f64());
        match timeline.window(at, dt, horizon) {
            Some(chunk) => {
                if commands.send(Command::Chunk(chunk)).is_err() {
                    break;
                }
                fed += 1;
            }
            None => break,
        }
        std::thread::sleep(FEED_EVERY);
    }
    let _ = commands.send(Command::Stop);
    let report = control
        .join()
        .map_err(|_| anyhow::anyhow!("the control thread panicked"))??;
    for update in updates.try_iter() {
        if let Update::Event(event) = update {
            eprintln!("{event}");
        }
    }
    println!(
        "played {:.2} of {:.2} s: {fed} chunks fed, {} accepted, {} refused; {} ticks, {} messages sent, {} send errors, {} lowstates read ({} dropped)",
        tracking_since.map_or(0.0, |t| t.elapsed().as_secs_f64().min(timeline.duration())),
        timeline.duration(),
        report.chunks_accepted,
        report.chunks_rejected,
        report.ticks,
        report.messages_sent,
        report.send_errors,
        report.lowstates,
        report.lowstates_rejected,
    );
    if let Some(reason) = failure {
        bail!("{reason}");
    }
    Ok(())
}
