//! The state machine: interpolation, limits, ramps, watchdogs, engage conditions.

mod common;

use common::*;
use gaze2act_g1_control::{ChunkRejected, ControlConfig, ControlEvent, Phase, RampOutReason, Side};

const EPS: f32 = 1e-4;

#[test]
fn follows_a_chunk_linearly_between_steps_and_holds_past_its_end() {
    let mut rig = Rig::new(relaxed(), lowstate(0.0, 0.0));
    rig.engage(&arms_at(0.0));
    // Left elbow (joint 3): 0.0, 0.04, 0.08 at 20 ms steps, i.e. 2 rad/s (under the 3 rad/s cap).
    let c = chunk_with(ARMS, 3, 0.02, |t, g, j| {
        if g == 0 && j == 3 {
            0.04 * t as f32
        } else {
            0.0
        }
    });
    rig.chunk(&c).expect("accepted");
    let ticks = rig.run(ms(100));
    // Ticks every 4 ms from receipt: tick k is at 4k ms, so q = 0.002·4k until 40 ms.
    for (k, tick) in ticks.iter().enumerate() {
        let expected = (0.002 * 4.0 * k as f32).min(0.08);
        let q = arm_q(tick, Side::Left, 3);
        assert!(
            (q - expected).abs() < EPS,
            "tick {k}: q {q}, expected {expected}"
        );
        assert_eq!(arm_q(tick, Side::Left, 2), 0.0);
    }
    let last = ticks.last().expect("ticks");
    assert!(
        (arm_q(last, Side::Left, 3) - 0.08).abs() < EPS,
        "held at the last step"
    );
    // The velocity feed-forward while moving: (q − q_prev) / period = 2 rad/s.
    let moving = &ticks[3].arm_sdk.as_ref().expect("cmd").motor_cmd[18];
    assert!((moving.dq - 2.0).abs() < 1e-2, "dq {}", moving.dq);
    assert_eq!(last.arm_sdk.as_ref().expect("cmd").motor_cmd[18].dq, 0.0);
}

#[test]
fn a_far_target_is_spread_over_ticks_at_max_velocity() {
    let mut rig = Rig::new(relaxed(), lowstate(0.0, 0.0));
    rig.engage(&arms_at(0.0));
    rig.chunk(&arms_at(1.0)).expect("accepted");
    let step = 3.0 * 0.004; // max_velocity.arm · period
    let ticks = rig.run(ms(400));
    for (k, tick) in ticks.iter().enumerate() {
        let expected = (step * (k + 1) as f32).min(1.0);
        let q = arm_q(tick, Side::Right, 1);
        assert!(
            (q - expected).abs() < EPS,
            "tick {k}: q {q}, expected {expected}"
        );
    }
    let first = &ticks[0].arm_sdk.as_ref().expect("cmd").motor_cmd[22];
    assert!((first.dq - 3.0).abs() < 1e-3, "dq {}", first.dq);
    // 1.0 / 0.012 = 83.3: the 84th command arrives.
    assert!((arm_q(&ticks[82], Side::Right, 0) - 0.996).abs() < EPS);
    assert_eq!(arm_q(&ticks[83], Side::Right, 0), 1.0);
}

#[test]
fn targets_are_clamped_inside_the_limits_by_the_margin() {
    let mut rig = Rig::new(relaxed(), lowstate(0.0, 0.0));
    rig.engage(&arms_at(0.0));
    // Left elbow [-1.0472, 2.0944]: 0.3 beyond the upper limit (inside reject_beyond_rad),
    // right shoulder roll [-2.2515, 1.5882]: 0.2 beyond the lower one.
    let c = chunk_with(ARMS, 1, 0.05, |_, g, j| match (g, j) {
        (0, 3) => 2.0944 + 0.3,
        (1, 1) => -2.2515 - 0.2,
        _ => 0.0,
    });
    rig.chunk(&c).expect("accepted: within reject_beyond_rad");
    let ticks = rig.run(ms(1200));
    let last = ticks.last().expect("ticks");
    assert!((arm_q(last, Side::Left, 3) - (2.0944 - 0.02)).abs() < EPS);
    assert!((arm_q(last, Side::Right, 1) - (-2.2515 + 0.02)).abs() < EPS);
    for tick in &ticks {
        assert!(arm_q(tick, Side::Left, 3) <= 2.0944 - 0.02 + EPS);
    }
}

#[test]
fn groups_absent_from_a_chunk_hold_their_current_command() {
    let mut rig = Rig::new(relaxed(), lowstate(0.0, 0.0));
    rig.engage(&arms_at(0.2));
    let left_only = chunk_with(&[("left_arm", 7)], 1, 0.05, |_, _, _| 0.4);
    let accepted = rig.chunk(&left_only).expect("accepted");
    assert_eq!(accepted.groups, vec![gaze2act_g1_control::Group::LeftArm]);
    let last = rig.run(ms(200)).pop().expect("ticks");
    assert!((arm_q(&last, Side::Left, 0) - 0.4).abs() < EPS);
    assert!((arm_q(&last, Side::Right, 0) - 0.2).abs() < EPS);
}

#[test]
fn ramp_in_starts_at_the_measured_pose_with_weight_0_and_ends_on_target_with_weight_1() {
    let config = ControlConfig {
        hold_after_ms: 60_000,
        release_after_ms: 120_000,
        ..ControlConfig::default()
    };
    let mut rig = Rig::new(config, lowstate(0.3, 0.1));
    let accepted = rig.chunk(&arms_at(0.5)).expect("accepted");
    assert!(accepted.engaged);
    assert_eq!(accepted.phase, Phase::RampIn);
    let ticks = rig.run(ms(2000));
    let first = &ticks[0];
    assert_eq!(first.weight, 0.0);
    assert_eq!(first.phase, Phase::RampIn);
    assert!(matches!(
        first.events[..],
        [
            ControlEvent::Engaged {
                hands: [false, false]
            },
            ..
        ]
    ));
    assert_eq!(
        arm_q(first, Side::Left, 0),
        0.3,
        "starts at the measured pose"
    );
    let cmd = first.arm_sdk.as_ref().expect("cmd");
    assert_eq!(cmd.motor_cmd[29].q, 0.0);
    for w in ticks.windows(2) {
        assert!(w[1].weight >= w[0].weight, "the weight only rises");
        assert!(w[1].weight < 1.0 && w[1].phase == Phase::RampIn);
    }
    // 2 s after engaging.
    let done = rig.tick();
    assert_eq!(done.weight, 1.0);
    assert_eq!(done.phase, Phase::Tracking);
    assert!(done.events.contains(&ControlEvent::Tracking));
    for side in Side::BOTH {
        for j in 0..7 {
            assert!((arm_q(&done, side, j) - 0.5).abs() < EPS);
        }
    }
    // The waist is held where it was measured.
    let cmd = done.arm_sdk.as_ref().expect("cmd");
    for slot in 12..15 {
        assert!((cmd.motor_cmd[slot].q - 0.1).abs() < EPS);
    }
}

#[test]
fn ramp_out_lowers_the_weight_to_0_holding_the_last_command_then_goes_idle() {
    let config = ControlConfig {
        ramp_in_s: 0.1,
        hold_after_ms: 60_000,
        release_after_ms: 120_000,
        ..ControlConfig::default()
    };
    let mut rig = Rig::new(config, lowstate(0.0, 0.0));
    rig.engage(&arms_at(0.25));
    rig.run(ms(200));
    rig.ctl.stop(rig.now);
    let ticks = rig.run(ms(2000));
    assert!(ticks[0].events.contains(&ControlEvent::RampOut {
        reason: RampOutReason::Stopped
    }));
    assert_eq!(ticks[0].weight, 1.0);
    for w in ticks.windows(2) {
        assert!(w[1].weight <= w[0].weight, "the weight only falls");
        assert!(w[1].weight > 0.0);
        assert_eq!(w[1].phase, Phase::RampOut);
        assert!(
            (arm_q(&w[1], Side::Left, 5) - 0.25).abs() < EPS,
            "holds the last command"
        );
    }
    // After ramp_out_s: one final command with weight 0, then nothing.
    let last = rig.tick();
    assert_eq!(last.weight, 0.0);
    assert_eq!(
        last.arm_sdk.as_ref().expect("final cmd").motor_cmd[29].q,
        0.0
    );
    assert_eq!(last.phase, Phase::Idle);
    assert!(last.events.contains(&ControlEvent::Idle));
    let after = rig.tick();
    assert!(after.arm_sdk.is_none());
    assert_eq!(after.hands, [None, None]);
    assert_eq!(rig.ctl.phase(), Phase::Idle);
}

#[test]
fn an_interrupted_ramp_in_ramps_out_from_its_current_weight() {
    let config = ControlConfig {
        hold_after_ms: 60_000,
        release_after_ms: 120_000,
        ..ControlConfig::default()
    };
    let mut rig = Rig::new(config, lowstate(0.0, 0.0));
    rig.chunk(&arms_at(0.1)).expect("accepted");
    let ramp = rig.run(ms(1000));
    let reached = ramp.last().expect("ticks").weight;
    assert!(
        (reached - 0.5).abs() < 0.01,
        "half-way through a smoothstep: {reached}"
    );
    rig.ctl.stop(rig.now);
    // Falling at the full ramp's rate from 0.5: done in half of ramp_out_s.
    let ticks = rig.run(ms(1000));
    assert!(ticks[0].weight <= reached);
    assert!(ticks.windows(2).all(|w| w[1].weight <= w[0].weight));
    let last = ticks.last().expect("ticks");
    assert_eq!((last.weight, last.phase), (0.0, Phase::Idle));
}

#[test]
fn the_watchdog_holds_after_200_ms_and_releases_after_1_s() {
    let config = ControlConfig {
        ramp_in_s: 0.1,
        ..ControlConfig::default()
    };
    let mut rig = Rig::new(config, lowstate(0.0, 0.0));
    rig.engage(&arms_at(0.0));
    // A chunk that keeps moving the left elbow at 1 rad/s for 2 s.
    let moving = chunk_with(ARMS, 101, 0.02, |t, g, j| {
        if g == 0 && j == 3 {
            0.02 * t as f32
        } else {
            0.0
        }
    });
    rig.chunk(&moving).expect("accepted");
    let before = rig.run(ms(200));
    assert!(before.iter().all(|t| t.phase == Phase::Tracking));
    let frozen = arm_q(before.last().expect("ticks"), Side::Left, 3);
    let hold = rig.tick(); // 200 ms after the chunk
    assert_eq!(hold.phase, Phase::Holding);
    assert!(
        hold.events
            .contains(&ControlEvent::Holding { silent_ms: 200 })
    );
    assert_eq!(hold.weight, 1.0);
    let held = rig.run(ms(300));
    assert!(
        held.iter().all(|t| arm_q(t, Side::Left, 3) == frozen),
        "frozen at the last command"
    );

    // A new chunk resumes tracking.
    let accepted = rig.chunk(&moving).expect("accepted");
    assert_eq!(accepted.phase, Phase::Tracking);
    let resumed = rig.tick();
    assert!(resumed.events.contains(&ControlEvent::Resumed));
    assert_eq!(resumed.phase, Phase::Tracking);

    // Then silence: holding at 200 ms, ramping out at 1 s.
    let quiet = rig.run(ms(996));
    assert!(quiet.iter().all(|t| t.phase != Phase::RampOut));
    assert_eq!(quiet.last().expect("ticks").phase, Phase::Holding);
    let release = rig.tick(); // 1000 ms after the chunk
    assert_eq!(release.phase, Phase::RampOut);
    assert!(release.events.contains(&ControlEvent::RampOut {
        reason: RampOutReason::Watchdog { silent_ms: 1000 }
    }));
    // A chunk while ramping out is refused; the ramp-out completes.
    assert_eq!(rig.chunk(&moving), Err(ChunkRejected::RampingOut));
    let rest = rig.run(ms(2100));
    assert_eq!(rest.last().expect("ticks").phase, Phase::Idle);
}

#[test]
fn refuses_to_engage_without_a_fresh_lowstate() {
    let mut ctl = gaze2act_g1_control::Controller::new(ControlConfig::default()).expect("config");
    let err = ctl
        .on_chunk(&arms_at(0.0), ms(0))
        .expect_err("no lowstate yet");
    assert_eq!(
        err,
        ChunkRejected::NoLowState {
            age_ms: None,
            timeout_ms: 100
        }
    );
    assert!(err.to_string().contains("rt/lowstate"), "{err}");
    assert_eq!(ctl.phase(), Phase::Idle);
    assert!(ctl.tick(ms(1)).arm_sdk.is_none());

    ctl.on_lowstate(&lowstate(0.0, 0.0), ms(1000))
        .expect("valid");
    let err = ctl
        .on_chunk(&arms_at(0.0), ms(1150))
        .expect_err("stale lowstate");
    assert_eq!(
        err,
        ChunkRejected::NoLowState {
            age_ms: Some(150),
            timeout_ms: 100
        }
    );
    let text = err.to_string();
    assert!(
        text.contains("rt/lowstate for 150 ms") && text.contains("network interface"),
        "{text}"
    );
    assert_eq!(ctl.phase(), Phase::Idle);
    assert!(ctl.tick(ms(1151)).arm_sdk.is_none());
    // Fresh enough: engages.
    assert!(
        ctl.on_chunk(&arms_at(0.0), ms(1100))
            .expect("fresh")
            .engaged
    );
}

#[test]
fn a_stale_lowstate_while_active_ramps_out() {
    let mut rig = Rig::new(relaxed(), lowstate(0.0, 0.0));
    rig.engage(&arms_at(0.1));
    rig.publishing = false;
    let ticks = rig.run(ms(200));
    let i = ticks
        .iter()
        .position(|t| t.phase == Phase::RampOut)
        .expect("ramps out");
    // The last lowstate came with the previous tick; the first tick that finds it older than
    // 100 ms ramps out (ticks are 4 ms apart).
    assert!(
        matches!(
            ticks[i].events[..],
            [ControlEvent::RampOut { reason: RampOutReason::LowStateStale { age_ms } }]
                if (101..=104).contains(&age_ms)
        ),
        "{:?}",
        ticks[i].events
    );
    assert!(ticks[..i].iter().all(|t| t.phase == Phase::Tracking));
    let rest = rig.run(ms(2100));
    assert_eq!(rest.last().expect("ticks").phase, Phase::Idle);
}

#[test]
fn robot_state_reports_arms_then_the_hands_with_a_pose() {
    let mut rig = Rig::new(relaxed(), lowstate(0.3, 0.0));
    let state = rig.ctl.robot_state(42).expect("a lowstate arrived");
    let names: Vec<_> = state
        .layout
        .groups
        .iter()
        .map(|g| g.name.as_str())
        .collect();
    assert_eq!(names, ["left_arm", "right_arm"]);
    assert_eq!(state.positions, vec![0.3; 14]);
    assert_eq!(state.velocities[0], 0.01 * 15.0, "motor 15's dq");
    assert_eq!(state.stamp_ns, 42);
    rig.hand(Side::Right, -0.2);
    let state = rig.ctl.robot_state(43).expect("a lowstate arrived");
    let names: Vec<_> = state
        .layout
        .groups
        .iter()
        .map(|g| g.name.as_str())
        .collect();
    assert_eq!(names, ["left_arm", "right_arm", "right_hand"]);
    assert_eq!(state.positions[14..], [-0.2; 7]);
    let fresh = gaze2act_g1_control::Controller::new(ControlConfig::default()).expect("config");
    assert!(fresh.robot_state(0).is_none());
}
