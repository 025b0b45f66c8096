//! `gaze2act train` as a user runs it: the shipped simulated ambiguous-target task trains end to
//! end and the trained policy reaches for the gazed twin; a run resumes from its checkpoint; a
//! recorded session becomes demonstrations.

use std::path::Path;
use std::process::Command;
use std::sync::Arc;

use anyhow::{Context, Result, ensure};
use arrow::array::{ArrayRef, Float32Array};
use gaze2act_dataflow_tests::{binary, repo_root};
use gaze2act_messages::{
    Encoded, Image, JointLayout, Message, PixelBox, PixelPoint, RleMask, RobotState, Target,
    TargetStatus, Targets,
};
use gaze2act_recording::{MessageRecord, RecordingWriter};
use serde_json::Value;

fn train(args: &[&str]) -> Result<Value> {
    let out = Command::new(binary("gaze2act")?)
        .arg("train")
        .args(args)
        .current_dir(repo_root())
        .output()
        .context("running gaze2act train")?;
    let stderr = String::from_utf8_lossy(&out.stderr);
    ensure!(out.status.success(), "gaze2act train failed:\n{stderr}");
    serde_json::from_slice(&out.stdout).with_context(|| format!("report JSON; stderr:\n{stderr}"))
}

fn number(report: &Value, path: &str) -> Result<f64> {
    report
        .pointer(path)
        .and_then(Value::as_f64)
        .with_context(|| format!("{path} in {report}"))
}

#[test]
fn the_simulated_ambiguous_task_trains_end_to_end_and_resumes() -> Result<()> {
    let dir = tempfile::tempdir()?;
    let out = dir.path().to_str().context("utf-8 temp path")?;
    let report = train(&["--config", "configs/train-sim-reach.yml", "--out", out])?;
    eprintln!("{report}");
    let (start, end) = (
        number(&report, "/loss_start")?,
        number(&report, "/loss_end")?,
    );
    ensure!(end < start / 3.0, "loss {start} -> {end}");
    // Two identical cups, one instruction: only the gaze says which. A policy that ignored it
    // would be right half the time.
    let success = number(&report, "/eval/success_rate")?;
    ensure!(success >= 0.75, "held-out success {success}: {report}");
    ensure!(number(&report, "/eval/demonstrations")? == 32.0);
    for file in ["weights.safetensors", "policy.yml", "progress.json"] {
        ensure!(dir.path().join("checkpoint").join(file).is_file(), "{file}");
    }

    let steps = number(&report, "/steps")? as u64;
    let more = (steps + 10).to_string();
    let resumed = train(&[
        "--config",
        "configs/train-sim-reach.yml",
        "--out",
        out,
        "--resume",
        "--steps",
        &more,
    ])?;
    ensure!(
        number(&resumed, "/resumed_from")? as u64 == steps,
        "{resumed}"
    );
    ensure!(
        number(&resumed, "/steps")? as u64 == steps + 10,
        "{resumed}"
    );
    Ok(())
}

const W: u32 = 48;
const H: u32 = 40;
const FRAMES: u64 = 40;
const HORIZON: usize = 4;

fn stamp(i: u64) -> u64 {
    5_000_000_000 + i * 100_000_000
}

/// A session: the target moves across the image, the joints follow it; frame 10 has no state
/// near it, and one state message is malformed.
fn write_session(path: &Path) -> Result<()> {
    let mut writer = RecordingWriter::create(path)?;
    for i in 0..FRAMES {
        let t = stamp(i);
        let mut put = |topic: &str, offset: u64, m: Encoded| {
            writer.write(&MessageRecord {
                topic,
                source: "test",
                log_time_ns: t + offset,
                publish_time_ns: t + offset,
                parameters: &m.parameters,
                array: m.array.as_ref(),
            })
        };
        let x0 = 2 + (i as u32 % 30);
        let bbox = PixelBox {
            x0,
            y0: 10,
            x1: x0 + 12,
            y1: 26,
        };
        let bitmap: Vec<u8> = (0..W * H)
            .map(|k| u8::from((bbox.x0..bbox.x1).contains(&(k % W)) && (10..26).contains(&(k / W))))
            .collect();
        let rgb: Vec<u8> = (0..W * H)
            .flat_map(|k| {
                if bitmap[k as usize] == 1 {
                    [200, 40, 40]
                } else {
                    [90, 90, 90]
                }
            })
            .collect();
        if i != 10 {
            let state = RobotState {
                layout: JointLayout::g1_arms_and_hands(),
                positions: (0..28).map(|j| 0.01 * j as f32 + 0.02 * i as f32).collect(),
                velocities: vec![0.0; 28],
                stamp_ns: t,
            };
            put("robot_state", 0, state.encode()?)?;
        }
        if i == 20 {
            let bad: ArrayRef = Arc::new(Float32Array::from(vec![0.0f32; 7]));
            let parameters = RobotState {
                layout: JointLayout::g1_arms_and_hands(),
                positions: vec![0.0; 28],
                velocities: vec![0.0; 28],
                stamp_ns: t,
            }
            .encode()?
            .parameters;
            put(
                "robot_state",
                1,
                Encoded {
                    array: bad,
                    parameters,
                },
            )?;
        }
        let targets = Targets {
            targets: vec![Target {
                slot: 0,
                status: TargetStatus::Tracked,
                mask: RleMask::from_bitmap(W, H, &bitmap)?,
                bbox,
                point: Some(PixelPoint::new(x0 as f32 + 6.0, 18.0)),
                point_in_mask: true,
                score: 0.9,
                margin: 0.3,
                stamp_ns: t,
            }],
            stamp_ns: t,
            frame_seq: Some(i),
            trigger_stamp_ns: None,
        };
        put("targets", 2, targets.encode()?)?;
        let frame = Image::jpeg_from_rgb8(W, H, &rgb, 90, "robot_camera", t, i)?;
        put("prompted_image", 3, frame.encode()?)?;
    }
    writer.finish()?;
    Ok(())
}

#[test]
fn a_recorded_session_becomes_demonstrations() -> Result<()> {
    let dir = tempfile::tempdir()?;
    write_session(&dir.path().join("session.mcap"))?;
    let config = dir.path().join("train.yml");
    std::fs::write(
        &config,
        format!(
            "action_head: {{ preset: tiny, action_dim: 32, max_state_dim: 64, action_horizon: {HORIZON}, max_seq_len: 16 }}
inputs: {{ slots: 1 }}
train: {{ steps: 40, lr: 1.0e-3, batch_size: 8, checkpoint_every: 0 }}
dataset:
  source: recordings
  paths: [session.mcap]
  instruction: follow the red block
  max_skew_ms: 20
"
        ),
    )?;
    let out = dir.path().join("out");
    let report = train(&[
        "--config",
        config.to_str().context("utf-8")?,
        "--out",
        out.to_str().context("utf-8")?,
    ])?;
    eprintln!("{report}");
    // 40 frames: frame 10 has no state, the last 4 have fewer than H later states.
    ensure!(number(&report, "/dataset/frames")? == 40.0, "{report}");
    ensure!(number(&report, "/dataset/no_state")? == 1.0, "{report}");
    ensure!(
        number(&report, "/dataset/no_future")? == HORIZON as f64,
        "{report}"
    );
    ensure!(number(&report, "/dataset/undecodable")? == 1.0, "{report}");
    let demos = number(&report, "/dataset/demonstrations")?;
    ensure!(demos == 35.0, "{report}");
    ensure!(number(&report, "/eval/demonstrations")? == 7.0, "{report}");
    ensure!(
        number(&report, "/train_demonstrations")? == 28.0,
        "{report}"
    );
    let end = number(&report, "/loss_end")?;
    ensure!(
        end.is_finite() && end < number(&report, "/loss_start")?,
        "{report}"
    );
    ensure!(number(&report, "/eval/chunk_rms_rad")?.is_finite());

    // A state of other joint groups than the policy's is an error that says so.
    std::fs::write(
        &config,
        std::fs::read_to_string(&config)?.replace(
            "inputs: { slots: 1 }",
            "inputs: { slots: 1, joint_groups: [{ name: arm, dim: 7 }] }",
        ),
    )?;
    let failed = Command::new(binary("gaze2act")?)
        .args(["train", "--config"])
        .arg(&config)
        .arg("--out")
        .arg(&out)
        .output()?;
    let stderr = String::from_utf8_lossy(&failed.stderr);
    ensure!(
        !failed.status.success() && stderr.contains("inputs.joint_groups"),
        "{stderr}"
    );
    Ok(())
}
