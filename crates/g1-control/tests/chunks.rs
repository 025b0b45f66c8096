//! Rejected chunks change nothing: each is refused whole, with an error naming the fault, and the
//! previous target stays in force.

mod common;

use common::*;
use gaze2act_g1_control::{ChunkRejected, Group, Phase, Side};
use gaze2act_messages::ActionChunk;

/// Tracks both arms at 0.2, sends `bad`, and checks the arms stay at 0.2.
fn rejected(bad: &ActionChunk) -> ChunkRejected {
    let mut rig = Rig::new(relaxed(), lowstate(0.0, 0.0));
    rig.engage(&arms_at(0.2));
    rig.run(ms(200));
    let err = rig.chunk(bad).expect_err("rejected");
    for tick in rig.run(ms(100)) {
        assert_eq!(tick.phase, Phase::Tracking);
        for side in Side::BOTH {
            for j in 0..7 {
                assert!(
                    (arm_q(&tick, side, j) - 0.2).abs() < 1e-5,
                    "moved after {err}"
                );
            }
        }
    }
    err
}

#[test]
fn a_nan_target_is_rejected_naming_group_step_and_joint() {
    let bad = chunk_with(ARMS, 3, 0.05, |t, g, j| {
        if (t, g, j) == (2, 1, 3) {
            f32::NAN
        } else {
            0.5
        }
    });
    let err = rejected(&bad);
    assert!(matches!(
        err,
        ChunkRejected::NonFinite {
            group: Group::RightArm,
            step: 2,
            joint: "right_elbow_joint",
            ..
        }
    ));
    assert!(
        err.to_string()
            .contains("right_arm step 2 right_elbow_joint"),
        "{err}"
    );
}

#[test]
fn a_group_of_the_wrong_dim_is_rejected() {
    let bad = chunk_with(&[("left_arm", 6), ("right_arm", 7)], 1, 0.05, |_, _, _| 0.5);
    assert_eq!(
        rejected(&bad),
        ChunkRejected::WrongDim {
            group: Group::LeftArm,
            dim: 6
        }
    );
}

#[test]
fn an_unknown_group_is_rejected() {
    let bad = chunk_with(&[("left_arm", 7), ("waist", 7)], 1, 0.05, |_, _, _| 0.5);
    let err = rejected(&bad);
    assert_eq!(
        err,
        ChunkRejected::UnknownGroup {
            name: "waist".into()
        }
    );
    assert!(err.to_string().contains("`waist`"));
}

#[test]
fn a_duplicate_group_is_rejected() {
    let bad = chunk_with(&[("left_arm", 7), ("left_arm", 7)], 1, 0.05, |_, _, _| 0.5);
    assert_eq!(
        rejected(&bad),
        ChunkRejected::DuplicateGroup {
            group: Group::LeftArm
        }
    );
}

#[test]
fn a_target_far_outside_a_limit_is_rejected_whole() {
    // Step 0 is fine; step 1 puts the left elbow 0.6 rad past its upper limit 2.0944.
    let bad = chunk_with(ARMS, 2, 0.05, |t, g, j| {
        if (t, g, j) == (1, 0, 3) {
            2.0944 + 0.6
        } else {
            0.5
        }
    });
    let err = rejected(&bad);
    let ChunkRejected::BeyondLimit {
        group,
        step,
        joint,
        upper,
        ..
    } = err
    else {
        panic!("expected BeyondLimit, got {err:?}");
    };
    assert_eq!(
        (group, step, joint, upper),
        (Group::LeftArm, 1, "left_elbow_joint", 2.0944)
    );
    // Hands are checked against their own limits (the left thumb_2 is [0, 1.7453]).
    let bad_hand = chunk_with(&[("left_hand", 7)], 1, 0.05, |_, _, j| {
        if j == 2 { -0.6 } else { 0.0 }
    });
    let err = rejected(&bad_hand);
    assert!(
        matches!(
            err,
            ChunkRejected::BeyondLimit {
                group: Group::LeftHand,
                joint: "left_hand_thumb_2_joint",
                ..
            }
        ),
        "{err:?}"
    );
}

#[test]
fn a_bad_dt_is_rejected() {
    for dt in [0.0, -0.05, 1.5, f64::NAN, f64::INFINITY] {
        let bad = chunk_with(ARMS, 2, dt, |_, _, _| 0.5);
        assert!(
            matches!(rejected(&bad), ChunkRejected::BadDt { .. }),
            "dt {dt}"
        );
    }
}

#[test]
fn a_malformed_chunk_is_rejected() {
    let mut short = arms_at(0.5);
    short.values.pop();
    assert_eq!(
        rejected(&short),
        ChunkRejected::Shape {
            found: 13,
            horizon: 1,
            dim: 14
        }
    );
    let mut empty = arms_at(0.5);
    empty.horizon = 0;
    empty.values.clear();
    assert!(matches!(rejected(&empty), ChunkRejected::Empty { .. }));
}

#[test]
fn a_rejected_chunk_does_not_engage() {
    let mut rig = Rig::new(relaxed(), lowstate(0.0, 0.0));
    let bad = chunk_with(ARMS, 1, 0.05, |_, _, _| f32::INFINITY);
    assert!(rig.chunk(&bad).is_err());
    assert_eq!(rig.ctl.phase(), Phase::Idle);
    assert!(rig.tick().arm_sdk.is_none());
}
