//! `gaze2act recording report`: what the stages did in a recorded session — per trigger the
//! fixation, the chosen target and (when the recording has ground truth) whether it is the
//! gazed object, per slot how the tracker fared, then the policy and robot side
//! ([`robot`]: chunks produced and accepted, commands the simulated G1 took, how close its
//! hands came to the target) — as `summary.md`, `summary.json` and PNGs a person can look at,
//! ending with one summary line of what went right and wrong.
//!
//! Reads the topics the demo dataflow records (`configs/demo.yml`): `trigger`, `targets` (from
//! `grounding`, with its informational metadata `keyword`, `trigger_stamp_ns`, `fixation`,
//! `ego_seq`, `tie_break`, `reason`), `tracked_targets`, `ego_image`, `prompted_image` and,
//! when present, `gt_robot_masks` / `gt_ego_masks` (sim-scene ground truth). Missing topics leave
//! their part of the report out.

mod robot;

use std::collections::{BTreeMap, BTreeSet};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use gaze2act_messages::image_crate::{Rgb, RgbImage};
use gaze2act_messages::{
    Image, ImageEncoding, Message, MetadataParameters, Parameter, Target, TargetStatus, Targets,
    Trigger,
};
use gaze2act_perception::Mask;
use gaze2act_recording::{RecordedMessage, RecordingReader};
use gaze2act_sim::LabelTable;
use serde_json::{Value, json};

/// How many frames after the grounded one the "shortly after the trigger" prompt frame is taken.
const FRAMES_AFTER: u64 = 3;

/// Arguments of `gaze2act recording report`.
#[derive(Debug, clap::Args)]
#[command(after_help = "Example:
  gaze2act recording report out/demo-output.mcap --out out/report

  gaze2act recording report out/demo-output.mcap --out out/report --scene configs/sim/scene-default.yml

Writes DIR/summary.md, DIR/summary.json and per trigger i:
  DIR/trigger-<i>-<keyword>-ego.png     the ego frame the fixation was on, the fixation ringed
  DIR/trigger-<i>-<keyword>-robot.png   the prompted robot frame a few frames after the trigger")]
pub struct ReportArgs {
    /// A recording of the perception stages (e.g. out/demo-output.mcap).
    pub file: PathBuf,
    /// Output folder (created if missing).
    #[arg(long)]
    pub out: PathBuf,
    /// The scene script the recording was made from (e.g. configs/sim/scene-default.yml): the
    /// objects' places, for how close the robot's hands came to them.
    #[arg(long)]
    pub scene: Option<PathBuf>,
}

/// One `targets` message from grounding, with its trigger metadata.
struct Grounded {
    targets: Targets,
    trigger_stamp_ns: Option<u64>,
    fixation: Option<(f64, f64)>,
    ego_seq: Option<u64>,
    tie_break: Option<String>,
    reason: Option<String>,
}

/// Ground-truth label image of one frame.
struct Labels {
    width: u32,
    height: u32,
    ids: Vec<u8>,
    table: LabelTable,
    gaze_target: Option<String>,
}

impl Labels {
    fn decode(topic: &str, m: &RecordedMessage) -> anyhow::Result<(u64, Self)> {
        let image = Image::decode(topic, m.array.as_ref(), &m.parameters)?;
        if image.encoding != ImageEncoding::Mono8 {
            bail!("{topic} seq {}: not mono8", image.seq);
        }
        let names = match m.parameters.get("labels") {
            Some(Parameter::ListString(n)) => n.clone(),
            _ => bail!("{topic} seq {}: no `labels` metadata", image.seq),
        };
        let table = LabelTable::from_names(names)
            .with_context(|| format!("{topic} seq {}: bad `labels`", image.seq))?;
        let gaze_target = string(&m.parameters, "gaze_target");
        Ok((
            image.seq,
            Self {
                width: image.width,
                height: image.height,
                ids: image.data,
                table,
                gaze_target,
            },
        ))
    }

    /// The object's mask (the object and its parts), `None` when it is not in the table.
    fn object_mask(&self, object: &str) -> Option<Mask> {
        let ids = self.table.ids_for(object);
        if ids.is_empty() {
            return None;
        }
        let w = self.width;
        Some(Mask::from_fn(self.width, self.height, |x, y| {
            ids.contains(&self.ids[(y * w + x) as usize])
        }))
    }

    /// Top-level objects of the scene (`cup_a` for `cup_a/body`, …; not the table, the
    /// background or the robot).
    fn objects(&self) -> Vec<String> {
        let mut objects: Vec<String> = self
            .table
            .names()
            .iter()
            .skip(1)
            .map(|n| n.split('/').next().unwrap_or(n).to_owned())
            .filter(|n| n != "table" && n != "g1")
            .collect();
        objects.dedup();
        objects.sort();
        objects.dedup();
        objects
    }

    /// The object (or `table`, `g1/…`, `background`) under pixel `(u, v)`.
    fn label_at(&self, (u, v): (f64, f64)) -> Option<String> {
        if u < 0.0 || v < 0.0 || u >= f64::from(self.width) || v >= f64::from(self.height) {
            return None;
        }
        let id = self.ids[(v as u32 * self.width + u as u32) as usize];
        self.table.name(id).map(str::to_owned)
    }

    /// The object `mask` overlaps best, with the IoU.
    fn best_object(&self, mask: &Mask) -> Option<(String, f32)> {
        self.objects()
            .into_iter()
            .filter_map(|o| self.object_mask(&o).map(|m| (o, m.iou(mask))))
            .max_by(|a, b| a.1.total_cmp(&b.1))
    }
}

fn string(params: &MetadataParameters, key: &str) -> Option<String> {
    match params.get(key) {
        Some(Parameter::String(s)) => Some(s.clone()),
        _ => None,
    }
}

pub(crate) fn uint(params: &MetadataParameters, key: &str) -> Option<u64> {
    match params.get(key) {
        Some(Parameter::Integer(i)) => u64::try_from(*i).ok(),
        _ => None,
    }
}

/// Everything the report reads, by topic.
#[derive(Default)]
struct Session {
    triggers: Vec<Trigger>,
    grounded: Vec<Grounded>,
    tracked: Vec<Targets>,
    ego: BTreeMap<u64, Image>,
    prompted: BTreeMap<u64, Image>,
    robot_seqs: BTreeSet<u64>,
    gt_robot: BTreeMap<u64, Labels>,
    gt_ego: BTreeMap<u64, Labels>,
    robot: robot::RobotSide,
    skipped: Vec<String>,
}

impl Session {
    fn read(path: &Path) -> anyhow::Result<Self> {
        let (messages, damage) = RecordingReader::open(path)
            .with_context(|| format!("cannot read recording `{}`", path.display()))?
            .read_all()?;
        let mut s = Self::default();
        if let Some(d) = damage {
            s.skipped.push(format!(
                "the file is damaged at byte {}: {}",
                d.offset, d.reason
            ));
        }
        for m in &messages {
            let (array, params, topic) = (m.array.as_ref(), &m.parameters, m.topic.as_str());
            let outcome: anyhow::Result<()> = (|| {
                if s.robot.take(m)? {
                    return Ok(());
                }
                match topic {
                    "trigger" => s.triggers.push(Trigger::decode(topic, array, params)?),
                    "targets" => s.grounded.push(Grounded {
                        targets: Targets::decode(topic, array, params)?,
                        trigger_stamp_ns: uint(params, "trigger_stamp_ns"),
                        fixation: match params.get("fixation") {
                            Some(Parameter::ListFloat(f)) if f.len() == 2 => Some((f[0], f[1])),
                            _ => None,
                        },
                        ego_seq: uint(params, "ego_seq"),
                        tie_break: string(params, "tie_break"),
                        reason: string(params, "reason"),
                    }),
                    "tracked_targets" => s.tracked.push(Targets::decode(topic, array, params)?),
                    "ego_image" => {
                        let image = Image::decode(topic, array, params)?;
                        s.ego.insert(image.seq, image);
                    }
                    "robot_image" => {
                        s.robot_seqs
                            .insert(Image::decode(topic, array, params)?.seq);
                    }
                    "prompted_image" => {
                        let image = Image::decode(topic, array, params)?;
                        s.prompted.insert(image.seq, image);
                    }
                    "gt_robot_masks" => {
                        let (seq, labels) = Labels::decode(topic, m)?;
                        s.gt_robot.insert(seq, labels);
                    }
                    "gt_ego_masks" => {
                        let (seq, labels) = Labels::decode(topic, m)?;
                        s.gt_ego.insert(seq, labels);
                    }
                    _ => {}
                }
                Ok(())
            })();
            if let Err(e) = outcome {
                s.skipped
                    .push(format!("{topic} message {}: {e:#}", m.sequence));
            }
        }
        s.tracked.sort_by_key(|t| t.frame_seq.unwrap_or(0));
        Ok(s)
    }

    /// The grounding of trigger `t` (by its stamp, else the next unused one of its slot).
    fn grounding_of(&self, t: &Trigger, used: &mut Vec<usize>) -> Option<usize> {
        let by_stamp = self
            .grounded
            .iter()
            .position(|g| g.trigger_stamp_ns == Some(t.stamp_ns));
        let found = by_stamp.or_else(|| {
            self.grounded.iter().enumerate().position(|(i, g)| {
                g.trigger_stamp_ns.is_none()
                    && !used.contains(&i)
                    && g.targets.slot(t.slot).is_some()
            })
        })?;
        used.push(found);
        Some(found)
    }
}

fn status_counts(targets: &[&Target]) -> BTreeMap<&'static str, u64> {
    let mut counts = BTreeMap::new();
    for t in targets {
        *counts.entry(t.status.as_str()).or_insert(0) += 1;
    }
    counts
}

/// Rings `at` on `image` (white ring with a dark outline, and a cross).
fn mark(image: &mut RgbImage, at: (f64, f64)) {
    let (w, h) = image.dimensions();
    let (cx, cy) = at;
    for y in 0..h {
        for x in 0..w {
            let d = ((x as f64 + 0.5 - cx).powi(2) + (y as f64 + 0.5 - cy).powi(2)).sqrt();
            let cross =
                ((x as f64 + 0.5 - cx).abs() < 1.0 || (y as f64 + 0.5 - cy).abs() < 1.0) && d < 6.0;
            if (11.0..14.0).contains(&d) || cross {
                image.put_pixel(x, y, Rgb([255, 40, 40]));
            } else if (10.0..11.0).contains(&d) || (14.0..15.0).contains(&d) {
                image.put_pixel(x, y, Rgb([255, 255, 255]));
            }
        }
    }
}

fn save(image: &Image, path: &Path, fixation: Option<(f64, f64)>) -> anyhow::Result<()> {
    let mut rgb = image.to_rgb8()?;
    if let Some(at) = fixation {
        mark(&mut rgb, at);
    }
    rgb.save(path)
        .with_context(|| format!("cannot write `{}`", path.display()))
}

fn slug(s: &str) -> String {
    s.chars()
        .map(|c| if c.is_ascii_alphanumeric() { c } else { '_' })
        .collect()
}

fn f3(v: f32) -> String {
    format!("{v:.3}")
}

pub fn run(args: ReportArgs) -> anyhow::Result<()> {
    let s = Session::read(&args.file)?;
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("cannot create `{}`", args.out.display()))?;
    let mut used = Vec::new();
    let mut triggers_json = Vec::new();
    let mut md = String::new();
    let _ = writeln!(md, "# Session report: `{}`\n", args.file.display());
    let _ = writeln!(
        md,
        "{} triggers, {} groundings, {} tracked frames, {} prompted frames{}.\n",
        s.triggers.len(),
        s.grounded.len(),
        s.tracked.len(),
        s.prompted.len(),
        if s.gt_robot.is_empty() {
            ", no ground truth"
        } else {
            ", with ground-truth masks"
        }
    );
    let _ = writeln!(
        md,
        "| # | keyword | slot | t (s) | on the gazed object? | fixation (ego px) | on (ego GT) | ego seq | robot seq | status | bbox | score | margin | gazed object (GT) | IoU with it | best-overlapping object | tracked / held / lost | mean tracked IoU |"
    );
    let _ = writeln!(
        md,
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"
    );
    // The session's clock: trigger times are shown from its first trigger.
    let t0 = s.triggers.iter().map(|t| t.stamp_ns).min().unwrap_or(0);
    let mut outcomes: Vec<robot::TriggerOutcome> = Vec::new();
    let mut problems: Vec<String> = Vec::new();
    for (i, t) in s.triggers.iter().enumerate() {
        let n = i + 1;
        let Some(gi) = s.grounding_of(t, &mut used) else {
            let _ = writeln!(
                md,
                "| {n} | {} | {} | {:.2} | ✗ | — | — | — | — | **not grounded** (see the grounding node's log) | | | | | | | | |",
                t.keyword,
                t.slot,
                seconds_since(t.stamp_ns, t0)
            );
            triggers_json.push(json!({
                "index": n, "keyword": t.keyword, "slot": t.slot,
                "trigger_stamp_s": t.stamp_ns as f64 * 1e-9, "grounded": false,
            }));
            problems.push(format!(
                "trigger {n} ({}, slot {}) was not grounded: read the grounding node's log",
                t.keyword, t.slot
            ));
            outcomes.push(robot::TriggerOutcome {
                index: n,
                keyword: t.keyword.clone(),
                slot: t.slot,
                stamp_ns: t.stamp_ns,
                gazed: None,
                chosen: None,
            });
            continue;
        };
        let g = &s.grounded[gi];
        let Some(target) = g.targets.slot(t.slot) else {
            continue;
        };
        let robot_seq = g.targets.frame_seq;
        // Ground truth: the object scripted as gazed at on the fixation's ego frame, its mask
        // in the grounded robot frame.
        let gt_object = g
            .ego_seq
            .and_then(|seq| s.gt_ego.get(&seq))
            .and_then(|l| l.gaze_target.clone());
        let fixated = g
            .ego_seq
            .and_then(|seq| s.gt_ego.get(&seq))
            .zip(g.fixation)
            .and_then(|(l, at)| l.label_at(at));
        let gt_frame = robot_seq.and_then(|seq| s.gt_robot.get(&seq));
        let chosen = Mask::from_rle(&target.mask);
        let iou = match (&gt_object, gt_frame) {
            (Some(object), Some(labels)) => labels.object_mask(object).map(|m| m.iou(&chosen)),
            _ => None,
        };
        let best = gt_frame.and_then(|l| l.best_object(&chosen));
        let chosen_object = best
            .as_ref()
            .filter(|(_, iou)| *iou > 0.0)
            .map(|(o, _)| o.clone());
        let on_gazed = gt_object
            .as_ref()
            .zip(gt_frame)
            .map(|(gazed, _)| chosen_object.as_ref() == Some(gazed));
        if on_gazed == Some(false) {
            let confidently = if target.status == TargetStatus::Ambiguous {
                "flagged ambiguous"
            } else {
                "not flagged ambiguous"
            };
            problems.push(format!(
                "trigger {n} ({}, slot {}): the wearer looked at {}, grounding chose {} (IoU {} \
                 with the gazed one; score {:.2}, margin {:.2}, {confidently})",
                t.keyword,
                t.slot,
                gt_object.as_deref().unwrap_or("?"),
                chosen_object.as_deref().unwrap_or("no object"),
                iou.map_or("—".to_owned(), f3),
                target.score,
                target.margin,
            ));
        }
        outcomes.push(robot::TriggerOutcome {
            index: n,
            keyword: t.keyword.clone(),
            slot: t.slot,
            stamp_ns: t.stamp_ns,
            gazed: gt_object.clone(),
            chosen: chosen_object.clone(),
        });
        // Tracking of this grounding: the frames after it until the slot's next grounding.
        let start = robot_seq.unwrap_or(0);
        let end = s.grounded[gi + 1..]
            .iter()
            .find(|h| h.targets.slot(t.slot).is_some())
            .and_then(|h| h.targets.frame_seq)
            .unwrap_or(u64::MAX);
        let span: Vec<(&Targets, &Target)> = s
            .tracked
            .iter()
            .filter(|m| m.frame_seq.is_some_and(|q| q > start && q <= end))
            .filter_map(|m| m.slot(t.slot).map(|x| (m, x)))
            .collect();
        let counts = status_counts(&span.iter().map(|(_, x)| *x).collect::<Vec<_>>());
        let tracked_ious: Vec<f32> = match &gt_object {
            Some(object) => span
                .iter()
                .filter(|(_, x)| x.status == TargetStatus::Tracked)
                .filter_map(|(m, x)| {
                    let labels = s.gt_robot.get(&m.frame_seq?)?;
                    Some(labels.object_mask(object)?.iou(&Mask::from_rle(&x.mask)))
                })
                .collect(),
            None => vec![],
        };
        let mean_tracked_iou = (!tracked_ious.is_empty())
            .then(|| tracked_ious.iter().sum::<f32>() / tracked_ious.len() as f32);
        // Pictures.
        let stem = format!("trigger-{n}-{}", slug(&t.keyword));
        let ego_png = match g.ego_seq.and_then(|seq| s.ego.get(&seq)) {
            Some(image) => {
                let path = args.out.join(format!("{stem}-ego.png"));
                save(image, &path, g.fixation)?;
                Some(path)
            }
            None => None,
        };
        let prompted = s
            .prompted
            .range(start.saturating_add(FRAMES_AFTER)..)
            .next()
            .or_else(|| s.prompted.range(start..).next())
            .map(|(_, image)| image);
        let robot_png = match prompted {
            Some(image) => {
                let path = args.out.join(format!("{stem}-robot.png"));
                save(image, &path, None)?;
                Some((path, image.seq))
            }
            None => None,
        };
        let b = target.bbox;
        let fmt_opt = |v: Option<f32>| v.map_or("—".to_owned(), f3);
        let _ = writeln!(
            md,
            "| {n} | {} | {} | {:.2} | {} | {} | {} | {} | {} | {}{} | [{}, {}, {}, {}] | {} | {} | {} | {} | {} | {} / {} / {} | {} |",
            t.keyword,
            t.slot,
            seconds_since(t.stamp_ns, t0),
            match on_gazed {
                Some(true) => "✓",
                Some(false) => "✗",
                None => "—",
            },
            g.fixation
                .map_or("—".to_owned(), |(u, v)| format!("({u:.1}, {v:.1})")),
            fixated.as_deref().unwrap_or("—"),
            g.ego_seq.map_or("—".to_owned(), |q| q.to_string()),
            robot_seq.map_or("—".to_owned(), |q| q.to_string()),
            target.status.as_str(),
            g.reason
                .as_ref()
                .map_or(String::new(), |r| format!(" ({r})")),
            b.x0,
            b.y0,
            b.x1,
            b.y1,
            f3(target.score),
            f3(target.margin),
            gt_object.as_deref().unwrap_or("—"),
            fmt_opt(iou),
            best.as_ref()
                .map_or("—".to_owned(), |(o, v)| format!("{o} ({v:.3})")),
            counts.get("tracked").unwrap_or(&0),
            counts.get("held").unwrap_or(&0),
            counts.get("lost").unwrap_or(&0),
            fmt_opt(mean_tracked_iou),
        );
        triggers_json.push(json!({
            "index": n,
            "keyword": t.keyword,
            "slot": t.slot,
            "trigger_stamp_s": t.stamp_ns as f64 * 1e-9,
            "grounded": true,
            "on_gazed_object": on_gazed,
            "chosen_object": chosen_object,
            "fixation": g.fixation.map(|(u, v)| [u, v]),
            "fixation_on_gt_label": fixated,
            "ego_seq": g.ego_seq,
            "robot_seq": robot_seq,
            "status": target.status.as_str(),
            "reason": g.reason,
            "tie_break": g.tie_break,
            "bbox": [b.x0, b.y0, b.x1, b.y1],
            "point": target.point.map(|p| [p.u, p.v]),
            "point_in_mask": target.point_in_mask,
            "score": target.score,
            "margin": target.margin,
            "gt_object": gt_object,
            "iou_with_gt_object": iou,
            "best_gt_object": best.as_ref().map(|(o, v)| json!({"object": o, "iou": v})),
            "tracking": {
                "frames": span.len(),
                "statuses": counts,
                "mean_iou_tracked_frames": mean_tracked_iou,
            },
            "images": {
                "ego": ego_png.as_ref().map(|p| p.display().to_string()),
                "robot": robot_png.as_ref().map(|(p, _)| p.display().to_string()),
                "robot_seq": robot_png.as_ref().map(|(_, q)| q),
            },
        }));
    }
    // Per slot over the whole session.
    let mut slots: BTreeMap<u8, Vec<&Target>> = BTreeMap::new();
    for m in &s.tracked {
        for t in &m.targets {
            slots.entry(t.slot).or_default().push(t);
        }
    }
    let first_grounded = s.grounded.iter().filter_map(|g| g.targets.frame_seq).min();
    let tracked_seqs: BTreeSet<u64> = s.tracked.iter().filter_map(|m| m.frame_seq).collect();
    let after_first: Vec<u64> = s
        .robot_seqs
        .iter()
        .copied()
        .filter(|q| first_grounded.is_some_and(|f| *q > f))
        .collect();
    let coverage = json!({
        "robot_frames_after_first_grounding": after_first.len(),
        "with_tracked_targets": after_first.iter().filter(|q| tracked_seqs.contains(q)).count(),
        "with_prompted_image": after_first.iter().filter(|q| s.prompted.contains_key(q)).count(),
    });
    let _ = writeln!(
        md,
        "\nt: seconds after the first trigger. GT columns: the ground-truth label under the fixation in the ego frame; the object the \
         scene script has the wearer look at on that frame, its ground-truth mask in the grounded robot frame, and the object the chosen mask \
         overlaps most. Tracking columns count the frames after each grounding until the slot's \
         next one.\n"
    );
    let _ = writeln!(md, "## Slots over the session\n");
    let _ = writeln!(
        md,
        "| slot | frames present | tracked | held | lost | ambiguous |"
    );
    let _ = writeln!(md, "|---|---|---|---|---|---|");
    let mut slots_json = Vec::new();
    for (slot, list) in &slots {
        let c = status_counts(list);
        let get = |k: &str| *c.get(k).unwrap_or(&0);
        let _ = writeln!(
            md,
            "| {slot} | {} | {} | {} | {} | {} |",
            list.len(),
            get("tracked"),
            get("held"),
            get("lost"),
            get("ambiguous")
        );
        slots_json.push(json!({ "slot": slot, "frames_present": list.len(), "statuses": c }));
    }
    let _ = writeln!(
        md,
        "\nRobot frames after the first grounding: {}; with `tracked_targets`: {}; with \
         `prompted_image`: {}.",
        coverage["robot_frames_after_first_grounding"],
        coverage["with_tracked_targets"],
        coverage["with_prompted_image"]
    );
    // The policy and robot side, then what went wrong, then one line for it all.
    let places = match &args.scene {
        Some(path) => Some(robot::Places::load(path)?),
        None => None,
    };
    let robot = robot::section(&s.robot, &outcomes, places.as_ref());
    if !s.robot.is_empty() {
        let _ = writeln!(md, "\n{}", robot.markdown);
        problems.extend(robot.problems.iter().cloned());
    }
    let with_gt: Vec<&robot::TriggerOutcome> =
        outcomes.iter().filter(|o| o.gazed.is_some()).collect();
    let mut line: Vec<String> = Vec::new();
    if with_gt.is_empty() {
        line.push(format!("{} triggers (no ground truth)", s.triggers.len()));
    } else {
        line.push(format!(
            "{}/{} triggers on the gazed object",
            with_gt.iter().filter(|o| o.chosen == o.gazed).count(),
            with_gt.len()
        ));
    }
    if !s.robot.is_empty() {
        line.extend(robot.summary.iter().cloned());
    }
    let summary_line = line.join("; ");
    let _ = writeln!(md, "\n## What went wrong\n");
    if problems.is_empty() {
        let _ = writeln!(md, "Nothing the report can check.");
    }
    for p in &problems {
        let _ = writeln!(md, "- {p}");
    }
    let _ = writeln!(md, "\n**Summary:** {summary_line}.");
    if !s.skipped.is_empty() {
        let _ = writeln!(md, "\n## Messages that did not decode\n");
        for line in &s.skipped {
            let _ = writeln!(md, "- {line}");
        }
    }
    let summary: Value = json!({
        "file": args.file.display().to_string(),
        "triggers": triggers_json,
        "slots": slots_json,
        "tracked_frames": s.tracked.len(),
        "prompted_frames": s.prompted.len(),
        "coverage": coverage,
        "policy_and_robot": (!s.robot.is_empty()).then_some(&robot.json),
        "problems": problems,
        "summary": summary_line,
        "undecodable": s.skipped,
    });
    let md_path = args.out.join("summary.md");
    std::fs::write(&md_path, &md).with_context(|| format!("writing {}", md_path.display()))?;
    let json_path = args.out.join("summary.json");
    std::fs::write(&json_path, format!("{:#}\n", summary))
        .with_context(|| format!("writing {}", json_path.display()))?;
    print!("{md}");
    eprintln!(
        "\nwrote {} and {} (+ PNGs) in {}",
        md_path.display(),
        json_path.display(),
        args.out.display()
    );
    println!("\nsummary: {summary_line}");
    Ok(())
}

/// Seconds of `stamp_ns` after `t0_ns` (0 before it).
fn seconds_since(stamp_ns: u64, t0_ns: u64) -> f64 {
    stamp_ns.saturating_sub(t0_ns) as f64 * 1e-9
}
