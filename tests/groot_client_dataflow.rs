//! The `groot-client` node in a real `dora run`: replayed prompted frames and robot state go to
//! the GR00T protocol peer (`gaze2act_groot_client::peer`, in this process) on every timer tick,
//! and its answers come back as `action_chunk` messages; malformed state is dropped and the
//! node keeps going.

use std::net::TcpListener;
use std::path::Path;
use std::sync::Arc;
use std::time::Duration;

use anyhow::{Context, Result, ensure};
use arrow::array::{ArrayRef, Float32Array};
use gaze2act_dataflow_tests::{binary, dora_run, repo_root, yaml_path};
use gaze2act_groot_client::peer::{self, PeerConfig};
use gaze2act_messages::{ActionChunk, JointLayout, Message, Parameter, RobotState};
use gaze2act_recording::{MessageRecord, RecordingReader, RecordingWriter};

const FRAMES: usize = 8;
const RAMP: f32 = 0.02;

/// The joint positions recorded with frame `i`.
fn positions(i: usize) -> Vec<f32> {
    (0..28).map(|j| 0.01 * j as f32 + 0.1 * i as f32).collect()
}

/// The demo's first robot frames as `prompted_image`, each with a robot state of the same
/// stamp, plus one state of the wrong length.
fn write_input(path: &Path) -> Result<()> {
    let (demo, _) = RecordingReader::open(repo_root().join("recordings/demo.mcap"))?.read_all()?;
    let mut writer = RecordingWriter::create(path)?;
    let frames = demo
        .iter()
        .filter(|m| m.topic == "robot_image")
        .take(FRAMES);
    for (i, m) in frames.enumerate() {
        let stamp = match m.parameters.get("stamp_ns") {
            Some(Parameter::Integer(s)) => *s as u64,
            _ => anyhow::bail!("demo frame without stamp_ns"),
        };
        let state = RobotState {
            layout: JointLayout::g1_arms_and_hands(),
            positions: positions(i),
            velocities: vec![0.0; 28],
            stamp_ns: stamp,
        }
        .encode()?;
        writer.write(&MessageRecord {
            topic: "robot_state",
            source: "test/state",
            log_time_ns: m.log_time_ns,
            publish_time_ns: m.log_time_ns,
            parameters: &state.parameters,
            array: state.array.as_ref(),
        })?;
        if i == 2 {
            let bad: ArrayRef = Arc::new(Float32Array::from(vec![0.5f32; 5]));
            writer.write(&MessageRecord {
                topic: "robot_state",
                source: "test/state",
                log_time_ns: m.log_time_ns + 1,
                publish_time_ns: m.log_time_ns + 1,
                parameters: &state.parameters,
                array: bad.as_ref(),
            })?;
        }
        writer.write(&MessageRecord {
            topic: "prompted_image",
            log_time_ns: m.log_time_ns + 2,
            ..m.as_record()
        })?;
    }
    writer.finish()?;
    Ok(())
}

#[test]
fn replayed_frames_and_state_become_action_chunks() -> Result<()> {
    let dir = tempfile::tempdir()?;
    let input = dir.path().join("input.mcap");
    let output = dir.path().join("output.mcap");
    write_input(&input)?;

    let port = TcpListener::bind("127.0.0.1:0")?.local_addr()?.port();
    let mut config = PeerConfig::g1(format!("tcp://127.0.0.1:{port}"));
    config.ramp = RAMP;
    let (ready_tx, ready_rx) = std::sync::mpsc::channel();
    // The peer serves until the process ends (the test's end).
    std::thread::spawn(move || {
        peer::serve(&config, || {
            let _ = ready_tx.send(());
        })
    });
    ready_rx
        .recv_timeout(Duration::from_secs(5))
        .context("peer bound")?;

    let yaml = format!(
        "nodes:
  - id: replayer
    path: {replayer}
    outputs: [prompted_image, robot_state]
    env:
      FILE: {input}
      LINGER_S: \"2\"
  - id: groot-client
    path: {client}
    inputs:
      prompted_image: replayer/prompted_image
      robot_state: replayer/robot_state
      tick: dora/timer/millis/50
    outputs: [action_chunk]
    env:
      PORT: \"{port}\"
      TIMEOUT_MS: \"2000\"
      INSTRUCTION: pick up the gazed cup
  - id: recorder
    path: {recorder}
    inputs:
      action_chunk: {{ source: groot-client/action_chunk, queue_size: 100 }}
    env:
      OUTPUT: {output}
",
        replayer = yaml_path(&binary("replayer")?),
        client = yaml_path(&binary("groot-client")?),
        recorder = yaml_path(&binary("recorder")?),
        input = yaml_path(&input),
        output = yaml_path(&output),
    );
    let run = dora_run(dir.path(), &yaml, Duration::from_secs(60))?;
    let (messages, _) = RecordingReader::open(&output)?.read_all()?;
    let chunks: Vec<ActionChunk> = messages
        .iter()
        .filter(|m| m.topic == "action_chunk")
        .map(|m| ActionChunk::decode("action_chunk", m.array.as_ref(), &m.parameters))
        .collect::<Result<_, _>>()?;
    // One chunk per new frame (ticks between frames ask nothing); the first frames may come
    // before the node is up.
    ensure!(
        (FRAMES - 2..=FRAMES).contains(&chunks.len()),
        "{} chunks for {FRAMES} frames\n{}",
        chunks.len(),
        run.stdout
    );
    for chunk in &chunks {
        ensure!(chunk.horizon == 16 && chunk.layout == JointLayout::g1_arms_and_hands());
        // The peer answers the state sent plus RAMP per step: find which frame's state it was.
        let first = chunk.step(0).context("step 0")?;
        let i = (0..FRAMES)
            .find(|&i| {
                positions(i)
                    .iter()
                    .zip(first)
                    .all(|(a, b)| (a - b).abs() < 1e-5)
            })
            .with_context(|| format!("chunk step 0 is no frame's state: {first:?}"))?;
        let last = chunk.step(15).context("step 15")?;
        for (j, v) in last.iter().enumerate() {
            ensure!(
                (v - (positions(i)[j] + 15.0 * RAMP)).abs() < 1e-5,
                "step 15 joint {j}: {v}"
            );
        }
    }
    let log = format!("{}\n{}", run.stdout, run.stderr);
    ensure!(
        log.contains("robot state dropped"),
        "the malformed state was not reported:\n{log}"
    );
    ensure!(
        run.elapsed < Duration::from_secs(30),
        "the node did not stop with its frames"
    );
    Ok(())
}
