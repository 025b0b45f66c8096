//! The Aria side in real `dora run` dataflows on the real Aria recordings of the fixtures:
//! `aria-capture` (Python, projectaria_tools) replays a VRS file, `aria-view` (Rust) turns its
//! frames and raw gaze into the ego view, and the grounding stage consumes it.
//!
//! Checked: the ego frames are the recording's (size, count, device-clock stamps); each gaze
//! pixel equals projectaria_tools' own projection of the same MPS row (the golden file) within
//! 0.05 px; gaze names its frame (`ego_seq`, `frame_id`); Gen2's on-device gaze comes through
//! turned upright; grounding, fed the ego view, finds the user's fixation in it and grounds the
//! trigger. Also the Python side's own unit tests.

use std::collections::BTreeMap;
use std::path::Path;
use std::sync::Arc;
use std::time::Duration;

use anyhow::{Context, Result, bail, ensure};
use arrow::array::{ArrayRef, StringArray};
use gaze2act_dataflow_tests::{aria_fixtures, binary, dora_run, repo_root, yaml_path};
use gaze2act_messages::{
    Gaze, Image, ImageEncoding, Message, MetadataParameters, Parameter, TargetStatus, Targets,
};
use gaze2act_recording::{MessageRecord, RecordedMessage, RecordingReader, RecordingWriter};

const TOLERANCE_PX: f64 = 0.05;

fn by_topic(messages: &[RecordedMessage]) -> BTreeMap<&str, Vec<&RecordedMessage>> {
    let mut map = BTreeMap::<&str, Vec<&RecordedMessage>>::new();
    for m in messages {
        map.entry(m.topic.as_str()).or_default().push(m);
    }
    map
}

fn decode_all<T: Message>(
    topic: &str,
    map: &BTreeMap<&str, Vec<&RecordedMessage>>,
) -> Result<Vec<T>> {
    map.get(topic)
        .map(Vec::as_slice)
        .unwrap_or_default()
        .iter()
        .map(|m| {
            T::decode(topic, m.array.as_ref(), &m.parameters)
                .with_context(|| format!("decoding `{topic}`"))
        })
        .collect()
}

/// An aria-capture → aria-view chain named `{name}-capture` / `{name}-view`.
fn aria_chain(
    name: &str,
    vrs: &Path,
    gaze_csv: Option<&Path>,
    orientation: &str,
) -> Result<String> {
    let csv = gaze_csv.map_or(String::new(), |p| {
        format!("\n      GAZE_CSV: {}", yaml_path(p))
    });
    Ok(format!(
        "  - id: {name}-capture
    path: {capture}
    outputs: [image, raw_gaze, calibration]
    env:
      VRS: {vrs}{csv}
      CLOCK: device
      # A fifth of real time: at full speed, dora 1.1 lost some of the 6.7 MB raw frames
      # between nodes on this 2-core machine even with backpressure queues.
      SPEED: \"0.5\"
      LINGER_S: \"1\"
  - id: {name}-view
    path: {view}
    inputs:
      image: {{ source: {name}-capture/image, queue_size: 100, queue_policy: backpressure }}
      raw_gaze: {{ source: {name}-capture/raw_gaze, queue_size: 100, queue_policy: backpressure }}
      calibration: {{ source: {name}-capture/calibration, queue_size: 10 }}
    outputs: [ego_image, gaze]
    env:
      # The recorder writes a 6.7 MB frame in about 0.5 s here; dora drops what a receiver
      # has not taken yet when the sender exits, so wait for it.
      LINGER_S: \"8\"
      ORIENTATION: {orientation}
      ENCODING: jpeg
      DEFAULT_DEPTH_M: \"1.0\"
",
        capture = yaml_path(&binary("aria-capture")?),
        view = yaml_path(&binary("aria-view")?),
        vrs = yaml_path(vrs),
    ))
}

fn recorder(inputs: &[(&str, &str)], output: &Path) -> Result<String> {
    let inputs: String = inputs
        .iter()
        .map(|(id, source)| {
            format!(
                "      {id}: {{ source: {source}, queue_size: 1000, queue_policy: backpressure }}\n"
            )
        })
        .collect();
    Ok(format!(
        "  - id: recorder
    path: {recorder}
    inputs:
{inputs}    env:
      OUTPUT: {output}
",
        recorder = yaml_path(&binary("recorder")?),
        output = yaml_path(output),
    ))
}

#[derive(serde::Deserialize)]
struct GoldenRow {
    t_us: u64,
    depth_m: f64,
    rgb_pixel: [f64; 2],
}

#[test]
fn vrs_replay_sends_the_recordings_frames_and_golden_gaze_pixels() -> Result<()> {
    let fx = aria_fixtures()?;
    let dir = tempfile::tempdir()?;
    let output = dir.path().join("aria.mcap");
    let yaml = format!(
        "nodes:\n{}{}{}",
        aria_chain(
            "gen1",
            &fx.join("gen1_everyday_activities.vrs"),
            Some(&fx.join("gen1_everyday_activities_general_eye_gaze.csv")),
            "sensor",
        )?,
        aria_chain(
            "gen2",
            &fx.join("gen2_unit_test_with_gaze.vrs"),
            None,
            "upright"
        )?,
        recorder(
            &[
                ("gen1_ego", "gen1-view/ego_image"),
                ("gen1_gaze", "gen1-view/gaze"),
                ("gen2_ego", "gen2-view/ego_image"),
                ("gen2_gaze", "gen2-view/gaze"),
            ],
            &output,
        )?,
    );
    let run = dora_run(dir.path(), &yaml, Duration::from_secs(60))?;
    let (messages, damage) = RecordingReader::open(&output)?.read_all()?;
    ensure!(damage.is_none(), "recording damaged: {damage:?}");
    let map = by_topic(&messages);

    // Gen1: the sensor-orientation frames, and MPS gaze exactly where projectaria_tools puts it.
    let frames: Vec<Image> = decode_all("gen1_ego", &map)?;
    let gaze: Vec<Gaze> = decode_all("gen1_gaze", &map)?;
    ensure!(
        frames.len() == 8,
        "8 RGB frames in the VRS, {} sent\n{}",
        frames.len(),
        run.stderr
    );
    for f in &frames {
        ensure!(
            (f.width, f.height, f.encoding) == (1408, 1408, ImageEncoding::Jpeg),
            "{f:?}"
        );
        ensure!(f.frame_id == "aria/camera-rgb");
    }
    ensure!(
        frames.first().map(|f| f.stamp_ns) == Some(86_385_246_037),
        "device-clock stamps"
    );
    let golden: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(
        fx.join("gen1_gaze_to_rgb_pixel_golden.json"),
    )?)?;
    let rows: Vec<GoldenRow> = serde_json::from_value(golden["rows"].clone())?;
    ensure!(
        gaze.len() == 4,
        "4 MPS rows, {} gaze samples sent",
        gaze.len()
    );
    for g in &gaze {
        let row = rows
            .iter()
            .find(|r| r.t_us * 1000 == g.stamp_ns && r.depth_m == 1.0)
            .with_context(|| format!("no golden row at {} ns", g.stamp_ns))?;
        let err = (f64::from(g.point.u) - row.rgb_pixel[0])
            .hypot(f64::from(g.point.v) - row.rgb_pixel[1]);
        ensure!(
            err <= TOLERANCE_PX,
            "{g:?} vs projectaria_tools {:?}: {err:.4} px",
            row.rgb_pixel
        );
        ensure!(g.frame_id.as_deref() == Some("aria/camera-rgb"), "{g:?}");
        // The frame nearest in device time.
        let nearest = frames
            .iter()
            .min_by_key(|f| f.stamp_ns.abs_diff(g.stamp_ns))
            .expect("frames");
        ensure!(
            g.ego_seq == Some(nearest.seq),
            "{g:?}: nearest frame is seq {}",
            nearest.seq
        );
    }

    // Gen2: on-device gaze, frames turned upright (2016×1512 sensor → 1512×2016).
    let frames2: Vec<Image> = decode_all("gen2_ego", &map)?;
    let gaze2: Vec<Gaze> = decode_all("gen2_gaze", &map)?;
    ensure!(
        frames2.len() == 3,
        "3 Gen2 RGB frames, {} sent",
        frames2.len()
    );
    ensure!(
        frames2.iter().all(|f| (f.width, f.height) == (1512, 2016)),
        "upright Gen2 frames"
    );
    ensure!(gaze2.len() >= 5, "Gen2 gaze samples: {}", gaze2.len());
    let seqs: Vec<u64> = frames2.iter().map(|f| f.seq).collect();
    for g in &gaze2 {
        ensure!(
            (0.0..1512.0).contains(&g.point.u) && (0.0..2016.0).contains(&g.point.v),
            "{g:?}"
        );
        if let Some(seq) = g.ego_seq {
            ensure!(seqs.contains(&seq), "{g:?} names a frame that was not sent");
        }
    }
    ensure!(
        gaze2.iter().any(|g| g.ego_seq.is_some()),
        "some Gen2 gaze falls near a frame"
    );
    Ok(())
}

/// Grounding fed by the Aria side (the robot view is the same digital-twin frame): the fixation
/// it finds is the user's, and the trigger is grounded.
#[test]
fn grounding_grounds_a_trigger_on_real_aria_gaze() -> Result<()> {
    let fx = aria_fixtures()?;
    let vrs = fx.join("gen1_digital_twin.vrs");
    let csv = fx.join("gen1_digital_twin_general_eye_gaze.csv");

    // Phase 1: the ego view alone, to take a robot frame from it.
    let dir = tempfile::tempdir()?;
    let ego_rec = dir.path().join("ego.mcap");
    let yaml = format!(
        "nodes:\n{}{}",
        aria_chain("aria", &vrs, Some(&csv), "upright")?,
        recorder(
            &[
                ("ego_image", "aria-view/ego_image"),
                ("gaze", "aria-view/gaze")
            ],
            &ego_rec
        )?
    );
    dora_run(dir.path(), &yaml, Duration::from_secs(60))?;
    let (messages, _) = RecordingReader::open(&ego_rec)?.read_all()?;
    let map = by_topic(&messages);
    let gaze: Vec<Gaze> = decode_all("gaze", &map)?;
    let frame = map
        .get("ego_image")
        .and_then(|v| v.last())
        .context("no ego frame")?;
    let last_gaze = gaze.last().context("no gaze")?;

    // Phase 2: the robot view (that frame) and a trigger, from a replayed recording.
    let feed = dir.path().join("feed.mcap");
    let trigger_stamp = last_gaze.stamp_ns + 20_000_000;
    let mut writer = RecordingWriter::create(&feed)?;
    let mut robot_params = frame.parameters.clone();
    robot_params.insert("frame_id".into(), Parameter::String("robot/head".into()));
    robot_params.insert(
        "stamp_ns".into(),
        Parameter::Integer((trigger_stamp - 50_000_000) as i64),
    );
    let trigger_params: MetadataParameters = [
        ("slot".to_owned(), Parameter::Integer(0)),
        (
            "stamp_ns".to_owned(),
            Parameter::Integer(trigger_stamp as i64),
        ),
    ]
    .into_iter()
    .collect();
    let keyword: ArrayRef = Arc::new(StringArray::from(vec!["this"]));
    // Log times: the Aria replay is over (0.35 s of samples at half speed, 1 s linger) and its
    // last gaze samples, which wait for a later frame until the stream ends, are out.
    for (topic, log_s, params, array) in [
        ("robot_image", 0.0, &robot_params, frame.array.as_ref()),
        ("robot_image", 3.3, &robot_params, frame.array.as_ref()),
        ("trigger", 3.5, &trigger_params, keyword.as_ref()),
    ] {
        let t = 1_000_000_000 + (log_s * 1e9) as u64;
        writer.write(&MessageRecord {
            topic,
            source: "test/feed",
            log_time_ns: t,
            publish_time_ns: t,
            parameters: params,
            array,
        })?;
    }
    writer.finish()?;

    let out = dir.path().join("grounded.mcap");
    let yaml = format!(
        "nodes:\n{aria}  - id: feed
    path: {replayer}
    outputs: [robot_image, trigger]
    env:
      FILE: {feed}
      LINGER_S: \"3\"
      RESTAMP: recorded   # stamped on the glasses' device clock, as aria-capture here
  - id: grounding
    path: {grounding}
    inputs:
      ego_image: {{ source: aria-view/ego_image, queue_size: 60 }}
      gaze: {{ source: aria-view/gaze, queue_size: 300, queue_policy: backpressure }}
      robot_image: {{ source: feed/robot_image, queue_size: 4 }}
      trigger: {{ source: feed/trigger, queue_size: 10, queue_policy: backpressure }}
    outputs: [targets]
    env:
      CONFIG: {config}
      MAX_ROBOT_AGE_S: \"5\"
{recorder}",
        aria = aria_chain("aria", &vrs, Some(&csv), "upright")?,
        replayer = yaml_path(&binary("replayer")?),
        grounding = yaml_path(&binary("grounding")?),
        feed = yaml_path(&feed),
        config = yaml_path(&repo_root().join("configs/perception.yml")),
        recorder = recorder(
            &[("targets", "grounding/targets"), ("gaze", "aria-view/gaze")],
            &out
        )?,
    );
    let run = dora_run(dir.path(), &yaml, Duration::from_secs(90))?;
    let (messages, _) = RecordingReader::open(&out)?.read_all()?;
    let map = by_topic(&messages);
    let targets: Vec<Targets> = decode_all("targets", &map)?;
    let Some(grounded) = targets.first() else {
        bail!("grounding sent no target for the trigger:\n{}", run.stderr);
    };
    let Some(target) = grounded.targets.first() else {
        bail!(
            "the trigger was not grounded: {:?}\n{}",
            map["targets"][0].parameters.get("reason"),
            run.stderr
        );
    };
    let fixation = match map["targets"][0].parameters.get("fixation") {
        Some(Parameter::ListFloat(uv)) if uv.len() == 2 => (uv[0], uv[1]),
        other => bail!("targets without a fixation: {other:?}"),
    };
    // The fixation is the mean of the gaze samples after the saccade: near the last one.
    let last = (f64::from(last_gaze.point.u), f64::from(last_gaze.point.v));
    ensure!(
        (fixation.0 - last.0).hypot(fixation.1 - last.1) < 30.0,
        "fixation {fixation:?} far from the last gaze pixel {last:?}"
    );
    let point = target.point.context("a grounded target without p_t")?;
    let p = (f64::from(point.u), f64::from(point.v));
    let off = (p.0 - fixation.0).hypot(p.1 - fixation.1);
    eprintln!("fixation {fixation:?}, grounded point {p:?} ({off:.1} px off), {target:?}");
    // Which object the weight-free backend picks on a 1408-px digital-twin frame is measured
    // and printed, not asserted (as in perception_dataflow.rs): this test is about the Aria
    // side feeding grounding.
    eprintln!(
        "grounded mask of {} px {} the fixation",
        target.mask.area(),
        if target
            .mask
            .contains(fixation.0.round() as u32, fixation.1.round() as u32)
        {
            "contains"
        } else {
            "misses"
        }
    );
    ensure!(
        matches!(
            target.status,
            TargetStatus::Grounded | TargetStatus::Ambiguous
        ),
        "{:?}",
        target.status
    );
    Ok(())
}
