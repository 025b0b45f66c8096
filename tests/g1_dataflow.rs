//! The G1 stages in a real `dora run`: replayed action chunks (standing in for the policy) →
//! `g1-actuator` → Unitree DDS on loopback → `g1-sim` (the G1 in MuJoCo) → `robot_state`,
//! recorded from both. Checked: the simulated arm goes where the chunks say while the actuator
//! holds the weight at 1, then returns to the robot's own posture once the chunks stop (the
//! watchdog ramps out), and the actuator's robot state (read back from `rt/lowstate`) agrees
//! with the simulator's; a malformed chunk is dropped without stopping anything.

use std::path::Path;
use std::sync::Arc;
use std::time::Duration;

use anyhow::{Result, ensure};
use arrow::array::{ArrayRef, Float32Array};
use gaze2act_dataflow_tests::{binary, dora_run, repo_root, yaml_path};
use gaze2act_messages::{ActionChunk, JointLayout, Message, RobotState};
use gaze2act_recording::{MessageRecord, RecordingReader, RecordingWriter};

/// A domain no other test uses (tests run in parallel; DDS domains keep them apart).
const DOMAIN: u16 = 61;
/// Chunks at 20 Hz for this long.
const CHUNK_SECONDS: u64 = 5;
/// The left arm's commanded posture: shoulder pitch, roll, yaw, elbow, wrist roll/pitch/yaw.
const TARGET: [f32; 7] = [-0.6, 0.4, 0.0, 0.2, 0.0, 0.0, 0.0];
/// g1-sim's own posture for the left shoulder pitch (configs/g1-sim.yml).
const OWN_SHOULDER_PITCH: f32 = 0.3;

fn chunk(stamp_ns: u64) -> ActionChunk {
    let horizon = 8;
    ActionChunk {
        layout: JointLayout::new([("left_arm", 7)]),
        horizon,
        values: TARGET.repeat(horizon),
        lower: TARGET.to_vec(),
        upper: TARGET.to_vec(),
        dt: 1.0 / 30.0,
        stamp_ns,
    }
}

fn write_chunks(path: &Path) -> Result<()> {
    let mut writer = RecordingWriter::create(path)?;
    let t0 = 1_000_000_000u64;
    for i in 0..CHUNK_SECONDS * 20 {
        let t = t0 + i * 50_000_000;
        let mut put = |message: gaze2act_messages::Encoded, offset: u64| {
            writer.write(&MessageRecord {
                topic: "action_chunk",
                source: "test",
                log_time_ns: t + offset,
                publish_time_ns: t + offset,
                parameters: &message.parameters,
                array: message.array.as_ref(),
            })
        };
        put(chunk(t).encode()?, 0)?;
        if i == 30 {
            // 3 values where 8 × 7 are declared: dropped, the next chunk keeps the arm going.
            let good = chunk(t).encode()?;
            let bad: ArrayRef = Arc::new(Float32Array::from(vec![0.0f32; 3]));
            put(
                gaze2act_messages::Encoded {
                    array: bad,
                    parameters: good.parameters,
                },
                1,
            )?;
        }
    }
    writer.finish()?;
    Ok(())
}

fn left_shoulder_pitch(s: &RobotState) -> Option<f32> {
    s.layout.range_of("left_arm").map(|r| s.positions[r.start])
}

#[test]
fn the_actuator_drives_the_simulated_g1_over_dds() -> Result<()> {
    let dir = tempfile::tempdir()?;
    let input = dir.path().join("chunks.mcap");
    let output = dir.path().join("output.mcap");
    write_chunks(&input)?;
    let root = repo_root();
    let yaml = format!(
        "nodes:
  - id: replayer
    path: {replayer}
    outputs: [action_chunk]
    env:
      FILE: {input}
      LINGER_S: \"5\"
  - id: g1-actuator
    path: {actuator}
    inputs:
      action_chunk: {{ source: replayer/action_chunk, queue_size: 10 }}
    outputs: [robot_state]
    env:
      CONFIG: {actuator_config}
      DOMAIN: \"{DOMAIN}\"
      NETWORK_INTERFACE: lo
  - id: g1-sim
    path: {sim}
    outputs: [robot_state]
    env:
      CONFIG: {sim_config}
  - id: recorder
    path: {recorder}
    inputs:
      sim_state: {{ source: g1-sim/robot_state, queue_size: 1000, queue_policy: backpressure }}
      actuator_state: {{ source: g1-actuator/robot_state, queue_size: 1000, queue_policy: backpressure }}
    env:
      OUTPUT: {output}
",
        replayer = yaml_path(&binary("replayer")?),
        actuator = yaml_path(&binary("g1-actuator")?),
        sim = yaml_path(&binary("g1-sim")?),
        recorder = yaml_path(&binary("recorder")?),
        input = yaml_path(&input),
        output = yaml_path(&output),
        actuator_config = yaml_path(&root.join("configs/g1-actuator.yml")),
        sim_config = yaml_path(&dir.path().join("g1-sim.yml")),
    );
    // The shipped simulator settings on this test's own domain (its relative g1_model is
    // found through GAZE2ACT_ROOT or the deps folder, as for the demo).
    let sim_config = std::fs::read_to_string(root.join("configs/g1-sim.yml"))?
        .replace("domain: 1 ", &format!("domain: {DOMAIN} "));
    ensure!(
        sim_config.contains(&format!("domain: {DOMAIN}")),
        "configs/g1-sim.yml changed shape"
    );
    std::fs::write(dir.path().join("g1-sim.yml"), sim_config)?;

    let run = dora_run(dir.path(), &yaml, Duration::from_secs(CHUNK_SECONDS + 14))?;
    let log = format!("{}\n{}", run.stdout, run.stderr);
    let (messages, _) = RecordingReader::open(&output)?.read_all()?;
    let states = |topic: &str| -> Result<Vec<RobotState>> {
        messages
            .iter()
            .filter(|m| m.topic == topic)
            .map(|m| Ok(RobotState::decode(topic, m.array.as_ref(), &m.parameters)?))
            .collect()
    };
    let sim = states("sim_state")?;
    let actuator = states("actuator_state")?;
    ensure!(sim.len() > 200, "{} g1-sim states\n{log}", sim.len());
    ensure!(
        actuator.len() > 100,
        "{} actuator states\n{log}",
        actuator.len()
    );

    let pitch: Vec<f32> = sim.iter().filter_map(left_shoulder_pitch).collect();
    let reached = pitch.iter().copied().fold(f32::INFINITY, f32::min);
    ensure!(
        (reached - TARGET[0]).abs() < 0.08,
        "the simulated left shoulder pitch got to {reached}, commanded {}\n{log}",
        TARGET[0]
    );
    let last = *pitch.last().expect("states");
    ensure!(
        (last - OWN_SHOULDER_PITCH).abs() < 0.08,
        "after the chunks stopped the arm is at {last}, not back at the robot's own {OWN_SHOULDER_PITCH}\n{log}"
    );
    // What the actuator read back over DDS is what the simulator had.
    let read_back = actuator
        .iter()
        .filter_map(left_shoulder_pitch)
        .fold(f32::INFINITY, f32::min);
    ensure!(
        (read_back - reached).abs() < 0.05,
        "the actuator's lowstate saw {read_back}, the simulator {reached}"
    );
    ensure!(
        log.contains("action chunk dropped"),
        "the malformed chunk was not reported\n{log}"
    );
    ensure!(log.contains("ramping out"), "no ramp-out was logged\n{log}");
    Ok(())
}
