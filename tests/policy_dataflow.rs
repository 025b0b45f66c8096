//! The `policy` node in a real `dora run`: replayed prompted frames, robot state and targets
//! become action chunks from a checkpoint; when slot 0 is re-triggered onto another object, the
//! very next chunk is computed from the new target, and malformed targets are dropped while
//! the node keeps going.

use std::path::Path;
use std::sync::Arc;
use std::time::Duration;

use anyhow::{Result, ensure};
use arrow::array::{ArrayRef, Float32Array};
use gaze2act_dataflow_tests::{binary, dora_run, yaml_path};
use gaze2act_messages::{
    ActionChunk, Image, JointLayout, Message, Parameter, PixelBox, PixelPoint, RleMask, RobotState,
    Target, TargetStatus, Targets,
};
use gaze2act_policy::config::BackboneConfig;
use gaze2act_policy::messages::observation;
use gaze2act_policy::train::Progress;
use gaze2act_policy::{ActionHeadConfig, GazeInit, InputsConfig, Policy, PolicyConfig};
use gaze2act_recording::{MessageRecord, RecordingReader, RecordingWriter};

const FRAMES: u64 = 10;
/// Frame from which slot 0 points at the second object.
const SWITCH: u64 = 5;
const NOISE_SEED: i64 = 11;
const INSTRUCTION: &str = "hand over the outlined cup";
const W: u32 = 64;
const H: u32 = 48;

/// A policy whose gaze branch matters from the start (random output init), saved as a
/// checkpoint `gaze2act train` would write.
fn write_checkpoint(dir: &Path) -> Result<PolicyConfig> {
    let mut head = ActionHeadConfig::tiny();
    (head.action_dim, head.max_state_dim, head.action_horizon) = (32, 64, 8);
    head.gaze.output_init = GazeInit::Random;
    let config = PolicyConfig {
        action_head: head,
        inputs: InputsConfig {
            backbone: BackboneConfig::Builtin,
            ..InputsConfig::default()
        },
        ..PolicyConfig::default()
    };
    tch::manual_seed(3);
    let policy = Policy::new(config.clone(), tch::Device::Cpu)?;
    policy.save(
        &Progress {
            step: 0,
            loss: None,
        },
        dir,
    )?;
    Ok(config)
}

fn frame(i: u64) -> Image {
    // The same picture every frame: only the targets change what the policy sees.
    let data = (0..W * H * 3).map(|k| (k % 251) as u8).collect();
    Image::from_rgb8(W, H, data, "robot_camera", stamp(i), i)
}

fn stamp(i: u64) -> u64 {
    1_000_000_000 + i * 100_000_000
}

fn state(i: u64) -> RobotState {
    RobotState {
        layout: JointLayout::g1_arms_and_hands(),
        positions: (0..28).map(|j| 0.02 * j as f32).collect(),
        velocities: vec![0.0; 28],
        stamp_ns: stamp(i),
    }
}

/// Slot 0 on the left object before [`SWITCH`], on the right one from it.
fn targets(i: u64) -> Result<Targets> {
    let (x0, x1) = if i < SWITCH { (4, 20) } else { (40, 60) };
    let (y0, y1) = (10, 30);
    let bitmap: Vec<u8> = (0..W * H)
        .map(|k| {
            let (x, y) = (k % W, k / W);
            u8::from((x0..x1).contains(&x) && (y0..y1).contains(&y))
        })
        .collect();
    Ok(Targets {
        targets: vec![Target {
            slot: 0,
            status: TargetStatus::Tracked,
            mask: RleMask::from_bitmap(W, H, &bitmap)?,
            bbox: PixelBox { x0, y0, x1, y1 },
            point: Some(PixelPoint::new((x0 + x1) as f32 / 2.0, 20.0)),
            point_in_mask: true,
            score: 0.9,
            margin: 0.2,
            stamp_ns: stamp(i),
        }],
        stamp_ns: stamp(i),
        frame_seq: Some(i),
        trigger_stamp_ns: None,
    })
}

fn write_input(path: &Path) -> Result<()> {
    let mut writer = RecordingWriter::create(path)?;
    for i in 0..FRAMES {
        let t = stamp(i);
        let mut put = |topic: &str, offset: u64, message: gaze2act_messages::Encoded| {
            writer.write(&MessageRecord {
                topic,
                source: "test",
                log_time_ns: t + offset,
                publish_time_ns: t + offset,
                parameters: &message.parameters,
                array: message.array.as_ref(),
            })
        };
        put("robot_state", 0, state(i).encode()?)?;
        if i == 2 {
            let bad: ArrayRef = Arc::new(Float32Array::from(vec![1.0f32; 3]));
            let params = targets(i)?.encode()?.parameters;
            put(
                "targets",
                1,
                gaze2act_messages::Encoded {
                    array: bad,
                    parameters: params,
                },
            )?;
        }
        put("targets", 2, targets(i)?.encode()?)?;
        put("prompted_image", 3, frame(i).encode()?)?;
    }
    writer.finish()?;
    Ok(())
}

/// The chunk the node must send for frame `i`'s observation.
fn expected(policy: &Policy, i: u64) -> Result<Vec<f32>> {
    let t = targets(i)?;
    let obs = observation(
        &frame(i),
        &state(i),
        Some(&t),
        INSTRUCTION,
        &policy.config.inputs,
    )?;
    tch::manual_seed(NOISE_SEED);
    Ok(policy.predict(&obs, None)?)
}

#[test]
fn chunks_follow_a_retriggered_target_at_once() -> Result<()> {
    let dir = tempfile::tempdir()?;
    let checkpoint = dir.path().join("checkpoint");
    write_checkpoint(&checkpoint)?;
    let input = dir.path().join("input.mcap");
    let output = dir.path().join("output.mcap");
    write_input(&input)?;

    let yaml = format!(
        "nodes:
  - id: replayer
    path: {replayer}
    outputs: [prompted_image, robot_state, targets]
    env:
      FILE: {input}
      LINGER_S: \"2\"
      RESTAMP: recorded   # the checks compare chunk stamps with the recording's
  - id: policy
    path: {policy}
    inputs:
      prompted_image: replayer/prompted_image
      robot_state: replayer/robot_state
      targets: replayer/targets
      tick: dora/timer/millis/20
    outputs: [action_chunk]
    env:
      CHECKPOINT: {checkpoint}
      INSTRUCTION: {INSTRUCTION}
      NOISE_SEED: \"{NOISE_SEED}\"
  - id: recorder
    path: {recorder}
    inputs:
      action_chunk: {{ source: policy/action_chunk, queue_size: 100 }}
    env:
      OUTPUT: {output}
",
        replayer = yaml_path(&binary("replayer")?),
        policy = yaml_path(&binary("policy")?),
        recorder = yaml_path(&binary("recorder")?),
        input = yaml_path(&input),
        checkpoint = yaml_path(&checkpoint),
        output = yaml_path(&output),
    );
    let run = dora_run(dir.path(), &yaml, Duration::from_secs(60))?;
    let log = format!("{}\n{}", run.stdout, run.stderr);
    let (messages, _) = RecordingReader::open(&output)?.read_all()?;
    let chunks: Vec<(ActionChunk, u64)> = messages
        .iter()
        .filter(|m| m.topic == "action_chunk")
        .map(|m| {
            let chunk = ActionChunk::decode("action_chunk", m.array.as_ref(), &m.parameters)?;
            let steered_by = match m.parameters.get("targets_stamp_ns") {
                Some(Parameter::Integer(s)) => *s as u64,
                _ => anyhow::bail!("a chunk without targets_stamp_ns"),
            };
            Ok((chunk, steered_by))
        })
        .collect::<Result<_>>()?;
    ensure!(chunks.len() >= 4, "{} chunks\n{log}", chunks.len());

    let (policy, _) = Policy::load(&checkpoint, tch::Device::Cpu)?;
    let (before, after) = (expected(&policy, 0)?, expected(&policy, SWITCH)?);
    let distance = |a: &[f32], b: &[f32]| {
        a.iter()
            .zip(b)
            .map(|(x, y)| (x - y).abs())
            .fold(0f32, f32::max)
    };
    ensure!(
        distance(&before, &after) > 1e-2,
        "the two targets give the same chunk: the test cannot tell them apart"
    );
    let mut switched = false;
    for (chunk, steered_by) in &chunks {
        ensure!(chunk.horizon == 8 && chunk.layout == JointLayout::g1_arms_and_hands());
        let uses_new = *steered_by >= stamp(SWITCH);
        let want = if uses_new { &after } else { &before };
        let d = distance(&chunk.values, want);
        ensure!(
            d < 1e-3,
            "chunk of frame stamp {} steered by targets {steered_by}: off by {d} from that target's chunk",
            chunk.stamp_ns
        );
        // Once the new target arrived, no chunk goes back to the old one.
        ensure!(
            !switched || uses_new,
            "a chunk after the switch used the old target"
        );
        switched |= uses_new;
        // The chunk of the switch frame itself already follows the new target.
        if chunk.stamp_ns >= stamp(SWITCH) {
            ensure!(
                uses_new,
                "the chunk of frame stamp {} still used the old target",
                chunk.stamp_ns
            );
        }
    }
    ensure!(switched, "no chunk used the re-triggered target\n{log}");
    ensure!(
        log.contains("targets dropped"),
        "the malformed targets were not reported:\n{log}"
    );
    Ok(())
}
