//! Byte-exact against Unitree's own SDK: `fixtures/hg_lowcmd.{cdr,json}` were written by
//! unitree_sdk2py 1.0.3 (cyclonedds 11.0.1) with `fixtures/make_fixtures.py`.

use gaze2act_unitree::CdrError;
use gaze2act_unitree::hg::{LowCmd, MOTORS, MotorCmd};
use serde_json::Value;

fn fixtures() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures")
}

fn golden() -> (LowCmd, Vec<u8>) {
    let cdr = std::fs::read(fixtures().join("hg_lowcmd.cdr")).expect("fixture");
    let json: Value = serde_json::from_str(
        &std::fs::read_to_string(fixtures().join("hg_lowcmd.json")).expect("fixture"),
    )
    .expect("fixture JSON");
    let num = |v: &Value| v.as_f64().expect("number");
    let mut cmd = LowCmd {
        mode_pr: num(&json["mode_pr"]) as u8,
        mode_machine: num(&json["mode_machine"]) as u8,
        crc: num(&json["crc"]) as u32,
        ..LowCmd::default()
    };
    let motors = json["motor_cmd"].as_array().expect("motor_cmd");
    assert_eq!(motors.len(), MOTORS);
    for (m, j) in cmd.motor_cmd.iter_mut().zip(motors) {
        *m = MotorCmd {
            mode: num(&j["mode"]) as u8,
            q: num(&j["q"]) as f32,
            dq: num(&j["dq"]) as f32,
            tau: num(&j["tau"]) as f32,
            kp: num(&j["kp"]) as f32,
            kd: num(&j["kd"]) as f32,
            reserve: num(&j["reserve"]) as u32,
        };
    }
    for (r, j) in cmd
        .reserve
        .iter_mut()
        .zip(json["reserve"].as_array().expect("reserve"))
    {
        *r = num(j) as u32;
    }
    (cmd, cdr)
}

#[test]
fn low_cmd_encodes_as_unitrees_sdk_does() {
    let (cmd, cdr) = golden();
    assert_eq!(cmd.to_cdr(), cdr, "CDR sample differs from cyclonedds'");
    assert_eq!(LowCmd::from_cdr(&cdr).expect("decodes"), cmd);
}

#[test]
fn crc_matches_unitrees_crc_code() {
    let (cmd, _) = golden();
    assert_eq!(
        cmd.compute_crc(),
        cmd.crc,
        "Unitree's CRC is {:#010x}",
        cmd.crc
    );
    let mut changed = cmd.clone();
    changed.motor_cmd[17].kp += 1.0;
    assert_ne!(
        changed.compute_crc(),
        cmd.crc,
        "the CRC must cover the gains"
    );
    changed.seal();
    assert_eq!(changed.crc, changed.compute_crc());
    // The crc field itself is not covered.
    let mut other = cmd.clone();
    other.crc ^= 0xffff;
    assert_eq!(other.compute_crc(), cmd.crc);
}

#[test]
fn truncated_or_foreign_samples_are_named_errors() {
    let (_, cdr) = golden();
    let err = LowCmd::from_cdr(&cdr[..900]).unwrap_err();
    assert!(matches!(err, CdrError::Length { found: 900, .. }), "{err}");
    let mut big_endian = cdr.clone();
    big_endian[1] = 0x00;
    let err = LowCmd::from_cdr(&big_endian).unwrap_err();
    assert!(err.to_string().contains("little-endian"), "{err}");
}
