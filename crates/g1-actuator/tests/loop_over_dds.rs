//! The control loop end to end over real DDS on loopback, against a robot stand-in in this
//! process (it publishes `rt/lowstate` at 500 Hz and records what arrives on `rt/arm_sdk`).
//! Each test has its own domain so that tests running in parallel never see each other.

use std::sync::mpsc;
use std::sync::{Arc, Mutex};
use std::thread;
use std::time::{Duration, Instant};

use gaze2act_g1_actuator::loopback::LoopbackRobot;
use gaze2act_g1_actuator::{ActuatorConfig, Command, DdsConfig, Link, Update, control_loop};
use gaze2act_messages::{ActionChunk, JointLayout};
use gaze2act_unitree::hg::LowCmd;

fn config(domain: u16, dry_run: bool) -> ActuatorConfig {
    let mut c = ActuatorConfig::from_yaml(
        "rate_hz: 250\nramp_in_s: 0.3\nramp_out_s: 0.3\nlowstate_timeout_ms: 200\n",
        "test",
    )
    .expect("valid");
    c.dds = DdsConfig {
        domain,
        network_interface: Some("lo".into()),
    };
    c.dry_run = dry_run;
    c
}

fn left_arm_chunk(q: f32) -> ActionChunk {
    ActionChunk {
        layout: JointLayout::new([("left_arm", 7)]),
        horizon: 2,
        values: vec![q; 14],
        lower: vec![q; 7],
        upper: vec![q; 7],
        dt: 0.05,
        stamp_ns: 0,
    }
}

/// Runs the loop on a thread; feeds `chunks_for` of left-arm chunks at 20 Hz, then stops.
fn run(
    config: ActuatorConfig,
    chunks_for: Duration,
) -> (Vec<Update>, gaze2act_g1_actuator::LoopReport) {
    let link = Link::open(&config.dds, config.dry_run).expect("link");
    let (tx, rx) = mpsc::channel();
    let updates = Arc::new(Mutex::new(Vec::new()));
    let sink = updates.clone();
    let handle = thread::spawn(move || {
        control_loop(&config, link, rx, |u| sink.lock().expect("lock").push(u)).expect("runs")
    });
    // Let discovery find the robot's lowstate before the first chunk.
    thread::sleep(Duration::from_millis(1500));
    let start = Instant::now();
    while start.elapsed() < chunks_for {
        tx.send(Command::Chunk(left_arm_chunk(0.5)))
            .expect("loop alive");
        thread::sleep(Duration::from_millis(50));
    }
    tx.send(Command::Stop).expect("loop alive");
    let report = handle.join().expect("loop thread");
    let updates = updates.lock().expect("lock").clone();
    (updates, report)
}

#[test]
fn ramps_in_tracks_and_ramps_out_on_the_robots_arm_sdk() {
    let domain = 41;
    let robot = LoopbackRobot::start(domain, 0.1).expect("robot");
    let (updates, report) = run(config(domain, false), Duration::from_millis(1200));
    thread::sleep(Duration::from_millis(100));
    let cmds: Vec<LowCmd> = robot.arrivals().into_iter().map(|a| a.cmd).collect();
    drop(robot);

    assert!(report.lowstates > 100, "{report:?}");
    assert!(report.chunks_accepted >= 10, "{report:?}");
    assert_eq!(report.chunks_rejected, 0, "{updates:?}");
    assert!(
        cmds.len() > 200,
        "only {} arm_sdk commands arrived",
        cmds.len()
    );
    assert!(
        cmds.iter().all(|c| c.crc == c.compute_crc()),
        "a command's CRC is wrong"
    );
    assert!(
        cmds.iter().all(|c| c.mode_machine == 5),
        "mode_machine not copied from lowstate"
    );
    let weights: Vec<f32> = cmds.iter().map(|c| c.motor_cmd[29].q).collect();
    assert!(
        weights[0] < 0.1,
        "the weight must start near 0: {}",
        weights[0]
    );
    assert!(weights.contains(&1.0), "the weight never reached 1");
    assert_eq!(
        *weights.last().expect("commands"),
        0.0,
        "the last command must release (weight 0)"
    );
    // From the measured 0.1 towards the chunk's 0.5, at weight 1.
    let tracked = cmds
        .iter()
        .filter(|c| c.motor_cmd[29].q == 1.0)
        .map(|c| c.motor_cmd[15].q)
        .fold(0.0f32, f32::max);
    assert!(
        (tracked - 0.5).abs() < 1e-3,
        "left shoulder pitch reached {tracked}, not 0.5"
    );
    assert!(
        cmds[0].motor_cmd[15].q < 0.15,
        "the ramp-in must start at the measured pose"
    );
    assert!(
        updates.iter().any(|u| matches!(u, Update::State(_))),
        "no RobotState"
    );
    let period = Duration::from_millis(4);
    let stats = gaze2act_g1_control::PeriodStats::from_wakes(&report.wakes, period).expect("ticks");
    assert!(
        stats.median_us < 1000.0,
        "median period error {} µs",
        stats.median_us
    );
}

#[test]
fn refuses_to_engage_without_lowstate() {
    // Nobody publishes on this domain.
    let (updates, report) = run(config(42, false), Duration::from_millis(300));
    assert_eq!(report.chunks_accepted, 0);
    assert!(report.chunks_rejected >= 3);
    let reason = updates
        .iter()
        .find_map(|u| match u {
            Update::Rejected(r) => Some(r.to_string()),
            _ => None,
        })
        .expect("a rejection");
    assert!(reason.contains("rt/lowstate"), "{reason}");
    assert_eq!(report.messages_sent, 0);
}

#[test]
fn a_dry_run_reads_the_robot_but_never_writes() {
    let domain = 43;
    let robot = LoopbackRobot::start(domain, 0.1).expect("robot");
    let (updates, report) = run(config(domain, true), Duration::from_millis(800));
    thread::sleep(Duration::from_millis(100));
    assert!(report.chunks_accepted >= 5, "{report:?}");
    assert_eq!(report.messages_sent, 0);
    assert!(robot.arrivals().is_empty(), "a dry run sent commands");
    assert!(updates.iter().any(|u| matches!(u, Update::DryRun { .. })));
}
