//! `gaze2act g1 play` against a robot on DDS (the loopback stand-in, in this process): the file's
//! trajectory reaches `rt/arm_sdk` ramped in and out, and a file the controller refuses (a
//! target far beyond a joint limit) stops the play with a message naming the joint.

use std::process::{Command, Output};
use std::time::Duration;

use anyhow::{Context, Result, ensure};
use gaze2act_dataflow_tests::{binary, repo_root};
use gaze2act_g1_actuator::loopback::LoopbackRobot;

fn play(file: &std::path::Path, domain: u16, extra: &[&str]) -> Result<Output> {
    Command::new(binary("gaze2act")?)
        .args(["g1", "play"])
        .arg(file)
        .args(["--domain", &domain.to_string(), "--iface", "lo"])
        .args(extra)
        .current_dir(repo_root())
        .output()
        .context("running gaze2act g1 play")
}

/// `steps` steps of the left arm at `q` on the shoulder pitch, 0.05 s apart.
fn chunks_file(
    dir: &std::path::Path,
    name: &str,
    q: f32,
    steps: usize,
) -> Result<std::path::PathBuf> {
    let row = format!("[{q}, 0.2, 0, 0.4, 0, 0, 0]");
    let rows = vec![row; steps].join(", ");
    let path = dir.join(name);
    std::fs::write(
        &path,
        format!(r#"[{{"dt": 0.05, "groups": {{"left_arm": [{rows}]}}}}]"#),
    )?;
    Ok(path)
}

#[test]
fn play_ramps_in_follows_the_file_and_ramps_out() -> Result<()> {
    let dir = tempfile::tempdir()?;
    let file = chunks_file(dir.path(), "reach.json", -0.4, 40)?;
    let robot = LoopbackRobot::start(63, 0.1)?;
    std::thread::sleep(Duration::from_millis(500));
    let out = play(&file, 63, &[])?;
    let stderr = String::from_utf8_lossy(&out.stderr);
    ensure!(out.status.success(), "{stderr}");
    std::thread::sleep(Duration::from_millis(100));
    let cmds: Vec<_> = robot.arrivals().into_iter().map(|a| a.cmd).collect();
    ensure!(
        cmds.len() > 300,
        "{} commands arrived\n{stderr}",
        cmds.len()
    );
    ensure!(cmds.iter().all(|c| c.crc == c.compute_crc()), "a bad CRC");
    let weight = |c: &gaze2act_unitree::hg::LowCmd| c.motor_cmd[29].q;
    ensure!(weight(&cmds[0]) < 0.1 && weight(&cmds[cmds.len() - 1]) == 0.0);
    let tracked: Vec<f32> = cmds
        .iter()
        .filter(|c| weight(c) == 1.0)
        .map(|c| c.motor_cmd[15].q)
        .collect();
    ensure!(!tracked.is_empty(), "never at weight 1\n{stderr}");
    ensure!(
        tracked.iter().any(|q| (q + 0.4).abs() < 1e-3),
        "the shoulder never reached -0.4\n{stderr}"
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    // The whole file (40 steps of 0.05 s); refusals before the robot's first lowstate are retried.
    ensure!(stdout.contains("played 2.00 of 2.00 s"), "{stdout}");
    Ok(())
}

#[test]
fn play_stops_on_a_chunk_beyond_the_limits() -> Result<()> {
    let dir = tempfile::tempdir()?;
    // The shoulder pitch goes to -3.0892 at most; -4.5 is far beyond.
    let file = chunks_file(dir.path(), "bad.json", -4.5, 10)?;
    let robot = LoopbackRobot::start(64, 0.1)?;
    std::thread::sleep(Duration::from_millis(500));
    let out = play(&file, 64, &[])?;
    let stderr = String::from_utf8_lossy(&out.stderr);
    ensure!(
        !out.status.success(),
        "a refused file must fail the play\n{stderr}"
    );
    ensure!(stderr.contains("left_shoulder_pitch_joint"), "{stderr}");
    ensure!(
        robot.arrivals().is_empty(),
        "commands were sent for a refused file"
    );
    Ok(())
}

#[test]
fn play_without_a_robot_says_what_is_missing() -> Result<()> {
    let dir = tempfile::tempdir()?;
    let file = chunks_file(dir.path(), "reach.json", 0.0, 5)?;
    let out = play(&file, 65, &["--wait-robot", "1", "--dry-run"])?;
    let stderr = String::from_utf8_lossy(&out.stderr);
    ensure!(!out.status.success());
    ensure!(stderr.contains("rt/lowstate"), "{stderr}");
    Ok(())
}
