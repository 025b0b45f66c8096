//! The built `replayer` binary in dora's testing mode, on recordings written with the library.

use std::path::Path;
use std::process::Command;
use std::sync::Arc;

use arrow::array::{ArrayRef, Float32Array, UInt8Array};
use gaze2act_recording::{MessageRecord, WriterOptions};
use serde_json::{Value, json};

type TestResult = Result<(), Box<dyn std::error::Error>>;

/// 20 gaze messages (every 10 ms) interleaved with 10 frames (every 20 ms).
fn write_recording(path: &Path) -> Result<(), Box<dyn std::error::Error>> {
    // Small chunks, so that a cut file keeps some complete ones.
    let mut writer = WriterOptions::new().chunk_size(256).create(path)?;
    let t0 = 1_700_000_000_000_000_000u64;
    for i in 0..20u64 {
        let gaze: ArrayRef = Arc::new(Float32Array::from(vec![i as f32, 2.0 * i as f32]));
        let params = [("i".to_owned(), dora_node_api::Parameter::Integer(i as i64))].into();
        writer.write(&MessageRecord {
            topic: "gaze",
            source: "aria/gaze",
            log_time_ns: t0 + i * 10_000_000,
            publish_time_ns: t0,
            parameters: &params,
            array: gaze.as_ref(),
        })?;
        if i % 2 == 0 {
            let frame: ArrayRef = Arc::new(UInt8Array::from(vec![i as u8; 12]));
            let params = [(
                "encoding".to_owned(),
                dora_node_api::Parameter::String("rgb8".into()),
            )]
            .into();
            writer.write(&MessageRecord {
                topic: "image",
                source: "cam/image",
                log_time_ns: t0 + i * 10_000_000 + 1,
                publish_time_ns: t0,
                parameters: &params,
                array: frame.as_ref(),
            })?;
        }
    }
    writer.finish()?;
    Ok(())
}

fn replay(
    dir: &Path,
    envs: &[(&str, &str)],
) -> Result<(bool, String, Vec<Value>), Box<dyn std::error::Error>> {
    let input = dir.join("inputs.json");
    std::fs::write(
        &input,
        json!({ "id": "replayer", "events": [] }).to_string(),
    )?;
    let outputs = dir.join("outputs.jsonl");
    let _ = std::fs::remove_file(&outputs);
    let out = Command::new(env!("CARGO_BIN_EXE_replayer"))
        .env("DORA_TEST_WITH_INPUTS", &input)
        .env("DORA_TEST_WRITE_OUTPUTS_TO", &outputs)
        .env("RUST_LOG", "info")
        .envs(envs.iter().copied())
        .output()?;
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    let lines = std::fs::read_to_string(&outputs).unwrap_or_default();
    let values = lines
        .lines()
        .map(serde_json::from_str)
        .collect::<Result<Vec<Value>, _>>()?;
    Ok((out.status.success(), stderr, values))
}

#[test]
fn replays_every_message_in_order_with_renames() -> TestResult {
    let dir = tempfile::tempdir()?;
    let file = dir.path().join("r.mcap");
    write_recording(&file)?;
    let config = dir.path().join("replay.yml");
    std::fs::write(
        &config,
        format!(
            "file: {}\nspeed: 0\nrename: {{ image: robot_image }}\n",
            file.display()
        ),
    )?;
    let (ok, stderr, outputs) = replay(dir.path(), &[("CONFIG", config.to_str().ok_or("path")?)])?;
    assert!(ok, "{stderr}");
    assert_eq!(outputs.len(), 30, "{stderr}");
    let ids: Vec<&str> = outputs.iter().filter_map(|o| o["id"].as_str()).collect();
    assert_eq!(&ids[..3], ["gaze", "robot_image", "gaze"]);
    assert_eq!(outputs[2]["data"], json!([1.0, 2.0]));
    assert!(stderr.contains("replay finished"), "{stderr}");
    Ok(())
}

#[test]
fn real_time_replay_keeps_the_recorded_spacing() -> TestResult {
    let dir = tempfile::tempdir()?;
    let file = dir.path().join("r.mcap");
    write_recording(&file)?;
    let start = std::time::Instant::now();
    let (ok, stderr, outputs) = replay(
        dir.path(),
        &[("FILE", file.to_str().ok_or("path")?), ("TOPICS", "gaze")],
    )?;
    let elapsed = start.elapsed().as_secs_f64();
    assert!(ok, "{stderr}");
    assert_eq!(outputs.len(), 20);
    // 20 messages 10 ms apart: 190 ms of schedule.
    assert!(elapsed >= 0.19, "{elapsed}");
    let times: Vec<f64> = outputs
        .iter()
        .filter_map(|o| o["time_offset_secs"].as_f64())
        .collect();
    let span = times.last().copied().unwrap_or(0.0) - times.first().copied().unwrap_or(0.0);
    // Never faster than the schedule (the node sleeps until each message is due); the upper
    // bound only says it is not grossly late, since other tests load CI's 2 cores meanwhile
    // (0.24 s was seen there). Timing precision itself is `gaze2act bench replay`'s to measure.
    assert!((0.17..0.45).contains(&span), "span {span}");
    Ok(())
}

#[test]
fn truncated_files_replay_their_prefix_and_unknown_topics_fail() -> TestResult {
    let dir = tempfile::tempdir()?;
    let file = dir.path().join("r.mcap");
    write_recording(&file)?;
    let (ok, stderr, _) = replay(
        dir.path(),
        &[("FILE", file.to_str().ok_or("path")?), ("TOPICS", "depth")],
    )?;
    assert!(!ok);
    assert!(
        stderr.contains("depth") && stderr.contains("gaze"),
        "{stderr}"
    );

    let bytes = std::fs::read(&file)?;
    let cut = dir.path().join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() / 3])?;
    let (ok, stderr, outputs) = replay(
        dir.path(),
        &[("FILE", cut.to_str().ok_or("path")?), ("SPEED", "0")],
    )?;
    assert!(ok, "{stderr}");
    assert!(
        stderr.contains("damaged") && stderr.contains("cut.mcap"),
        "{stderr}"
    );
    assert!(
        !outputs.is_empty() && outputs.len() < 30,
        "{}",
        outputs.len()
    );
    assert_eq!(outputs[0]["id"], "gaze");
    Ok(())
}
