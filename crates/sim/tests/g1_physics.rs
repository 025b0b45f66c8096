//! [`G1Physics`] on Unitree's G1 MJCF (`../shared/models/unitree_g1/g1_29dof.xml`; CI has it).

use std::path::Path;

use gaze2act_sim::{G1_MOTORS, G1Physics, JointCommand};

fn load() -> G1Physics {
    let path = G1Physics::locate(Path::new("../shared/models/unitree_g1/g1_29dof.xml"), None)
        .unwrap_or_else(|e| {
            panic!("{e}: these tests need Unitree's G1 MJCF (unitree_mujoco, unitree_robots/g1/)")
        });
    G1Physics::load(&path).unwrap_or_else(|e| panic!("cannot load {}: {e}", path.display()))
}

/// A relaxed posture (radians, Unitree motor order) and gains like the robot's own controller.
fn posture_commands() -> [JointCommand; G1_MOTORS] {
    let mut q = [0.0; G1_MOTORS];
    q[3] = 0.3; // left knee
    q[9] = 0.3; // right knee
    q[15] = 0.3; // left shoulder pitch
    q[16] = 0.25; // left shoulder roll
    q[18] = 0.9; // left elbow
    q[22] = 0.3;
    q[23] = -0.25;
    q[25] = 0.9;
    std::array::from_fn(|i| {
        let (kp, kd) = if i < 15 { (150.0, 2.0) } else { (40.0, 1.0) };
        JointCommand {
            q: q[i],
            kp,
            kd,
            ..JointCommand::default()
        }
    })
}

#[test]
fn motors_are_in_unitree_order_with_the_mjcf_torque_limits() {
    let physics = load();
    assert!(
        (physics.timestep() - 0.002).abs() < 1e-12,
        "{}",
        physics.timestep()
    );
    let limits: Vec<f64> = physics.torque_limits().iter().map(|[_, hi]| *hi).collect();
    let leg = [88.0, 88.0, 88.0, 139.0, 50.0, 50.0];
    let arm = [25.0, 25.0, 25.0, 25.0, 25.0, 5.0, 5.0];
    let expected: Vec<f64> = leg
        .iter()
        .chain(&leg)
        .chain(&[88.0, 50.0, 50.0])
        .chain(&arm)
        .chain(&arm)
        .copied()
        .collect();
    assert_eq!(limits, expected);
    // The MJCF's literal numbers, not π/3 and 2π/3.
    #[allow(clippy::approx_constant)]
    let (lower, upper) = (-1.0472, 2.0944);
    let elbow = physics.joint_limits()[18];
    assert!((elbow[0] - lower).abs() < 1e-9 && (elbow[1] - upper).abs() < 1e-9);
}

/// The largest `|q − q_des|` and its motor.
fn worst_error(physics: &G1Physics, commands: &[JointCommand; G1_MOTORS]) -> (f64, usize) {
    let joints = physics.joints();
    (0..G1_MOTORS)
        .map(|i| ((joints[i].q - commands[i].q).abs(), i))
        .fold((0.0, 0), |a, b| if b.0 > a.0 { b } else { a })
}

#[test]
fn pd_holds_a_posture() {
    let mut physics = load();
    let commands = posture_commands();
    physics.set_positions(&commands.map(|c| c.q));
    for _ in 0..500 {
        physics.step(&commands);
    }
    assert!((physics.time() - 1.0).abs() < 1e-9);
    let (error, motor) = worst_error(&physics, &commands);
    eprintln!("held 1 s: worst error {error:.4} rad (motor {motor})");
    // Gravity sags the arms a few hundredths under kp 40 (no gravity compensation, as on the robot).
    assert!(error < 0.05, "motor {motor} is {error:.4} rad off");
    let joints = physics.joints();
    assert!(joints.iter().all(|j| j.dq.abs() < 0.2), "{joints:?}");
}

#[test]
fn pd_reaches_a_posture_from_zero() {
    let mut physics = load();
    let commands = posture_commands();
    for _ in 0..1500 {
        physics.step(&commands);
    }
    let (error, motor) = worst_error(&physics, &commands);
    eprintln!("from zero, 3 s: worst error {error:.4} rad (motor {motor})");
    assert!(error < 0.05, "motor {motor} is {error:.4} rad off");
}

#[test]
fn torques_are_clamped_and_non_finite_commands_keep_the_previous_one() {
    let mut physics = load();
    let mut commands = posture_commands();
    physics.step(&commands);
    // A far target with a huge gain saturates at the elbow's limit.
    commands[18] = JointCommand {
        q: 2.0,
        kp: 1e4,
        ..JointCommand::default()
    };
    physics.step(&commands);
    assert_eq!(physics.joints()[18].tau, 25.0);
    // NaN: the elbow keeps the previous command (still saturating upward) and it is counted.
    commands[18].kd = f64::NAN;
    physics.step(&commands);
    assert_eq!(physics.rejected_commands(), 1);
    assert_eq!(physics.joints()[18].tau, 25.0);
}
