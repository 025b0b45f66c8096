//! The perception stages in real `dora run` dataflows on the shipped recording:
//! replayer → grounding → mask-tracker → prompt-renderer → recorder, as in `configs/demo.yml`.
//!
//! Checked: one `targets` per trigger with the trigger's slot, one `tracked_targets` per robot
//! frame, each slot present from its grounding on, `prompted_image` frames that differ from the
//! robot frame only near the drawn masks; and that malformed or premature input is logged and
//! dropped while the dataflow runs to completion. How well grounding picks the scripted object
//! is measured against the recording's ground truth and printed, not asserted.

use std::collections::BTreeMap;
use std::path::Path;
use std::sync::Arc;
use std::time::Duration;

use anyhow::{Context, Result};
use arrow::array::{ArrayRef, Float32Array, StringArray, UInt8Array};
use gaze2act_dataflow_tests::{RunOutput, binary, dora_run, repo_root, yaml_path};
use gaze2act_messages::image_crate::RgbImage;
use gaze2act_messages::{
    Image, Message, MetadataParameters, Parameter, Target, TargetStatus, Targets, Trigger,
};
use gaze2act_recording::{MessageRecord, RecordedMessage, RecordingReader, RecordingWriter};

/// Contour band of the default prompt (3 px centred: at most 1 px outside the mask), plus slack.
const NEAR_MASK_PX: i64 = 2;

/// The demo graph, replaying `input` as fast as possible, recording to `output`.
fn perception_yaml(
    input: &Path,
    output: &Path,
    config: &Path,
    sync_timeout_s: u32,
) -> Result<String> {
    let q = |source: &str| {
        format!("{{ source: {source}, queue_size: 1000, queue_policy: backpressure }}")
    };
    Ok(format!(
        "nodes:
  - id: replayer
    path: {replayer}
    outputs: [ego_image, gaze, robot_image, trigger, gt_robot_masks, gt_ego_masks]
    env:
      FILE: {input}
      SPEED: \"0\"
      RESTAMP: recorded   # the checks below compare stamps with the recording's
      # 1 s lost the last frames in flight when CI ran both tests of this file at once on 2 cores.
      LINGER_S: \"4\"
  - id: grounding
    path: {grounding}
    inputs:
      ego_image: {ego}
      gaze: {gaze}
      robot_image: {robot}
      trigger: {trigger}
    outputs: [targets]
    env:
      CONFIG: {config}
  - id: mask-tracker
    path: {tracker}
    inputs:
      robot_image: {robot}
      targets: {targets}
      trigger: {trigger}
    outputs: [tracked_targets]
    env:
      CONFIG: {config}
      SYNC_TIMEOUT_S: \"{sync_timeout_s}\"
  - id: prompt-renderer
    path: {renderer}
    inputs:
      robot_image: {robot}
      targets: {tracked}
    outputs: [prompted_image]
    env:
      CONFIG: {config}
      ENCODING: rgb8
      FRAME_BUFFER: \"500\"
  - id: recorder
    path: {recorder}
    inputs:
      robot_image: {robot}
      trigger: {trigger}
      gaze: {gaze}
      gt_robot_masks: {q_gt_robot}
      gt_ego_masks: {q_gt_ego}
      targets: {targets}
      tracked_targets: {tracked}
      prompted_image: {prompted}
    env:
      OUTPUT: {output}
",
        replayer = yaml_path(&binary("replayer")?),
        grounding = yaml_path(&binary("grounding")?),
        tracker = yaml_path(&binary("mask-tracker")?),
        renderer = yaml_path(&binary("prompt-renderer")?),
        recorder = yaml_path(&binary("recorder")?),
        input = yaml_path(input),
        output = yaml_path(output),
        config = yaml_path(config),
        ego = q("replayer/ego_image"),
        gaze = q("replayer/gaze"),
        robot = q("replayer/robot_image"),
        trigger = q("replayer/trigger"),
        q_gt_robot = q("replayer/gt_robot_masks"),
        q_gt_ego = q("replayer/gt_ego_masks"),
        targets = q("grounding/targets"),
        tracked = q("mask-tracker/tracked_targets"),
        prompted = q("prompt-renderer/prompted_image"),
    ))
}

fn by_topic(messages: &[RecordedMessage]) -> BTreeMap<&str, Vec<&RecordedMessage>> {
    let mut map = BTreeMap::<&str, Vec<&RecordedMessage>>::new();
    for m in messages {
        map.entry(m.topic.as_str()).or_default().push(m);
    }
    map
}

fn decode_all<T: Message>(topic: &str, messages: &[&RecordedMessage]) -> Result<Vec<T>> {
    messages
        .iter()
        .map(|m| {
            T::decode(topic, m.array.as_ref(), &m.parameters)
                .with_context(|| format!("decoding `{topic}`"))
        })
        .collect()
}

/// Inside pixels of the object (label name or `name/part`) in a mono8 label image.
fn gt_object_mask(m: &RecordedMessage, object: &str) -> Option<(Image, Vec<bool>)> {
    let image = Image::decode("gt", m.array.as_ref(), &m.parameters).ok()?;
    let Some(Parameter::ListString(names)) = m.parameters.get("labels") else {
        return None;
    };
    let ids: Vec<u8> = names
        .iter()
        .enumerate()
        .filter(|(_, n)| *n == object || n.starts_with(&format!("{object}/")))
        .map(|(i, _)| i as u8)
        .collect();
    let inside = image.data.iter().map(|v| ids.contains(v)).collect();
    Some((image, inside))
}

fn iou(a: &[bool], b: &[u8]) -> f64 {
    let inter = a.iter().zip(b).filter(|(x, y)| **x && **y != 0).count();
    let union = a.iter().zip(b).filter(|(x, y)| **x || **y != 0).count();
    if union == 0 {
        0.0
    } else {
        inter as f64 / union as f64
    }
}

/// Whether a status is drawn by the prompt renderer.
fn drawn(status: TargetStatus) -> bool {
    matches!(
        status,
        TargetStatus::Grounded | TargetStatus::Tracked | TargetStatus::Held
    )
}

/// Pixels of `prompted` that differ from `robot` and lie farther than `NEAR_MASK_PX` (Chebyshev)
/// from every drawn mask of `targets`.
fn changes_away_from_masks(robot: &RgbImage, prompted: &RgbImage, targets: &Targets) -> usize {
    let (w, h) = robot.dimensions();
    let masks: Vec<Vec<u8>> = targets
        .targets
        .iter()
        .filter(|t| drawn(t.status))
        .map(|t| t.mask.to_bitmap())
        .collect();
    let near = |x: u32, y: u32| {
        masks.iter().any(|m| {
            (-NEAR_MASK_PX..=NEAR_MASK_PX).any(|dy| {
                (-NEAR_MASK_PX..=NEAR_MASK_PX).any(|dx| {
                    let (nx, ny) = (i64::from(x) + dx, i64::from(y) + dy);
                    nx >= 0
                        && ny >= 0
                        && nx < i64::from(w)
                        && ny < i64::from(h)
                        && m[(ny * i64::from(w) + nx) as usize] != 0
                })
            })
        })
    };
    robot
        .enumerate_pixels()
        .filter(|(x, y, p)| prompted.get_pixel(*x, *y) != *p && !near(*x, *y))
        .count()
}

fn run_graph(
    input: &Path,
    dir: &Path,
    sync_timeout_s: u32,
) -> Result<(Vec<RecordedMessage>, RunOutput)> {
    let output = dir.join("out.mcap");
    let config = repo_root().join("configs/perception.yml");
    let yaml = perception_yaml(input, &output, &config, sync_timeout_s)?;
    let run = dora_run(dir, &yaml, Duration::from_secs(240))?;
    let (messages, damage) = RecordingReader::open(&output)?.read_all()?;
    assert!(damage.is_none(), "{damage:?}");
    Ok((messages, run))
}

#[test]
fn demo_graph_grounds_tracks_and_prompts_every_frame() -> Result<()> {
    let dir = tempfile::tempdir()?;
    let (messages, run) = run_graph(&repo_root().join("recordings/demo.mcap"), dir.path(), 60)?;
    eprintln!(
        "dora run of the perception graph on recordings/demo.mcap (SPEED 0): {:.1} s",
        run.elapsed.as_secs_f64()
    );
    let topics = by_topic(&messages);
    let get = |t: &str| topics.get(t).cloned().unwrap_or_default();
    let triggers: Vec<Trigger> = decode_all("trigger", &get("trigger"))?;
    let robot: Vec<Image> = decode_all("robot_image", &get("robot_image"))?;
    let grounded: Vec<Targets> = decode_all("targets", &get("targets"))?;
    let tracked: Vec<Targets> = decode_all("tracked_targets", &get("tracked_targets"))?;
    let prompted: Vec<Image> = decode_all("prompted_image", &get("prompted_image"))?;
    assert_eq!(triggers.len(), 3, "the demo has three triggers");

    // One grounding per trigger, for the trigger's slot, on a robot frame near the trigger.
    assert_eq!(grounded.len(), triggers.len(), "one `targets` per trigger");
    let frame_ns = 100_000_000u64;
    for (t, g) in triggers.iter().zip(&grounded) {
        assert_eq!(g.targets.len(), 1);
        let target = &g.targets[0];
        assert_eq!(target.slot, t.slot, "{t:?}");
        assert!(
            matches!(
                target.status,
                TargetStatus::Grounded | TargetStatus::Ambiguous
            ),
            "{:?}",
            target.status
        );
        assert!(
            g.stamp_ns.abs_diff(t.stamp_ns) <= 2 * frame_ns,
            "grounded on the frame at {} ns for a trigger at {} ns",
            g.stamp_ns,
            t.stamp_ns
        );
        assert_eq!(g.frame_seq, Some(g.stamp_ns / frame_ns));
    }

    // One tracked_targets per robot frame, in frame order.
    let robot_seqs: Vec<u64> = robot.iter().map(|f| f.seq).collect();
    let mut tracked_seqs: Vec<u64> = tracked.iter().filter_map(|t| t.frame_seq).collect();
    tracked_seqs.sort_unstable();
    assert_eq!(
        tracked_seqs, robot_seqs,
        "one tracked_targets per robot frame"
    );
    let tracked_at: BTreeMap<u64, &Targets> = tracked
        .iter()
        .filter_map(|t| t.frame_seq.map(|s| (s, t)))
        .collect();
    // From each grounding to the slot's next one, every frame has the slot: live after a
    // grounded target; once as `ambiguous`, then absent, after an ambiguous one.
    for (i, g) in grounded.iter().enumerate() {
        let target = &g.targets[0];
        let from = g.frame_seq.unwrap_or(0);
        let until = grounded[i + 1..]
            .iter()
            .find(|h| h.slot(target.slot).is_some())
            .and_then(|h| h.frame_seq)
            .unwrap_or(u64::MAX);
        let span: Vec<(u64, Option<&Target>)> = tracked_at
            .range(from + 1..=until.min(u64::MAX - 1))
            .map(|(s, t)| (*s, t.slot(target.slot)))
            .collect();
        assert!(!span.is_empty());
        if target.status == TargetStatus::Grounded {
            for (seq, t) in &span {
                let t = t.unwrap_or_else(|| panic!("frame {seq}: slot {} missing", target.slot));
                assert!(
                    matches!(
                        t.status,
                        TargetStatus::Tracked | TargetStatus::Held | TargetStatus::Lost
                    ),
                    "frame {seq}: {:?}",
                    t.status
                );
            }
        } else {
            assert_eq!(span[0].1.map(|t| t.status), Some(TargetStatus::Ambiguous));
            assert!(span[1..].iter().all(|(_, t)| t.is_none()));
        }
    }

    // One prompted frame per tracked frame, like the robot frame, changed only near the masks.
    let log = format!("{}\n{}", run.stdout, run.stderr);
    let renderer_log: Vec<&str> = log
        .lines()
        .filter(|l| l.contains("prompt-renderer") || l.contains("prompt_renderer"))
        .collect();
    let prompted_seqs: std::collections::BTreeSet<u64> = prompted.iter().map(|p| p.seq).collect();
    let missing: Vec<u64> = tracked_at
        .keys()
        .filter(|s| !prompted_seqs.contains(s))
        .copied()
        .collect();
    assert_eq!(
        prompted.len(),
        tracked.len(),
        "one prompted_image per frame; missing frames {missing:?}; renderer log:\n{}",
        renderer_log.join("\n")
    );
    let robot_at: BTreeMap<u64, &Image> = robot.iter().map(|f| (f.seq, f)).collect();
    let (mut drawn_frames, mut unchanged_frames) = (0, 0);
    for p in &prompted {
        let r = robot_at[&p.seq];
        assert_eq!(
            (p.width, p.height, p.stamp_ns, &p.frame_id),
            (r.width, r.height, r.stamp_ns, &r.frame_id)
        );
        let targets = tracked_at[&p.seq];
        let (r_rgb, p_rgb) = (r.to_rgb8()?, p.to_rgb8()?);
        assert_eq!(
            changes_away_from_masks(&r_rgb, &p_rgb, targets),
            0,
            "frame {}: pixels changed away from the masks",
            p.seq
        );
        if targets.targets.iter().any(|t| drawn(t.status)) {
            assert_ne!(
                r_rgb, p_rgb,
                "frame {}: a live target but nothing drawn",
                p.seq
            );
            drawn_frames += 1;
        } else {
            assert_eq!(
                r_rgb, p_rgb,
                "frame {}: nothing to draw, yet changed",
                p.seq
            );
            unchanged_frames += 1;
        }
    }
    eprintln!("prompted frames: {drawn_frames} with a prompt, {unchanged_frames} unchanged");
    assert!(drawn_frames > 0);

    // Grounding against the ground truth: measured and printed.
    let gt_robot = get("gt_robot_masks");
    let gt_ego = get("gt_ego_masks");
    for (t, (g, m)) in triggers.iter().zip(grounded.iter().zip(get("targets"))) {
        let ego_seq = match m.parameters.get("ego_seq") {
            Some(Parameter::Integer(s)) => *s as u64,
            _ => continue,
        };
        let seq_of = |m: &&&RecordedMessage| match m.parameters.get("seq") {
            Some(Parameter::Integer(s)) => Some(*s as u64),
            _ => None,
        };
        let object = gt_ego
            .iter()
            .find(|m| seq_of(m) == Some(ego_seq))
            .and_then(|m| match m.parameters.get("gaze_target") {
                Some(Parameter::String(s)) => Some(s.clone()),
                _ => None,
            });
        let (Some(object), Some(gt)) = (object, gt_robot.iter().find(|m| seq_of(m) == g.frame_seq))
        else {
            continue;
        };
        let Some((_, inside)) = gt_object_mask(gt, &object) else {
            continue;
        };
        let target = &g.targets[0];
        eprintln!(
            "trigger `{}` slot {}: scripted `{object}`, chose bbox {:?} ({}), IoU with it {:.3}",
            t.keyword,
            t.slot,
            target.bbox,
            target.status.as_str(),
            iou(&inside, &target.mask.to_bitmap())
        );
    }
    Ok(())
}

/// A recording that starts with bad and premature messages, followed by the demo's first 2.5 s
/// (one trigger).
fn write_bad_recording(path: &Path) -> Result<()> {
    let (demo, _) = RecordingReader::open(repo_root().join("recordings/demo.mcap"))?.read_all()?;
    let t0 = demo[0].log_time_ns;
    let mut writer = RecordingWriter::create(path)?;
    let params = |pairs: &[(&str, Parameter)]| -> MetadataParameters {
        pairs
            .iter()
            .map(|(k, v)| ((*k).to_owned(), v.clone()))
            .collect()
    };
    let int = Parameter::Integer;
    let s = |v: &str| Parameter::String(v.to_owned());
    let bad: Vec<(&str, MetadataParameters, ArrayRef)> = vec![
        // A trigger before any gaze: nothing to ground.
        (
            "trigger",
            params(&[("slot", int(0)), ("stamp_ns", int(0))]),
            Arc::new(StringArray::from(vec!["handover"])),
        ),
        // A trigger for a slot out of range.
        (
            "trigger",
            params(&[("slot", int(99)), ("stamp_ns", int(1))]),
            Arc::new(StringArray::from(vec!["handover"])),
        ),
        // Gaze with three coordinates, and one with NaN.
        (
            "gaze",
            params(&[("stamp_ns", int(1))]),
            Arc::new(Float32Array::from(vec![1.0, 2.0, 3.0])),
        ),
        (
            "gaze",
            params(&[("stamp_ns", int(2))]),
            Arc::new(Float32Array::from(vec![f32::NAN, 2.0])),
        ),
        // A "JPEG" that is not one, and a raw frame of the wrong length.
        (
            "robot_image",
            params(&[
                ("encoding", s("jpeg")),
                ("width", int(640)),
                ("height", int(480)),
                ("frame_id", s("robot_camera")),
                ("stamp_ns", int(3)),
                ("seq", int(1000)),
            ]),
            Arc::new(UInt8Array::from(vec![0xFFu8; 5000])),
        ),
        (
            "ego_image",
            params(&[
                ("encoding", s("rgb8")),
                ("width", int(512)),
                ("height", int(512)),
                ("frame_id", s("ego_camera")),
                ("stamp_ns", int(3)),
                ("seq", int(1000)),
            ]),
            Arc::new(UInt8Array::from(vec![7u8; 100])),
        ),
    ];
    for (i, (topic, parameters, array)) in bad.iter().enumerate() {
        writer.write(&MessageRecord {
            topic,
            source: "test/bad",
            log_time_ns: t0 + i as u64,
            publish_time_ns: t0 + i as u64,
            parameters,
            array: array.as_ref(),
        })?;
    }
    let keep = ["ego_image", "gaze", "robot_image", "trigger"];
    for m in demo.iter().filter(|m| keep.contains(&m.topic.as_str())) {
        let stamp = match m.parameters.get("stamp_ns") {
            Some(Parameter::Integer(s)) => *s as u64,
            _ => 0,
        };
        if stamp > 2_500_000_000 {
            continue;
        }
        writer.write(&MessageRecord {
            log_time_ns: m.log_time_ns + 1_000,
            ..m.as_record()
        })?;
    }
    writer.finish()?;
    Ok(())
}

#[test]
fn bad_and_premature_input_is_logged_and_dropped() -> Result<()> {
    let dir = tempfile::tempdir()?;
    let input = dir.path().join("bad.mcap");
    write_bad_recording(&input)?;
    let (messages, run) = run_graph(&input, dir.path(), 3)?;
    eprintln!(
        "dora run with bad input: {:.1} s",
        run.elapsed.as_secs_f64()
    );
    let log = format!("{}\n{}", run.stdout, run.stderr);
    for expected in [
        "trigger not grounded: no fixation",
        "trigger dropped",
        "gaze sample dropped",
        "robot frame dropped",
        "ego frame dropped",
    ] {
        assert!(log.contains(expected), "the log lacks `{expected}`");
    }
    let topics = by_topic(&messages);
    let count = |t: &str| topics.get(t).map_or(0, Vec::len);
    // The premature trigger is answered with no target (so the tracker need not wait for it);
    // the demo's trigger at 1.8 s was grounded.
    let answers: Vec<Targets> = decode_all("targets", &topics["targets"])?;
    assert_eq!(answers.len(), 2, "{answers:?}");
    assert!(answers[0].targets.is_empty(), "{:?}", answers[0]);
    assert_eq!(answers[1].targets.len(), 1, "{:?}", answers[1]);
    // Every good robot frame was tracked and prompted; the bad one was dropped everywhere.
    let good_frames = count("robot_image") - 1;
    let tracker_log: Vec<&str> = log
        .lines()
        .filter(|l| l.contains("mask-tracker") || l.contains("mask_tracker"))
        .collect();
    assert_eq!(
        count("tracked_targets"),
        good_frames,
        "tracked_targets per good robot frame; tracker log:\n{}",
        tracker_log.join("\n")
    );
    assert_eq!(count("prompted_image"), good_frames);
    Ok(())
}
