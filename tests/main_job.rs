//! The main job end to end, with the shipped dataflow files as they are: `configs/demo.yml`
//! (the replayed recording through perception, the policy, the actuator and g1-sim) and
//! `configs/sim-rig.yml` (the same rig on the simulated scene). Each fails when any stage
//! produces nothing: no targets, no prompted frames, no action chunks, no chunk accepted by the
//! actuator, no `rt/arm_sdk` command taken by g1-sim, hands that never move. Those are the
//! checks that a session with its stages on different clocks (the policy refusing every tick)
//! fails.
//!
//! Each run happens in a scratch folder laid out like the repository (the dataflow copied,
//! everything else linked), so that its `../out` is the scratch folder's and the checkout is
//! left alone. Both use DDS domain 1 on `lo`, so they run one at a time.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Mutex;
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail, ensure};
use gaze2act_dataflow_tests::{binary, repo_root};
use gaze2act_messages::{Message, Parameter, Targets};
use gaze2act_recording::{RecordedMessage, RecordingReader};

/// DDS domain 1 on `lo` is shared by both graphs.
static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());

/// A scratch copy of the repository layout: `configs/<dataflow>` copied, the other configs,
/// `bin/`, `recordings/` and `models/` linked, `out/` empty.
fn scratch_repo(dataflow: &str) -> Result<(tempfile::TempDir, PathBuf)> {
    let root = repo_root();
    let dir = tempfile::tempdir()?;
    for linked in ["bin", "recordings", "models"] {
        std::os::unix::fs::symlink(root.join(linked), dir.path().join(linked))?;
    }
    let configs = dir.path().join("configs");
    std::fs::create_dir_all(&configs)?;
    for entry in std::fs::read_dir(root.join("configs"))? {
        let entry = entry?;
        let name = entry.file_name();
        if name.to_str() == Some(dataflow) {
            std::fs::copy(entry.path(), configs.join(&name))?;
        } else {
            std::os::unix::fs::symlink(entry.path(), configs.join(&name))?;
        }
    }
    std::fs::create_dir_all(dir.path().join("out"))?;
    let file = configs.join(dataflow);
    Ok((dir, file))
}

/// `dora run FILE --stop-after S` from the file's folder; the run's time and its log.
fn dora_run_file(file: &Path, stop_after: Duration) -> Result<(Duration, String)> {
    let start = Instant::now();
    let output = Command::new("dora")
        .arg("run")
        .arg(file)
        .arg("--stop-after")
        .arg(format!("{}s", stop_after.as_secs()))
        .current_dir(file.parent().context("a dataflow file has a folder")?)
        .output()
        .context("starting `dora run` (is the dora CLI on PATH? source scripts/env.sh)")?;
    let log = format!(
        "{}{}",
        String::from_utf8_lossy(&output.stdout),
        String::from_utf8_lossy(&output.stderr)
    );
    if !output.status.success() {
        bail!(
            "dora run {} failed ({}):\n{log}",
            file.display(),
            output.status
        );
    }
    Ok((start.elapsed(), log))
}

fn read(path: &Path) -> Result<BTreeMap<String, Vec<RecordedMessage>>> {
    let (messages, damage) = RecordingReader::open(path)
        .with_context(|| format!("opening {}", path.display()))?
        .read_all()?;
    ensure!(
        damage.is_none(),
        "{} is damaged: {damage:?}",
        path.display()
    );
    let mut by_topic: BTreeMap<String, Vec<RecordedMessage>> = BTreeMap::new();
    for m in messages {
        by_topic.entry(m.topic.clone()).or_default().push(m);
    }
    Ok(by_topic)
}

fn int(m: &RecordedMessage, key: &str) -> Option<i64> {
    match m.parameters.get(key) {
        Some(Parameter::Integer(v)) => Some(*v),
        _ => None,
    }
}

fn hand(m: &RecordedMessage, key: &str) -> Option<[f64; 3]> {
    match m.parameters.get(key) {
        Some(Parameter::ListFloat(v)) if v.len() == 3 => Some([v[0], v[1], v[2]]),
        _ => None,
    }
}

/// What every stage of the chain produced; fails naming the first silent one.
fn check_chain(topics: &BTreeMap<String, Vec<RecordedMessage>>, log: &str) -> Result<()> {
    let count = |t: &str| topics.get(t).map_or(0, Vec::len);
    let counts: Vec<(&str, usize)> = [
        "robot_image",
        "trigger",
        "targets",
        "tracked_targets",
        "prompted_image",
        "action_chunk",
        "robot_state",
        "sim_robot_state",
    ]
    .iter()
    .map(|t| (*t, count(t)))
    .collect();
    eprintln!("messages per topic: {counts:?}");
    for (topic, n) in &counts {
        ensure!(
            *n > 0,
            "no `{topic}` at all: that stage produced nothing\n{log}"
        );
    }
    // Grounding answered the triggers with real targets.
    let grounded = topics["targets"]
        .iter()
        .filter_map(|m| Targets::decode("targets", m.array.as_ref(), &m.parameters).ok())
        .filter(|t| !t.targets.is_empty())
        .count();
    ensure!(grounded > 0, "every `targets` message was empty");
    // The actuator took the policy's chunks, and the simulated robot the actuator's commands.
    let accepted = topics["robot_state"]
        .iter()
        .filter_map(|m| int(m, "chunks_accepted"))
        .max()
        .unwrap_or(0);
    ensure!(
        accepted > 0,
        "g1-actuator accepted none of the {} chunks (last refusal: {:?})",
        count("action_chunk"),
        topics["robot_state"]
            .iter()
            .rev()
            .find_map(|m| m.parameters.get("last_rejection").cloned())
    );
    let sim = &topics["sim_robot_state"];
    let arm_sdk = sim
        .iter()
        .filter_map(|m| int(m, "arm_sdk_ok"))
        .max()
        .unwrap_or(0);
    ensure!(arm_sdk > 0, "g1-sim received no rt/arm_sdk command");
    // The arm moved: the right or left hand travelled more than 2 cm.
    let (first, moved) = (sim.first().context("sim states")?, 0.02);
    let travel = |key: &str| -> Option<f64> {
        let start = hand(first, key)?;
        sim.iter()
            .filter_map(|m| hand(m, key))
            .map(|p| {
                ((p[0] - start[0]).powi(2) + (p[1] - start[1]).powi(2) + (p[2] - start[2]).powi(2))
                    .sqrt()
            })
            .reduce(f64::max)
    };
    let (left, right) = (travel("left_hand_m"), travel("right_hand_m"));
    eprintln!(
        "chunks accepted {accepted}, arm_sdk taken {arm_sdk}, hand travel left {left:?} right {right:?} m"
    );
    ensure!(
        left.into_iter().chain(right).any(|t| t > moved),
        "the simulated hands never moved more than {moved} m"
    );
    // One clock: every frame, chunk and state of the session is on the host's UNIX time.
    let now = gaze2act_messages::clock::now_ns();
    for topic in [
        "prompted_image",
        "action_chunk",
        "robot_state",
        "sim_robot_state",
    ] {
        for m in &topics[topic] {
            let stamp = int(m, "stamp_ns").context("stamp_ns")? as u64;
            ensure!(
                now.abs_diff(stamp) < 3_600_000_000_000,
                "`{topic}` stamped {stamp}: not this session's host clock"
            );
        }
    }
    Ok(())
}

/// The summary line of `gaze2act recording report` on the run's recording.
fn report(recording: &Path, out: &Path, scene: Option<&Path>) -> Result<String> {
    let mut cmd = Command::new(binary("gaze2act")?);
    cmd.args(["recording", "report"])
        .arg(recording)
        .arg("--out")
        .arg(out);
    if let Some(scene) = scene {
        cmd.arg("--scene").arg(scene);
    }
    let output = cmd.output()?;
    let stdout = String::from_utf8_lossy(&output.stdout).into_owned();
    ensure!(
        output.status.success(),
        "report failed: {}{}",
        stdout,
        String::from_utf8_lossy(&output.stderr)
    );
    stdout
        .lines()
        .rev()
        .find_map(|l| l.strip_prefix("summary: "))
        .map(str::to_owned)
        .context("the report printed no summary line")
}

#[test]
fn the_demo_moves_the_simulated_robot_and_ends_by_itself() -> Result<()> {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let (dir, file) = scratch_repo("demo.yml")?;
    let limit = Duration::from_secs(240);
    let (elapsed, log) = dora_run_file(&file, limit)?;
    eprintln!("dora run configs/demo.yml: {:.0} s", elapsed.as_secs_f64());
    ensure!(
        elapsed < limit - Duration::from_secs(10),
        "the demo did not end by itself (stopped at --stop-after)"
    );
    ensure!(
        !log.contains("are on different clocks"),
        "the policy saw two clocks:\n{log}"
    );
    let recording = dir.path().join("out/demo-output.mcap");
    check_chain(&read(&recording)?, &log)?;
    let summary = report(
        &recording,
        &dir.path().join("out/report"),
        Some(&repo_root().join("configs/sim/scene-default.yml")),
    )?;
    eprintln!("summary: {summary}");
    ensure!(
        summary.contains("triggers on the gazed object"),
        "{summary}"
    );
    ensure!(summary.contains("chunks ("), "{summary}");
    ensure!(summary.contains("hand came within"), "{summary}");
    Ok(())
}

#[test]
fn the_simulated_rig_runs_on_one_clock_and_moves_the_robot() -> Result<()> {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let (dir, file) = scratch_repo("sim-rig.yml")?;
    let (_, log) = dora_run_file(&file, Duration::from_secs(90))?;
    let recording = std::fs::read_dir(dir.path().join("out"))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .find(|p| p.extension().is_some_and(|x| x == "mcap"))
        .with_context(|| format!("the recorder wrote nothing in out/\n{log}"))?;
    let topics = read(&recording)?;
    check_chain(&topics, &log)?;
    // sim-scene keeps its own time beside the session clock.
    let frame = &topics["robot_image"][0];
    ensure!(
        int(frame, "sim_time_ns").is_some(),
        "sim-scene frames carry no sim_time_ns"
    );
    let summary = report(&recording, &dir.path().join("out/report"), None)?;
    eprintln!("summary: {summary}");
    ensure!(summary.contains("chunks ("), "{summary}");
    Ok(())
}
