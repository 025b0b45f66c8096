//! The built `recorder` binary in dora's testing mode (`DORA_TEST_WITH_INPUTS`).

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use arrow::array::{Array, Int64Array};
use dora_node_api::Parameter;
use gaze2act_recording::{RecordingReader, summarize};
use serde_json::{Value, json};

type TestResult = Result<(), Box<dyn std::error::Error>>;

/// A counter input every `period_s`, `n` times, then `tail` events.
fn inputs(n: usize, period_s: f64, tail: Vec<Value>) -> Value {
    let mut events: Vec<Value> = (0..n)
        .map(|i| {
            json!({
                "time_offset_secs": 0.05 + i as f64 * period_s,
                "type": "Input",
                "id": "counter",
                "metadata": { "n": { "Integer": i }, "label": { "String": "tick" } },
                "data": [i],
            })
        })
        .collect();
    events.extend(tail);
    json!({
        "id": "recorder",
        "inputs": { "counter": "source/counter", "image": "camera/image" },
        "events": events,
    })
}

fn spawn(dir: &Path, input: &Value) -> std::io::Result<std::process::Child> {
    let input_path = dir.join("inputs.json");
    std::fs::write(&input_path, input.to_string())?;
    Command::new(env!("CARGO_BIN_EXE_recorder"))
        .env("DORA_TEST_WITH_INPUTS", &input_path)
        .env("DORA_TEST_WRITE_OUTPUTS_TO", dir.join("outputs.jsonl"))
        .env("OUTPUT", dir.join("rec.mcap"))
        .env("RUST_LOG", "warn")
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
}

fn counter_values(path: &Path) -> Result<(Vec<i64>, bool), Box<dyn std::error::Error>> {
    let (messages, damage) = RecordingReader::open(path)?.read_all()?;
    let mut values = Vec::new();
    for m in messages.iter().filter(|m| m.topic == "counter") {
        let ints = m
            .array
            .as_any()
            .downcast_ref::<Int64Array>()
            .ok_or("counter payload is not Int64")?;
        assert_eq!(ints.len(), 1);
        // Testing mode gives the node an empty run config, so sources are unknown there.
        assert!(m.source == "source/counter" || m.source.is_empty());
        let n = match m.parameters.get("n") {
            Some(Parameter::Integer(n)) => *n,
            other => return Err(format!("bad parameter n: {other:?}").into()),
        };
        assert_eq!(n, ints.value(0), "parameters belong to their payload");
        values.push(n);
    }
    Ok((values, damage.is_none()))
}

#[test]
fn sigkill_mid_recording_leaves_a_readable_prefix() -> TestResult {
    let dir = tempfile::tempdir()?;
    // 50 Hz for 6 s, killed after 2.5 s.
    let mut child = spawn(dir.path(), &inputs(300, 0.02, vec![]))?;
    let started = Instant::now();
    std::thread::sleep(Duration::from_millis(2500));
    child.kill()?; // SIGKILL
    child.wait()?;
    let killed_after = started.elapsed().as_secs_f64();

    let (values, complete) = counter_values(&dir.path().join("rec.mcap"))?;
    assert!(
        !complete,
        "a killed recorder cannot have written the footer"
    );
    // Exactly the first k messages, in order…
    assert_eq!(values, (0..values.len() as i64).collect::<Vec<_>>());
    // …and all of those older than the flush interval (0.5 s) plus slack for a loaded machine.
    let sent_before_kill = ((killed_after - 0.05) / 0.02) as usize;
    assert!(
        values.len() <= sent_before_kill + 1,
        "{} > {sent_before_kill}",
        values.len()
    );
    let lost = sent_before_kill.saturating_sub(values.len());
    eprintln!(
        "killed after {killed_after:.2} s: {} of ~{sent_before_kill} sent messages recorded",
        values.len()
    );
    assert!(
        lost <= 50,
        "lost {lost} messages (~{} s)",
        lost as f64 * 0.02
    );
    let info = summarize(dir.path().join("rec.mcap"))?;
    assert!(!info.complete && info.damage.is_some());
    Ok(())
}

#[test]
fn all_inputs_closed_finishes_the_file_and_bad_images_are_kept() -> TestResult {
    let dir = tempfile::tempdir()?;
    let bad_image = json!({
        "time_offset_secs": 0.3,
        "type": "Input",
        "id": "image",
        // rgb8 2×2 needs 12 bytes; 5 are sent.
        "metadata": {
            "encoding": { "String": "rgb8" }, "width": { "Integer": 2 }, "height": { "Integer": 2 },
            "frame_id": { "String": "cam" }, "stamp_ns": { "Integer": 1 }, "seq": { "Integer": 0 }
        },
        "data": [1, 2, 3, 4, 5],
    });
    let tail = vec![
        bad_image,
        json!({ "time_offset_secs": 0.4, "type": "InputClosed", "id": "counter" }),
        json!({ "time_offset_secs": 0.5, "type": "InputClosed", "id": "image" }),
    ];
    let child = spawn(dir.path(), &inputs(10, 0.01, tail))?;
    let out = child.wait_with_output()?;
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(
        stderr.contains("image") && stderr.contains("Foxglove"),
        "{stderr}"
    );

    let (values, complete) = counter_values(&dir.path().join("rec.mcap"))?;
    assert!(complete);
    assert_eq!(values, (0..10).collect::<Vec<_>>());
    let info = summarize(dir.path().join("rec.mcap"))?;
    assert_eq!(info.topic("image").map(|t| t.count), Some(1));
    assert!(info.topic("image/foxglove").is_none());
    Ok(())
}
