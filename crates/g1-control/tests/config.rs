//! The shipped config and the validation of hand-written ones.

use std::path::PathBuf;

use gaze2act_g1_control::{ConfigError, ControlConfig, G1_LIMITS};

fn shipped_path() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../configs/g1-actuator.yml")
}

/// The field an `Invalid` error names.
fn invalid_field(yaml: &str) -> String {
    match ControlConfig::from_yaml(yaml, "test") {
        Err(ConfigError::Invalid { field, .. }) => field,
        other => panic!("expected an Invalid error for {yaml:?}, got {other:?}"),
    }
}

#[test]
fn the_shipped_config_is_the_default() {
    let shipped = ControlConfig::load(&shipped_path()).expect("configs/g1-actuator.yml loads");
    assert_eq!(shipped, ControlConfig::default());
    assert_eq!(shipped.limits.len(), G1_LIMITS.len());
    assert_eq!(
        ControlConfig::from_yaml("{}", "empty").expect("all optional"),
        shipped
    );
}

#[test]
fn out_of_range_values_are_errors_naming_their_field() {
    assert_eq!(invalid_field("rate_hz: 0"), "rate_hz");
    assert_eq!(invalid_field("rate_hz: 2500"), "rate_hz");
    assert_eq!(invalid_field("rate_hz: .nan"), "rate_hz");
    assert_eq!(invalid_field("ramp_in_s: -1"), "ramp_in_s");
    assert_eq!(invalid_field("ramp_out_s: 0"), "ramp_out_s");
    assert_eq!(invalid_field("hold_after_ms: 0"), "hold_after_ms");
    assert_eq!(invalid_field("release_after_ms: 150"), "release_after_ms");
    assert_eq!(
        invalid_field("lowstate_timeout_ms: 0"),
        "lowstate_timeout_ms"
    );
    assert_eq!(
        invalid_field("gains: { wrist: { kp: -1, kd: 1 } }"),
        "gains.wrist.kp"
    );
    assert_eq!(
        invalid_field("gains: { hand: { kp: 1, kd: .inf } }"),
        "gains.hand.kd"
    );
    assert_eq!(
        invalid_field("max_velocity: { arm: 0 }"),
        "max_velocity.arm"
    );
    assert_eq!(invalid_field("limit_margin_rad: -0.1"), "limit_margin_rad");
    assert_eq!(
        invalid_field("reject_beyond_rad: .nan"),
        "reject_beyond_rad"
    );
}

#[test]
fn a_limits_table_must_be_complete_ordered_and_known() {
    let mut table = ControlConfig::default();
    table
        .limits
        .insert("left_elbow_joint".into(), [1.0, -1.0].into());
    let err = table.validate().expect_err("lower > upper");
    assert!(err.to_string().contains("limits.left_elbow_joint"), "{err}");

    assert_eq!(
        invalid_field("limits: { left_elbow_joint: [-1.0, 2.0] }"),
        "limits.waist_yaw_joint",
        "a partial table names the first missing joint"
    );
    let mut unknown = ControlConfig::default();
    unknown
        .limits
        .insert("left_knee_joint".into(), [0.0, 1.0].into());
    let err = unknown.validate().expect_err("legs are not commanded");
    assert!(err.to_string().contains("limits.left_knee_joint"), "{err}");
}

#[test]
fn unknown_keys_are_errors() {
    let err = ControlConfig::from_yaml("rate: 250", "test").expect_err("unknown key");
    assert!(matches!(err, ConfigError::Parse { .. }));
    assert!(err.to_string().contains("rate"), "{err}");
    let err = ControlConfig::from_yaml("gains: { shoulder: { kp: 1, kd: 1 } }", "test")
        .expect_err("the key is shoulder_elbow");
    assert!(err.to_string().contains("shoulder"), "{err}");
}

#[test]
fn hand_limits_mirror_left_to_right() {
    // The right Dex3 is the left one mirrored: thumb_0 is symmetric, every other joint's
    // range is negated.
    let limits = ControlConfig::default().validate().expect("valid");
    let left = limits.group(gaze2act_g1_control::Group::LeftHand);
    let right = limits.group(gaze2act_g1_control::Group::RightHand);
    assert_eq!(left[0], right[0]);
    for j in 1..7 {
        assert_eq!(
            (right[j].lower, right[j].upper),
            (-left[j].upper, -left[j].lower),
            "joint {j}"
        );
    }
}
