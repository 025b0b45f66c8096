//! What goes on the wire: arm_sdk `LowCmd_` fields and CRC, Dex3 `HandCmd_` mode bytes.

mod common;

use common::*;
use gaze2act_g1_control::{ControlConfig, ControlEvent, LowStateRejected, Phase, Side};
use gaze2act_unitree::hg::{LowCmd, dex3_mode};

/// Every `LowCmd` of an engage → track → stop → idle cycle.
fn cycle() -> Vec<gaze2act_g1_control::Tick> {
    let config = ControlConfig {
        ramp_in_s: 0.2,
        ramp_out_s: 0.2,
        ..ControlConfig::default()
    };
    let mut rig = Rig::new(config, lowstate(0.1, 0.05));
    rig.hand(Side::Left, 0.3);
    let mut ticks = rig.engage(&chunk_with(ALL, 5, 0.02, |t, _, _| 0.1 + 0.01 * t as f32));
    ticks.extend(rig.run(ms(100)));
    rig.ctl.stop(rig.now);
    ticks.extend(rig.run(ms(300)));
    assert_eq!(rig.ctl.phase(), Phase::Idle);
    ticks
}

fn commands(ticks: &[gaze2act_g1_control::Tick]) -> impl Iterator<Item = &LowCmd> {
    ticks.iter().filter_map(|t| t.arm_sdk.as_ref())
}

#[test]
fn every_low_cmd_carries_a_valid_crc() {
    let ticks = cycle();
    assert!(commands(&ticks).count() > 100);
    for cmd in commands(&ticks) {
        assert_ne!(cmd.crc, 0);
        assert_eq!(cmd.crc, cmd.compute_crc());
    }
}

#[test]
fn low_cmd_copies_the_modes_and_puts_the_weight_in_slot_29() {
    let ticks = cycle();
    let defaults = ControlConfig::default().gains;
    for tick in ticks.iter().filter(|t| t.arm_sdk.is_some()) {
        let cmd = tick.arm_sdk.as_ref().expect("filtered");
        assert_eq!(
            (cmd.mode_pr, cmd.mode_machine),
            (1, 5),
            "copied from the lowstate"
        );
        assert_eq!(cmd.motor_cmd[29].q, tick.weight);
        for (i, m) in cmd.motor_cmd.iter().enumerate() {
            match i {
                0..=11 => assert_eq!(m.mode, 0, "legs are left alone"),
                12..=14 => {
                    assert_eq!(
                        (m.mode, m.kp, m.kd),
                        (1, defaults.waist.kp, defaults.waist.kd)
                    );
                    assert!((m.q - 0.05).abs() < 1e-6, "the waist holds its engage pose");
                }
                15..=28 => {
                    let gains = if (i - 15) % 7 < 4 {
                        defaults.shoulder_elbow
                    } else {
                        defaults.wrist
                    };
                    assert_eq!((m.mode, m.kp, m.kd, m.tau), (1, gains.kp, gains.kd, 0.0));
                }
                _ => {}
            }
        }
        assert_eq!(cmd.motor_cmd[0], Default::default());
    }
}

#[test]
fn dex3_commands_carry_their_motor_ids_and_hand_gains() {
    let ticks = cycle();
    let active: Vec<_> = ticks.iter().filter(|t| t.arm_sdk.is_some()).collect();
    for tick in &active {
        let left = tick.hands[0]
            .as_ref()
            .expect("the left hand has a pose: commanded");
        assert_eq!(left.motor_cmd.len(), 7);
        for (i, m) in left.motor_cmd.iter().enumerate() {
            assert_eq!(m.mode, dex3_mode(i as u8, 0x01, false));
            assert_eq!(m.mode, 0x10 | i as u8);
            assert_eq!((m.dq, m.tau, m.kp, m.kd), (0.0, 0.0, 1.5, 0.2));
        }
        assert!(tick.hands[1].is_none(), "no right hand pose: not commanded");
    }
    let first = active[0].hands[0].as_ref().expect("commanded");
    // thumb_2 ([0, 1.7453]) contains the measured 0.3; middle_1 ([-1.7453, 0]) does not, so it
    // moves towards its limit at max_velocity.hand from the measured pose.
    assert_eq!(
        first.motor_cmd[2].q, 0.3,
        "the hand starts at its measured pose"
    );
    assert!((first.motor_cmd[4].q - (0.3 - 8.0 * 0.004)).abs() < 1e-6);
    let idle = ticks.last().expect("ticks");
    assert_eq!(idle.hands, [None, None], "hands stop after the ramp-out");
}

#[test]
fn a_hand_without_a_pose_is_warned_about_once_and_joins_when_its_pose_arrives() {
    let mut rig = Rig::new(relaxed(), lowstate(0.0, 0.0));
    rig.chunk(&chunk_with(ALL, 1, 0.05, |_, _, _| 0.0))
        .expect("accepted");
    let ticks = rig.run(ms(100));
    let warnings: Vec<_> = ticks
        .iter()
        .flat_map(|t| t.events.iter().copied())
        .filter(|e| e.is_warning())
        .collect();
    assert_eq!(
        warnings,
        [
            ControlEvent::HandNotCommanded { side: Side::Left },
            ControlEvent::HandNotCommanded { side: Side::Right }
        ]
    );
    assert!(ticks.iter().all(|t| t.hands == [None, None]));
    rig.hand(Side::Right, 0.5);
    let joined = rig.tick();
    assert!(
        joined
            .events
            .contains(&ControlEvent::HandEngaged { side: Side::Right })
    );
    let right = joined.hands[1].as_ref().expect("commanded now");
    // From its measured pose (0.5), towards the chunk's 0.0 at most 8 rad/s · 4 ms.
    assert!((right.motor_cmd[3].q - (0.5 - 0.032)).abs() < 1e-5);
    assert!(joined.hands[0].is_none());
}

#[test]
fn a_corrupt_or_non_finite_lowstate_is_refused_and_the_previous_one_kept() {
    let mut rig = Rig::new(relaxed(), lowstate(0.3, 0.0));
    let mut corrupt = lowstate(0.9, 0.0);
    corrupt.crc ^= 1;
    let err = rig.ctl.on_lowstate(&corrupt, ms(1)).expect_err("bad CRC");
    assert!(matches!(err, LowStateRejected::BadCrc { .. }));
    let mut nan = lowstate(0.9, 0.0);
    nan.motor_state[20].q = f32::NAN;
    nan.crc = nan.compute_crc();
    let err = rig.ctl.on_lowstate(&nan, ms(2)).expect_err("NaN");
    assert!(matches!(
        err,
        LowStateRejected::NonFinite {
            motor: 20,
            field: "q",
            ..
        }
    ));
    let state = rig.ctl.robot_state(0).expect("the first lowstate");
    assert_eq!(state.positions[0], 0.3);
    assert!(
        rig.ctl
            .on_hand_pose(Side::Left, [f32::NAN; 7], [0.0; 7], ms(3))
            .is_err()
    );
}
