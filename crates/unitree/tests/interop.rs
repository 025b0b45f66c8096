//! Live against Unitree's own Python SDK (`peers/unitree_peer.py` on unitree_sdk2py and
//! CycloneDDS) on domain 1 over loopback, as Unitree's simulator runs: our `rt/arm_sdk` and
//! Dex3 commands reach it and pass Unitree's CRC code, and the `rt/lowstate` it publishes
//! reaches us and passes ours. The SDK comes from `scripts/setup.sh`
//! (`$GAZE2ACT_DEPS/python-unitree`). It runs with the same-host CycloneDDS settings
//! (`CYCLONEDDS_SAME_HOST`, as the README tells users), so that it is found within a second
//! even where `lo` has no multicast (`discovery.rs` tests that, and the SDK's own settings).

use std::time::{Duration, Instant};

use gaze2act_unitree::dds::{CYCLONEDDS_SAME_HOST, Channels, SIM_DOMAIN, topics};
use gaze2act_unitree::hg::{DEX3_MOTORS, HandCmd, LowCmd, LowState, MotorCmd, dex3_mode};
use serde_json::Value;

mod support;

/// An arm_sdk command as the actuator sends one: arms at `q`, weight `w`.
fn arm_command(q: f32, weight: f32, mode_machine: u8, marker: u32) -> LowCmd {
    let mut cmd = LowCmd {
        mode_machine,
        ..LowCmd::default()
    };
    for m in &mut cmd.motor_cmd[15..29] {
        *m = MotorCmd {
            mode: 1,
            q,
            kp: 80.0,
            kd: 3.0,
            ..MotorCmd::default()
        };
    }
    cmd.motor_cmd[29].q = weight;
    cmd.reserve[0] = marker;
    cmd.seal();
    cmd
}

#[test]
fn unitrees_sdk_reads_our_commands_and_we_read_its_state() {
    let (peer, _) = support::start_unitree_peer(SIM_DOMAIN, "lo", 30, Some(CYCLONEDDS_SAME_HOST));
    let dds = Channels::new(SIM_DOMAIN, Some("lo")).expect("a participant on lo");
    let arm = dds
        .publisher::<LowCmd>(topics::ARM_SDK)
        .expect("arm_sdk writer");
    let hand = dds
        .publisher::<HandCmd>(topics::DEX3_LEFT_CMD)
        .expect("dex3 writer");
    let mut lowstate = dds
        .subscriber::<LowState>(topics::LOW_STATE)
        .expect("lowstate reader");

    // Discovery: wait for the peer's lowstate and for it to match our writers.
    let start = Instant::now();
    let mut states: Vec<LowState> = Vec::new();
    while (states.is_empty() || arm.matched_readers() == 0 || hand.matched_readers() == 0)
        && start.elapsed() < Duration::from_secs(20)
    {
        for s in lowstate.take() {
            states.push(s.expect("the SDK's lowstate decodes"));
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    assert!(
        !states.is_empty(),
        "no rt/lowstate from Unitree's SDK within 20 s"
    );
    assert!(
        arm.matched_readers() > 0,
        "the SDK's rt/arm_sdk reader never matched ours"
    );
    let mode_machine = states[0].mode_machine;
    assert_eq!(mode_machine, 5);

    // 300 commands at 250 Hz with a rising weight, 5 deliberately corrupted, then the last.
    let sent = 300;
    for i in 0..sent {
        let w = i as f32 / sent as f32;
        arm.write(arm_command(0.001 * i as f32, w, mode_machine, 0))
            .expect("write");
        if i % 60 == 0 {
            let mut bad = arm_command(0.5, w, mode_machine, 0xBAD);
            bad.crc ^= 1;
            arm.write(bad).expect("write");
        }
        if i % 10 == 0 {
            let motor_cmd = (0..DEX3_MOTORS as u8)
                .map(|id| MotorCmd {
                    mode: dex3_mode(id, 1, false),
                    q: 0.1,
                    kp: 1.5,
                    kd: 0.2,
                    ..MotorCmd::default()
                })
                .collect();
            hand.write(HandCmd {
                motor_cmd,
                reserve: [0; 4],
            })
            .expect("write");
        }
        for s in lowstate.take() {
            states.push(s.expect("the SDK's lowstate decodes"));
        }
        std::thread::sleep(Duration::from_millis(4));
    }
    arm.write(arm_command(0.0, 1.0, mode_machine, 0xFFFF))
        .expect("write");

    let (_, report) = peer
        .wait_line(|l| l.starts_with('{'), Duration::from_secs(30))
        .expect("the peer reports");
    let r: Value = serde_json::from_str(&report).expect("JSON report");
    eprintln!(
        "peer: {} arm_sdk commands, {} CRC ok, {} corrupted rejected, {} hand commands, {} lowstates published; we read {}",
        r["arm_sdk"],
        r["crc_ok"],
        r["corrupt_rejected"],
        r["hand"],
        r["lowstate_published"],
        states.len()
    );
    assert_eq!(
        r["finished"], true,
        "the peer never saw the last command: {report}"
    );
    let received = r["arm_sdk"].as_u64().expect("count");
    // Loopback may drop a few at 250 Hz; nearly all must arrive, and every one must pass.
    assert!(
        received >= sent as u64 * 9 / 10,
        "only {received} of {} commands arrived",
        sent + 1
    );
    assert_eq!(
        r["crc_bad"], 0,
        "Unitree's CRC rejected some of our commands: {report}"
    );
    assert_eq!(r["crc_ok"].as_u64(), Some(received));
    assert_eq!(
        r["corrupt_accepted"], 0,
        "the peer accepted a corrupted CRC: {report}"
    );
    assert!(
        r["corrupt_rejected"].as_u64().expect("count") >= 1,
        "{report}"
    );
    assert!(
        r["mode_machine"]
            .as_array()
            .expect("list")
            .iter()
            .all(|m| m == 5)
    );
    let weights: Vec<f64> = r["weights"]
        .as_array()
        .expect("list")
        .iter()
        .filter_map(Value::as_f64)
        .collect();
    assert!(
        weights.windows(2).all(|w| w[0] <= w[1]),
        "weights arrived out of order"
    );
    assert!(r["hand"].as_u64().expect("count") >= 20);
    let modes: Vec<u64> = r["hand_modes"]
        .as_array()
        .expect("list")
        .iter()
        .filter_map(Value::as_u64)
        .collect();
    assert_eq!(
        modes,
        (0..7)
            .map(|id| u64::from(dex3_mode(id, 1, false)))
            .collect::<Vec<_>>()
    );

    // The state it published: Unitree's CRC, its tick counting up, motor i at 0.01 i.
    assert!(
        states.len() > 100,
        "only {} lowstates in {:?}",
        states.len(),
        start.elapsed()
    );
    assert!(
        states.iter().all(LowState::crc_ok),
        "a lowstate failed Unitree's CRC"
    );
    assert!(states.windows(2).all(|w| w[0].tick < w[1].tick));
    let last = states.last().expect("states");
    for (i, m) in last.motor_state.iter().enumerate() {
        assert!((m.q - 0.01 * i as f32).abs() < 1e-6);
    }
}
