//! Byte-exact against Unitree's own SDK: `fixtures/hg_lowcmd.{cdr,json}` were written by
//! unitree_sdk2py 1.0.3 (cyclonedds 11.0.1) with `fixtures/make_fixtures.py`.

use gaze2act_unitree::CdrError;
use gaze2act_unitree::hg::{
    DEX3_MOTORS, HandCmd, HandState, ImuState, LowCmd, LowState, MOTORS, MotorCmd, MotorState,
    dex3_mode,
};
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

fn f32s(v: &Value) -> Vec<f32> {
    v.as_array()
        .expect("array")
        .iter()
        .map(|x| x.as_f64().expect("number") as f32)
        .collect()
}

fn u32s<const N: usize>(v: &Value) -> [u32; N] {
    let items: Vec<u32> = v
        .as_array()
        .expect("array")
        .iter()
        .map(|x| x.as_u64().expect("integer") as u32)
        .collect();
    items.try_into().expect("length")
}

fn golden_state() -> (LowState, Vec<u8>) {
    let cdr = std::fs::read(fixtures().join("hg_lowstate.cdr")).expect("fixture");
    let j: Value = serde_json::from_str(
        &std::fs::read_to_string(fixtures().join("hg_lowstate.json")).expect("fixture"),
    )
    .expect("fixture JSON");
    let int = |v: &Value| v.as_i64().expect("integer");
    let imu = &j["imu_state"];
    let mut s = LowState {
        version: u32s(&j["version"]),
        mode_pr: int(&j["mode_pr"]) as u8,
        mode_machine: int(&j["mode_machine"]) as u8,
        tick: int(&j["tick"]) as u32,
        imu_state: ImuState {
            quaternion: f32s(&imu["quaternion"]).try_into().expect("4"),
            gyroscope: f32s(&imu["gyroscope"]).try_into().expect("3"),
            accelerometer: f32s(&imu["accelerometer"]).try_into().expect("3"),
            rpy: f32s(&imu["rpy"]).try_into().expect("3"),
            temperature: int(&imu["temperature"]) as i16,
        },
        reserve: u32s(&j["reserve"]),
        crc: int(&j["crc"]) as u32,
        ..LowState::default()
    };
    for (m, v) in s
        .motor_state
        .iter_mut()
        .zip(j["motor_state"].as_array().expect("motors"))
    {
        let num = |k: &str| v[k].as_f64().expect("number") as f32;
        let temps: Vec<i16> = v["temperature"]
            .as_array()
            .expect("temperature")
            .iter()
            .map(|t| int(t) as i16)
            .collect();
        *m = MotorState {
            mode: int(&v["mode"]) as u8,
            q: num("q"),
            dq: num("dq"),
            ddq: num("ddq"),
            tau_est: num("tau_est"),
            temperature: [temps[0], temps[1]],
            vol: num("vol"),
            sensor: u32s(&v["sensor"]),
            motorstate: int(&v["motorstate"]) as u32,
            reserve: u32s(&v["reserve"]),
        };
    }
    for (b, v) in s
        .wireless_remote
        .iter_mut()
        .zip(j["wireless_remote"].as_array().expect("remote"))
    {
        *b = int(v) as u8;
    }
    (s, cdr)
}

#[test]
fn low_state_decodes_and_checks_as_unitrees_sdk_writes_it() {
    let (state, cdr) = golden_state();
    assert_eq!(state.to_cdr(), cdr, "CDR sample differs from cyclonedds'");
    let decoded = LowState::from_cdr(&cdr).expect("decodes");
    assert_eq!(decoded, state);
    assert!(decoded.crc_ok(), "Unitree's CRC is {:#010x}", state.crc);
    let mut corrupt = cdr.clone();
    corrupt[500] ^= 0x40;
    assert!(!LowState::from_cdr(&corrupt).expect("decodes").crc_ok());
    assert!(LowState::from_cdr(&cdr[..2000]).is_err());
}

#[test]
fn dex3_hand_cmd_encodes_as_unitrees_sdk_does() {
    let cdr = std::fs::read(fixtures().join("hg_handcmd.cdr")).expect("fixture");
    let j: Value = serde_json::from_str(
        &std::fs::read_to_string(fixtures().join("hg_handcmd.json")).expect("fixture"),
    )
    .expect("fixture JSON");
    let motor_cmd = j["motor_cmd"]
        .as_array()
        .expect("motors")
        .iter()
        .map(|m| {
            let num = |k: &str| m[k].as_f64().expect("number");
            MotorCmd {
                mode: num("mode") as u8,
                q: num("q") as f32,
                dq: num("dq") as f32,
                tau: num("tau") as f32,
                kp: num("kp") as f32,
                kd: num("kd") as f32,
                reserve: num("reserve") as u32,
            }
        })
        .collect::<Vec<_>>();
    assert_eq!(motor_cmd.len(), DEX3_MOTORS);
    assert_eq!(motor_cmd[3].mode, dex3_mode(3, 1, false));
    let cmd = HandCmd {
        motor_cmd,
        reserve: u32s(&j["reserve"]),
    };
    assert_eq!(cmd.to_cdr(), cdr, "CDR sample differs from cyclonedds'");
    assert_eq!(HandCmd::from_cdr(&cdr).expect("decodes"), cmd);
    assert!(HandCmd::from_cdr(&cdr[..100]).is_err());
    let mut lying = cdr.clone();
    lying[4] = 200; // a motor count the sample cannot hold
    assert!(HandCmd::from_cdr(&lying).is_err());
    assert_eq!(dex3_mode(6, 1, true), 0x96);
}

#[test]
fn dex3_hand_state_decodes_as_unitrees_sdk_writes_it() {
    let cdr = std::fs::read(fixtures().join("hg_handstate.cdr")).expect("fixture");
    let j: Value = serde_json::from_str(
        &std::fs::read_to_string(fixtures().join("hg_handstate.json")).expect("fixture"),
    )
    .expect("fixture JSON");
    let state = HandState::from_cdr(&cdr).expect("decodes");
    let motors = j["motor_state"].as_array().expect("motors");
    assert_eq!(state.motor_state.len(), motors.len());
    for (m, want) in state.motor_state.iter().zip(motors) {
        let num = |k: &str| want[k].as_f64().expect("number") as f32;
        assert_eq!(m.mode, num("mode") as u8);
        assert_eq!(
            (m.q, m.dq, m.tau_est, m.vol),
            (num("q"), num("dq"), num("tau_est"), num("vol"))
        );
        assert_eq!(m.motorstate, num("motorstate") as u32);
        assert_eq!(
            m.temperature[1] as f32,
            want["temperature"][1].as_f64().expect("t") as f32
        );
    }
    let pads = j["press_sensor_state"].as_array().expect("pads");
    assert_eq!(state.press_sensor_state.len(), pads.len());
    assert_eq!(
        state.press_sensor_state[6].pressure.to_vec(),
        f32s(&pads[6]["pressure"])
    );
    assert_eq!(state.press_sensor_state[6].lost, 6);
    assert_eq!(state.imu_state.temperature, 31);
    let num = |k: &str| j[k].as_f64().expect("number") as f32;
    assert_eq!(
        (state.power_v, state.power_a, state.system_v, state.device_v),
        (
            num("power_v"),
            num("power_a"),
            num("system_v"),
            num("device_v")
        )
    );
    assert_eq!((state.error, state.reserve), ([0, 2], [7, 9]));
    // What we write is what cyclonedds writes.
    assert_eq!(state.to_cdr(), cdr, "CDR sample differs from cyclonedds'");
    assert!(HandState::from_cdr(&cdr[..600]).is_err());
    let mut lying = cdr.clone();
    lying[4] = 9; // more motors than the sample holds
    assert!(HandState::from_cdr(&lying).is_err());
}
