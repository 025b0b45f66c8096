//! Replay → record round trips through real `dora run` dataflows.
//!
//! The shipped `recordings/demo.mcap` (made by `configs/record-demo.yml` from the MuJoCo scene)
//! is replayed by the `replayer` node into the `recorder` node; the copy must hold the same
//! messages, in the same order, with byte-identical payloads and metadata. dora keeps the order
//! of each output, not across outputs, so messages are paired topic by topic.

use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::{Context, Result};
use arrow::array::Array;
use gaze2act_dataflow_tests::{binary, dora_run, repo_root, yaml_path};
use gaze2act_recording::{RecordedMessage, RecordingReader, parameters_to_json};

fn demo_recording() -> PathBuf {
    repo_root().join("recordings/demo.mcap")
}

fn read(path: &Path) -> Result<(Vec<RecordedMessage>, bool)> {
    let (messages, damage) = RecordingReader::open(path)
        .with_context(|| format!("opening {}", path.display()))?
        .read_all()?;
    Ok((messages, damage.is_none()))
}

/// A dataflow of one replayer (all topics of `input`) feeding one recorder writing `output`.
fn replay_to_record_yaml(
    input: &Path,
    output: &Path,
    topics: &[String],
    speed: f64,
) -> Result<String> {
    let outputs: String = topics.iter().map(|t| format!("      - {t}\n")).collect();
    let inputs: String = topics
        .iter()
        .map(|t| format!("      {t}:\n        source: replayer/{t}\n        queue_size: 1000\n        queue_policy: backpressure\n"))
        .collect();
    Ok(format!(
        "nodes:\n  - id: replayer\n    path: {replayer}\n    outputs:\n{outputs}    env:\n      FILE: {input}\n      SPEED: \"{speed}\"\n      RESTAMP: recorded\n  - id: recorder\n    path: {recorder}\n    inputs:\n{inputs}    env:\n      OUTPUT: {output}\n",
        replayer = yaml_path(&binary("replayer")?),
        recorder = yaml_path(&binary("recorder")?),
        input = yaml_path(input),
        output = yaml_path(output),
    ))
}

/// The messages of each topic, in recorded order.
fn by_topic(
    messages: &[RecordedMessage],
) -> std::collections::BTreeMap<&str, Vec<&RecordedMessage>> {
    let mut map = std::collections::BTreeMap::<&str, Vec<&RecordedMessage>>::new();
    for m in messages {
        map.entry(m.topic.as_str()).or_default().push(m);
    }
    map
}

/// Same topics, same counts, and per topic the same messages in the same order.
fn assert_same_recording(original: &[RecordedMessage], copy: &[RecordedMessage]) {
    let (a, b) = (by_topic(original), by_topic(copy));
    assert_eq!(
        b.keys().collect::<Vec<_>>(),
        a.keys().collect::<Vec<_>>(),
        "topics"
    );
    for (topic, messages) in &a {
        let copied = &b[topic];
        assert_eq!(copied.len(), messages.len(), "`{topic}`: message count");
        for (i, (o, c)) in messages.iter().zip(copied).enumerate() {
            assert_same_message(o, c, i);
        }
    }
}

fn topics_of(messages: &[RecordedMessage]) -> Vec<String> {
    let mut topics: Vec<String> = messages.iter().map(|m| m.topic.clone()).collect();
    topics.sort();
    topics.dedup();
    topics
}

/// Payload buffers byte for byte (not just logical equality), plus the Arrow type and length.
fn assert_same_message(original: &RecordedMessage, copy: &RecordedMessage, index: usize) {
    assert_eq!(copy.topic, original.topic, "message {index}: topic");
    // Compared as their stored JSON: that form is exact and also equates NaN with NaN.
    assert_eq!(
        parameters_to_json(&copy.parameters).expect("parameters serialise"),
        parameters_to_json(&original.parameters).expect("parameters serialise"),
        "message {index} ({}): metadata",
        original.topic
    );
    let (a, b) = (original.array.to_data(), copy.array.to_data());
    assert_eq!(b.data_type(), a.data_type(), "message {index}: data type");
    assert_eq!(b.len(), a.len(), "message {index}: length");
    assert_eq!(b, a, "message {index} ({}): payload", original.topic);
    for (i, (x, y)) in a.buffers().iter().zip(b.buffers()).enumerate() {
        let width = a.data_type().primitive_width().unwrap_or(1);
        let n = a.len() * width;
        if a.data_type().is_primitive() && i == 0 {
            assert_eq!(
                &y.as_slice()[..n],
                &x.as_slice()[..n],
                "message {index}: payload bytes"
            );
        }
    }
}

#[test]
fn demo_replay_records_identical_messages_in_order() -> Result<()> {
    let (original, complete) = read(&demo_recording())?;
    assert!(complete, "the shipped demo recording is complete");
    assert!(
        original.len() > 50,
        "demo recording has {} messages",
        original.len()
    );
    let topics = topics_of(&original);
    for expected in ["ego_image", "gaze", "robot_image", "trigger"] {
        assert!(
            topics.iter().any(|t| t == expected),
            "demo recording lacks `{expected}`: {topics:?}"
        );
    }

    let dir = tempfile::tempdir()?;
    let copy_path = dir.path().join("copy.mcap");
    let yaml = replay_to_record_yaml(&demo_recording(), &copy_path, &topics, 0.0)?;
    dora_run(dir.path(), &yaml, Duration::from_secs(120))?;

    let (copy, complete) = read(&copy_path)?;
    assert!(complete, "the recorder finished its file");
    assert_eq!(copy.len(), original.len(), "message count");
    assert_same_recording(&original, &copy);
    Ok(())
}

/// Lateness of the copy's receive times against the original's, relative to each file's first
/// message, paired topic by topic; sorted.
fn lateness_ms(original: &[RecordedMessage], copy: &[RecordedMessage]) -> Vec<f64> {
    let (o0, c0) = (original[0].log_time_ns as f64, copy[0].log_time_ns as f64);
    let (a, b) = (by_topic(original), by_topic(copy));
    let mut late: Vec<f64> = a
        .iter()
        .flat_map(|(topic, messages)| messages.iter().zip(&b[topic]))
        .map(|(o, c)| ((c.log_time_ns as f64 - c0) - (o.log_time_ns as f64 - o0)) / 1e6)
        .collect();
    late.sort_by(f64::total_cmp);
    late
}

#[test]
fn real_time_replay_keeps_the_recorded_timing() -> Result<()> {
    let (original, _) = read(&demo_recording())?;
    // The first three seconds are enough to see the timing and keep the test short.
    let t0 = original[0].log_time_ns;
    let window: Vec<RecordedMessage> = original
        .into_iter()
        .take_while(|m| m.log_time_ns - t0 < 3_000_000_000)
        .collect();
    let dir = tempfile::tempdir()?;
    let short = dir.path().join("short.mcap");
    write_copy(&window, &short)?;

    let copy_path = dir.path().join("copy.mcap");
    let yaml = replay_to_record_yaml(&short, &copy_path, &topics_of(&window), 1.0)?;
    let run = dora_run(dir.path(), &yaml, Duration::from_secs(60))?;
    let (copy, _) = read(&copy_path)?;
    assert_eq!(copy.len(), window.len());
    let late = lateness_ms(&window, &copy);
    let median = late[late.len() / 2];
    let worst = late[late.len() - 1];
    eprintln!(
        "speed 1.0: {} messages, lateness median {median:.2} ms, worst {worst:.2} ms",
        late.len()
    );
    // Generous bounds: this checks that timing is kept, not how fast a loaded CI machine is.
    assert!(median.abs() < 50.0, "median lateness {median} ms");
    assert!(late[0] > -20.0, "messages arrived early by {} ms", -late[0]);
    assert!(
        run.elapsed >= Duration::from_millis(2_500),
        "replay took only {:?}",
        run.elapsed
    );
    Ok(())
}

fn write_copy(messages: &[RecordedMessage], path: &Path) -> Result<()> {
    let mut writer = gaze2act_recording::RecordingWriter::create(path)?;
    for m in messages {
        writer.write(&m.as_record())?;
    }
    writer.finish()?;
    Ok(())
}

#[test]
fn truncated_recording_replays_its_readable_prefix() -> Result<()> {
    let bytes = std::fs::read(demo_recording())?;
    let dir = tempfile::tempdir()?;
    let cut = dir.path().join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() * 6 / 10])?;
    let (prefix, complete) = read(&cut)?;
    assert!(!complete, "a cut file reports damage");
    assert!(!prefix.is_empty(), "a 60% cut keeps a readable prefix");

    let copy_path = dir.path().join("copy.mcap");
    let yaml = replay_to_record_yaml(&cut, &copy_path, &topics_of(&prefix), 0.0)?;
    let run = dora_run(dir.path(), &yaml, Duration::from_secs(120))?;
    let (copy, _) = read(&copy_path)?;
    assert_eq!(
        copy.len(),
        prefix.len(),
        "replayed exactly the readable prefix"
    );
    assert_same_recording(&prefix, &copy);
    let log = format!("{}{}", run.stdout, run.stderr);
    assert!(
        log.contains("cut.mcap"),
        "the replayer's error names the file:\n{log}"
    );
    Ok(())
}
