//! `gaze2act bench g1-stream`: timing of the actuator's command stream over DDS.
//!
//! The real control loop (controller, CRC, rustdds) runs at `--rate` against a loopback robot
//! on this machine (it publishes lowstate at 500 Hz and timestamps every arm_sdk command it
//! receives), tracking a moving left-arm trajectory fed as 30 Hz chunks. Reported: the period
//! error of the loop's wake-ups (send side) and of the arrivals (receive side), median and
//! p99, over the tracking part of the run.

use std::sync::mpsc;
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use clap::Args;
use gaze2act_g1_actuator::loopback::LoopbackRobot;
use gaze2act_g1_actuator::{ActuatorConfig, Command, DdsConfig, Link, control_loop};
use gaze2act_g1_control::PeriodStats;
use gaze2act_messages::{ActionChunk, JointLayout};

#[derive(Args)]
pub struct G1StreamBenchArgs {
    /// Command rate (Hz).
    #[arg(long, default_value_t = 250.0)]
    rate: f64,
    /// Seconds of tracking measured (after a 0.5 s ramp-in).
    #[arg(long, default_value_t = 10.0)]
    seconds: f64,
    /// DDS domain for the run (loopback only); pick one nothing else uses.
    #[arg(long, default_value_t = 77)]
    domain: u16,
}

/// A 0.5 Hz swing of the left shoulder pitch, `horizon` steps of 1/30 s from `t`.
fn swing(t: f64, horizon: usize) -> ActionChunk {
    let dt = 1.0 / 30.0;
    let values: Vec<f32> = (0..horizon)
        .flat_map(|k| {
            let q = 0.3 * (std::f64::consts::PI * (t + k as f64 * dt)).sin() as f32;
            [q, 0.2, 0.0, 0.5, 0.0, 0.0, 0.0]
        })
        .collect();
    ActionChunk {
        layout: JointLayout::new([("left_arm", 7)]),
        horizon,
        values,
        lower: vec![-0.3, 0.2, 0.0, 0.5, 0.0, 0.0, 0.0],
        upper: vec![0.3, 0.2, 0.0, 0.5, 0.0, 0.0, 0.0],
        dt,
        stamp_ns: 0,
    }
}

fn stats_json(s: &PeriodStats) -> String {
    format!(
        "{{\"periods\":{},\"median_us\":{:.2},\"p99_us\":{:.1},\"max_us\":{:.1}}}",
        s.periods, s.median_us, s.p99_us, s.max_us
    )
}

pub fn run(args: G1StreamBenchArgs) -> Result<()> {
    let mut config = ActuatorConfig::from_yaml(
        &format!("rate_hz: {}\nramp_in_s: 0.5\nramp_out_s: 0.5\n", args.rate),
        "--rate",
    )?;
    config.dds = DdsConfig {
        domain: args.domain,
        network_interface: Some("lo".into()),
    };
    let robot = LoopbackRobot::start(args.domain, 0.0).context("loopback robot")?;
    let link = Link::open(&config.dds, false)?;
    let (commands, inbox) = mpsc::channel();
    let loop_config = config.clone();
    let control = std::thread::spawn(move || control_loop(&loop_config, link, inbox, |_| {}));

    // Discovery, then chunks at 30 Hz as a policy would send them.
    std::thread::sleep(Duration::from_millis(1500));
    let start = Instant::now();
    let total = Duration::from_secs_f64(0.5 + args.seconds);
    let mut next = Duration::ZERO;
    while start.elapsed() < total {
        commands
            .send(Command::Chunk(swing(start.elapsed().as_secs_f64(), 16)))
            .context("control loop ended early")?;
        next += Duration::from_secs_f64(1.0 / 30.0);
        std::thread::sleep(next.saturating_sub(start.elapsed()));
    }
    let measured_from = start + Duration::from_millis(500);
    let measured_to = start + total;
    commands.send(Command::Stop).ok();
    let report = control
        .join()
        .map_err(|_| anyhow::anyhow!("the control thread panicked"))??;
    let arrivals: Vec<Duration> = robot
        .arrivals()
        .iter()
        .filter(|a| a.at >= measured_from && a.at <= measured_to)
        .map(|a| a.at - measured_from)
        .collect();
    drop(robot);

    let nominal = Duration::from_secs_f64(1.0 / args.rate);
    // The loop's epoch is unknown here; its wakes are measured in one span of the same length.
    let n = (args.seconds * args.rate) as usize;
    let skip = report
        .wakes
        .len()
        .saturating_sub(n + (0.5 * args.rate) as usize);
    let send_wakes: Vec<Duration> = report.wakes.iter().skip(skip).take(n).copied().collect();
    let (Some(send), Some(receive)) = (
        PeriodStats::from_wakes(&send_wakes, nominal),
        PeriodStats::from_wakes(&arrivals, nominal),
    ) else {
        bail!(
            "too few ticks or arrivals to time ({} arrivals)",
            arrivals.len()
        );
    };
    eprintln!("machine: {}", crate::bench_cmd::machine());
    eprintln!(
        "{} ticks, {} overruns, {} messages sent, {} send errors, {} lowstates read; {} arm_sdk arrivals in the measured {:.1} s (expected {n})",
        report.ticks,
        report.overruns,
        report.messages_sent,
        report.send_errors,
        report.lowstates,
        arrivals.len(),
        args.seconds
    );
    println!(
        "{{\"stage\":\"g1-stream\",\"rate_hz\":{},\"seconds\":{},\"send\":{},\"receive\":{},\"arrivals\":{}}}",
        args.rate,
        args.seconds,
        stats_json(&send),
        stats_json(&receive),
        arrivals.len()
    );
    Ok(())
}
