//! The simulated robot without DDS: its own posture, `rt/arm_sdk` blending, CRC checks,
//! `rt/lowcmd` override and the Dex3 stand-in, on Unitree's G1 MJCF
//! (`../shared/models/unitree_g1/g1_29dof.xml`; CI has it).

use g1_sim::{ARM_SDK_WEIGHT_MOTOR, G1Sim, G1SimConfig, HandSide, dex3_limits};
use gaze2act_sim::G1_MOTORS;
use gaze2act_unitree::hg::{HandCmd, LowCmd, MotorCmd};

const LEFT_ELBOW: usize = 18;

fn load() -> (G1Sim, G1SimConfig) {
    let config = G1SimConfig::default();
    let sim = G1Sim::load(&config).unwrap_or_else(|e| panic!("{e:#}"));
    (sim, config)
}

fn run_for(sim: &mut G1Sim, seconds: f64) {
    let steps = (seconds / sim.timestep()).round() as usize;
    for _ in 0..steps {
        sim.step();
    }
}

/// An arm_sdk command as the actuator sends one: the default arm posture except the left elbow
/// at `elbow`, weight `w`.
fn arm_sdk(config: &G1SimConfig, elbow: f32, w: f32) -> LowCmd {
    let posture = config.posture();
    let mut cmd = LowCmd {
        mode_machine: config.mode_machine,
        ..LowCmd::default()
    };
    for (i, m) in cmd.motor_cmd[12..G1_MOTORS].iter_mut().enumerate() {
        *m = MotorCmd {
            mode: 1,
            q: posture[12 + i] as f32,
            kp: 80.0,
            kd: 3.0,
            ..MotorCmd::default()
        };
    }
    cmd.motor_cmd[LEFT_ELBOW].q = elbow;
    cmd.motor_cmd[ARM_SDK_WEIGHT_MOTOR].q = w;
    cmd.seal();
    cmd
}

fn elbow(sim: &G1Sim) -> f64 {
    sim.physics().joints()[LEFT_ELBOW].q
}

#[test]
fn holds_the_default_posture() {
    let (mut sim, config) = load();
    run_for(&mut sim, 1.0);
    let posture = config.posture();
    let joints = sim.physics().joints();
    for (i, (j, q)) in joints.iter().zip(posture).enumerate() {
        assert!((j.q - q).abs() < 0.05, "motor {i}: {} vs {q}", j.q);
    }
}

#[test]
fn arm_sdk_weight_blends_the_elbow_target() {
    let target = 1.6;
    let mut finals = Vec::new();
    for w in [1.0, 0.0, 0.5] {
        let (mut sim, config) = load();
        run_for(&mut sim, 0.2);
        sim.on_arm_sdk(&arm_sdk(&config, target, w))
            .expect("valid command");
        run_for(&mut sim, 2.0);
        finals.push(elbow(&sim));
    }
    let default = G1SimConfig::default().posture()[LEFT_ELBOW];
    let target = f64::from(target);
    assert!(
        (finals[0] - target).abs() < 0.03,
        "w=1: {} vs {target}",
        finals[0]
    );
    assert!(
        (finals[1] - default).abs() < 0.03,
        "w=0: {} vs {default}",
        finals[1]
    );
    assert!(
        default + 0.1 < finals[2] && finals[2] < target - 0.1,
        "w=0.5: {} not between {default} and {target}",
        finals[2]
    );
}

#[test]
fn corrupt_commands_are_ignored_and_the_last_valid_one_persists() {
    let (mut sim, config) = load();
    sim.on_arm_sdk(&arm_sdk(&config, 1.4, 1.0)).expect("valid");
    run_for(&mut sim, 0.5);
    let mut bad = arm_sdk(&config, -0.8, 1.0);
    bad.crc = bad.crc.wrapping_add(1);
    assert!(sim.on_arm_sdk(&bad).is_err());
    let mut nan = arm_sdk(&config, -0.8, 1.0);
    nan.motor_cmd[20].q = f32::NAN;
    nan.seal();
    assert!(sim.on_arm_sdk(&nan).is_err());
    run_for(&mut sim, 1.5);
    assert!((elbow(&sim) - 1.4).abs() < 0.03, "{}", elbow(&sim));
    let drops = sim.controller().drops();
    assert_eq!((drops.arm_sdk_bad_crc, drops.arm_sdk_non_finite), (1, 1));
}

#[test]
fn lowcmd_overrides_while_it_is_fresh() {
    let (mut sim, config) = load();
    sim.on_arm_sdk(&arm_sdk(&config, 1.4, 1.0)).expect("valid");
    run_for(&mut sim, 0.5);
    // 1 s of lowcmd at 50 Hz: every joint to 0 but the left elbow to 0.2.
    let mut low = LowCmd {
        mode_machine: config.mode_machine,
        ..LowCmd::default()
    };
    for m in &mut low.motor_cmd[..G1_MOTORS] {
        *m = MotorCmd {
            mode: 1,
            kp: 100.0,
            kd: 2.0,
            ..MotorCmd::default()
        };
    }
    low.motor_cmd[LEFT_ELBOW].q = 0.2;
    low.seal();
    for _ in 0..50 {
        sim.on_lowcmd(&low).expect("valid");
        run_for(&mut sim, 0.02);
    }
    assert!((elbow(&sim) - 0.2).abs() < 0.03, "{}", elbow(&sim));
    let knee = sim.physics().joints()[3].q;
    assert!(knee.abs() < 0.05, "lowcmd drives the legs too: knee {knee}");
    // Stale: back to arm_sdk on the arms and the own posture on the legs.
    run_for(&mut sim, 1.5);
    assert!((elbow(&sim) - 1.4).abs() < 0.03, "{}", elbow(&sim));
    assert!((sim.physics().joints()[3].q - 0.3).abs() < 0.05);
}

#[test]
fn hand_stand_in_converges_to_the_clamped_target() {
    let (mut sim, _) = load();
    let cmd = HandCmd {
        motor_cmd: [0.4, 5.0, 1.0, -0.5, -0.7, -3.0, -1.0]
            .iter()
            .map(|&q| MotorCmd {
                q,
                kp: 1.5,
                kd: 0.2,
                ..MotorCmd::default()
            })
            .collect(),
        reserve: [0; 4],
    };
    sim.on_hand_cmd(HandSide::Left, &cmd).expect("valid");
    run_for(&mut sim, 0.5);
    // Thumb 1 clamps to its upper limit (1.0472), index 0 to its lower one (-1.5708).
    let limits = dex3_limits(HandSide::Left);
    let expected = [0.4, limits[1][1], 1.0, -0.5, -0.7, limits[5][0], -1.0];
    let q = sim.hand(HandSide::Left).positions();
    for (a, e) in q.iter().zip(expected) {
        assert!((a - e).abs() < 1e-3, "{q:?} vs {expected:?}");
    }
    let state = sim.robot_state();
    assert_eq!(state.positions.len(), 28);
    assert!((f64::from(state.positions[14 + 1]) - limits[1][1]).abs() < 1e-3);
    assert!(
        state.positions[21..].iter().all(|&v| v == 0.0),
        "right hand untouched"
    );
}

#[test]
fn a_missing_model_or_interface_is_a_clear_error() {
    let config = G1SimConfig {
        g1_model: "/nonexistent/g1_29dof.xml".into(),
        ..G1SimConfig::default()
    };
    let err = format!("{:#}", G1Sim::load(&config).expect_err("no model"));
    assert!(
        err.contains("/nonexistent/g1_29dof.xml")
            && err.contains("g1_model")
            && err.contains("unitree_mujoco"),
        "{err}"
    );
    let config = G1SimConfig {
        network_interface: "nosuchif0".into(),
        ..G1SimConfig::default()
    };
    let err = format!(
        "{:#}",
        g1_sim::run_loop(&config, || true, |_| Ok(())).expect_err("no interface")
    );
    assert!(
        err.contains("nosuchif0") && err.contains("network_interface"),
        "{err}"
    );
}
