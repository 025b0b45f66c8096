//! The node's loop over real DDS over loopback (on its own domain, so that tests running in
//! parallel never see each other; Unitree's simulator uses 1), without
//! dora: a Rust `rt/arm_sdk` publisher moves the left elbow, and `rt/lowstate` arrives at
//! ≈500 Hz with valid CRCs.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

use g1_sim::{ARM_SDK_WEIGHT_MOTOR, G1SimConfig, run_loop};
use gaze2act_unitree::dds::{Channels, topics};
use gaze2act_unitree::hg::{LowCmd, LowState, MotorCmd};

const LEFT_ELBOW: usize = 18;
/// No other test uses this domain.
const DOMAIN: u16 = 44;
/// Tells this test's robot apart from any other `rt/lowstate` on the domain.
const MODE_MACHINE: u8 = 77;

#[test]
fn lowstate_at_500_hz_and_arm_sdk_moves_the_elbow() {
    let config = G1SimConfig {
        domain: DOMAIN,
        mode_machine: MODE_MACHINE,
        ..G1SimConfig::default()
    };
    let default_elbow = config.posture()[LEFT_ELBOW];
    let target = 1.5f32;

    let stop = Arc::new(AtomicBool::new(false));
    let robot_states = Arc::new(AtomicU64::new(0));
    let robot = {
        let (stop, robot_states, config) = (stop.clone(), robot_states.clone(), config.clone());
        std::thread::spawn(move || {
            run_loop(
                &config,
                || stop.load(Ordering::Relaxed),
                |state| {
                    assert_eq!(state.state.positions.len(), 28);
                    robot_states.fetch_add(1, Ordering::Relaxed);
                    Ok(())
                },
            )
        })
    };

    let dds = Channels::new(DOMAIN, Some("lo")).expect("a participant on lo");
    let arm = dds
        .publisher::<LowCmd>(topics::ARM_SDK)
        .expect("arm_sdk writer");
    let mut lowstate = dds
        .subscriber::<LowState>(topics::LOW_STATE)
        .expect("lowstate reader");

    // Discovery: the first lowstate.
    let mut states: Vec<(Instant, LowState)> = Vec::new();
    let start = Instant::now();
    while states.is_empty() && start.elapsed() < Duration::from_secs(20) {
        assert!(!robot.is_finished(), "the loop ended early");
        for s in lowstate.take() {
            let s = s.expect("lowstate decodes");
            if s.mode_machine == MODE_MACHINE {
                states.push((Instant::now(), s));
            }
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    assert!(!states.is_empty(), "no rt/lowstate from g1-sim within 20 s");

    // 3 s of arm_sdk at 250 Hz, the elbow to `target` with weight 1, reading lowstate meanwhile.
    let measure_from = Instant::now();
    let mut cmd = LowCmd {
        mode_machine: MODE_MACHINE,
        ..LowCmd::default()
    };
    let posture = config.posture();
    for (i, m) in cmd.motor_cmd[12..29].iter_mut().enumerate() {
        *m = MotorCmd {
            mode: 1,
            q: posture[12 + i] as f32,
            kp: 80.0,
            kd: 3.0,
            ..MotorCmd::default()
        };
    }
    cmd.motor_cmd[LEFT_ELBOW].q = target;
    cmd.motor_cmd[ARM_SDK_WEIGHT_MOTOR].q = 1.0;
    cmd.seal();
    let mut first_measured = None;
    let mut next_command = measure_from;
    while measure_from.elapsed() < Duration::from_secs(3) {
        if Instant::now() >= next_command {
            arm.write(cmd.clone()).expect("write");
            next_command += Duration::from_millis(4);
        }
        // Read often: the reader keeps only the latest 8 samples (16 ms of lowstate).
        for s in lowstate.take() {
            let s = s.expect("lowstate decodes");
            if s.mode_machine == MODE_MACHINE {
                first_measured.get_or_insert(states.len());
                states.push((Instant::now(), s));
            }
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    let measured = &states[first_measured.expect("lowstate during the commands")..];
    stop.store(true, Ordering::Relaxed);
    let stats = robot
        .join()
        .expect("the loop does not panic")
        .expect("the loop runs");

    // Rate from the robot's own tick (ms since its start) over the samples received.
    let (first, last) = (&measured[0].1, &measured[measured.len() - 1].1);
    let span_s = f64::from(last.tick - first.tick) * 1e-3;
    let rate = (measured.len() - 1) as f64 / span_s;
    eprintln!(
        "received {} lowstates over {span_s:.3} s: {rate:.1} Hz; loop: {stats:?}",
        measured.len()
    );
    // What arrives: ≈500 Hz less what best-effort DDS drops on a loaded machine (debug builds
    // on 2 shared cores: 435–500 Hz measured).
    assert!(
        (420.0..=560.0).contains(&rate),
        "rt/lowstate at {rate:.1} Hz, expected ≈500"
    );
    assert!(
        measured.iter().all(|(_, s)| s.crc_ok()),
        "a lowstate failed Unitree's CRC"
    );
    assert!(
        measured.windows(2).all(|w| w[0].1.tick <= w[1].1.tick),
        "ticks go backwards"
    );
    let elbow = f64::from(last.motor_state[LEFT_ELBOW].q);
    assert!(
        (elbow - f64::from(target)).abs() < 0.05,
        "left elbow at {elbow}, commanded {target} (default {default_elbow})"
    );
    assert!(
        robot_states.load(Ordering::Relaxed) >= 100,
        "robot_state at 50 Hz"
    );
    // What the loop sent.
    let sent_hz = stats.ticks as f64 / stats.wall_s;
    assert!(
        (450.0..=505.0).contains(&sent_hz),
        "{sent_hz:.1} Hz: {stats:?}"
    );
}
