//! The voice trigger in real `dora run` dataflows: its `trigger` output reaches the recorder
//! node, and the recording is read back and decoded.
//!
//! - keyboard source on a FIFO the test writes to (twice, so the reopen is exercised), with an
//!   unknown word in between that is logged and skipped;
//! - file source on Debian's real speech (goforward.raw), played in real time;
//! - an unreadable audio file: logged, and the node stays up until dora stops it.

use std::io::Write as _;
use std::os::unix::fs::OpenOptionsExt as _;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use anyhow::{Context, Result, bail, ensure};
use gaze2act_dataflow_tests::{RunOutput, binary, dora_run, yaml_path};
use gaze2act_messages::{Message as _, Trigger};
use gaze2act_recording::RecordingReader;

/// voice-trigger (CONFIG `config`) → recorder (`out`).
fn dataflow(config: &Path, out: &Path) -> Result<String> {
    Ok(format!(
        "nodes:
  - id: voice-trigger
    path: {voice}
    outputs: [trigger]
    env:
      CONFIG: {config}
  - id: recorder
    path: {recorder}
    inputs:
      trigger: {{ source: voice-trigger/trigger, queue_size: 100, queue_policy: backpressure }}
    env:
      OUTPUT: {out}
",
        voice = yaml_path(&binary("voice-trigger")?),
        recorder = yaml_path(&binary("recorder")?),
        config = yaml_path(config),
        out = yaml_path(out),
    ))
}

fn recorded_triggers(out: &Path) -> Result<Vec<Trigger>> {
    let (messages, damage) = RecordingReader::open(out)
        .with_context(|| format!("opening {}", out.display()))?
        .read_all()?;
    ensure!(damage.is_none(), "{damage:?}");
    messages
        .iter()
        .filter(|m| m.topic == "trigger")
        .map(|m| Ok(Trigger::decode("trigger", m.array.as_ref(), &m.parameters)?))
        .collect()
}

fn unix_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_nanos() as u64)
        .unwrap_or(0)
}

fn log_of(run: &RunOutput) -> String {
    format!("{}\n{}", run.stdout, run.stderr)
}

/// Opens the FIFO for writing once the node has opened it for reading (non-blocking attempts,
/// so a node that never opens it fails the test instead of hanging it).
fn open_fifo_writer(fifo: &Path, deadline: Instant) -> Result<std::fs::File> {
    const O_NONBLOCK: i32 = 0o4000; // Linux
    loop {
        match std::fs::OpenOptions::new()
            .write(true)
            .custom_flags(O_NONBLOCK)
            .open(fifo)
        {
            Ok(f) => return Ok(f),
            Err(e) if Instant::now() < deadline => {
                let _ = e;
                std::thread::sleep(Duration::from_millis(50));
            }
            Err(e) => bail!("voice-trigger never opened {}: {e}", fifo.display()),
        }
    }
}

/// Writes `lines` into the FIFO in one open, then closes it (the node reads to EOF and reopens).
fn write_session(fifo: &Path, lines: &str) -> Result<()> {
    let mut f = open_fifo_writer(fifo, Instant::now() + Duration::from_secs(60))?;
    f.write_all(lines.as_bytes())?;
    Ok(())
}

#[test]
fn typed_keywords_on_a_fifo_become_triggers_at_the_recorder() -> Result<()> {
    let dir = tempfile::tempdir()?;
    let fifo = dir.path().join("keys");
    let status = std::process::Command::new("mkfifo").arg(&fifo).status()?;
    ensure!(status.success(), "mkfifo failed");
    let config = dir.path().join("voice.yml");
    std::fs::write(
        &config,
        format!(
            "keywords:\n  - {{ phrase: handover, slot: 0 }}\n  - {{ phrase: place it, slot: 1 }}\n\
             source: {{ kind: keyboard, path: {} }}\n",
            yaml_path(&fifo)
        ),
    )?;
    let out = dir.path().join("triggers.mcap");
    let yaml = dataflow(&config, &out)?;

    let writer_fifo = fifo.clone();
    let writer = std::thread::spawn(move || -> Result<()> {
        write_session(&writer_fifo, "handover\ngrab the cup\n\n1\n")?;
        // A second writer: the node must have reopened the FIFO.
        std::thread::sleep(Duration::from_millis(300));
        write_session(&writer_fifo, "PLACE  it\n")
    });
    let before = unix_ns();
    let run = dora_run(dir.path(), &yaml, Duration::from_secs(12))?;
    let after = unix_ns();
    writer
        .join()
        .map_err(|_| anyhow::anyhow!("the FIFO writer panicked"))??;

    let triggers = recorded_triggers(&out)?;
    let got: Vec<(&str, u8)> = triggers
        .iter()
        .map(|t| (t.keyword.as_str(), t.slot))
        .collect();
    let log = log_of(&run);
    assert_eq!(
        got,
        [("handover", 0), ("place it", 1), ("place it", 1)],
        "log:\n{log}"
    );
    for t in &triggers {
        assert!(
            (before..=after).contains(&t.stamp_ns),
            "stamp {} outside the run [{before}, {after}]",
            t.stamp_ns
        );
    }
    assert!(
        triggers.windows(2).all(|w| w[0].stamp_ns <= w[1].stamp_ns),
        "{triggers:?}"
    );
    assert!(
        log.contains("unknown keyword \"grab the cup\""),
        "the bad line is logged:\n{log}"
    );
    Ok(())
}

fn goforward() -> Result<PathBuf> {
    gaze2act_voice::testdata::clip("goforward.raw").map_err(anyhow::Error::msg)
}

#[test]
fn speech_in_a_file_becomes_a_trigger_at_the_recorder() -> Result<()> {
    let dir = tempfile::tempdir()?;
    let config = dir.path().join("voice.yml");
    std::fs::write(
        &config,
        format!(
            "keywords:\n  - {{ phrase: go forward, slot: 1, threshold: 1e-5 }}\n  - {{ phrase: handover, slot: 0, threshold: 1e-20 }}\n\
             source: {{ kind: file, path: {}, realtime: true, exit_at_end: true }}\n",
            yaml_path(&goforward()?)
        ),
    )?;
    let out = dir.path().join("triggers.mcap");
    let started = Instant::now();
    let run = dora_run(
        dir.path(),
        &dataflow(&config, &out)?,
        Duration::from_secs(60),
    )?;
    let elapsed = started.elapsed();
    let log = log_of(&run);
    let triggers = recorded_triggers(&out)?;
    let got: Vec<(&str, u8)> = triggers
        .iter()
        .map(|t| (t.keyword.as_str(), t.slot))
        .collect();
    assert_eq!(got, [("go forward", 1)], "log:\n{log}");
    // Played in real time (2.79 s), then the node ends and with it the dataflow.
    assert!(
        elapsed > Duration::from_millis(2_700) && elapsed < Duration::from_secs(50),
        "{elapsed:?}"
    );
    assert!(
        log.contains("audio_t_s"),
        "the trigger line names the audio time:\n{log}"
    );
    Ok(())
}

#[test]
fn an_unreadable_audio_file_is_logged_and_the_node_keeps_running() -> Result<()> {
    let dir = tempfile::tempdir()?;
    let bad = dir.path().join("cut.raw");
    std::fs::write(&bad, [0u8; 3])?;
    let config = dir.path().join("voice.yml");
    std::fs::write(
        &config,
        format!(
            "keywords:\n  - {{ phrase: handover, slot: 0 }}\nsource: {{ kind: file, path: {} }}\n",
            yaml_path(&bad)
        ),
    )?;
    let out = dir.path().join("triggers.mcap");
    // `dora run` fails if a node fails: success means the node ran until the stop.
    let run = dora_run(
        dir.path(),
        &dataflow(&config, &out)?,
        Duration::from_secs(5),
    )?;
    let log = log_of(&run);
    assert!(
        log.contains("cut.raw") && log.contains("3 bytes"),
        "the error names the file:\n{log}"
    );
    assert!(log.contains("stop requested"), "stopped by dora:\n{log}");
    assert!(recorded_triggers(&out)?.is_empty());
    Ok(())
}
