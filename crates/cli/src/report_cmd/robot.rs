//! The policy and robot side of a session report: the chunks the policy produced, what the
//! actuator did with them, the commands the simulated robot took, and how close its hands came
//! to the object each trigger addressed.
//!
//! Reads `action_chunk` (the policy), `robot_state` (g1-actuator: `chunks_accepted`,
//! `chunks_rejected`, `last_rejection`) and `sim_robot_state` (g1-sim: `arm_sdk_ok`,
//! `hand_cmd_ok`, `arm_sdk_weight`, `left_hand_m`, `right_hand_m`). Hand distances need the
//! scene's object positions (`--scene`, the scene script the recording was made from).

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::Context as _;
use gaze2act_messages::{ActionChunk, Message as _, MetadataParameters, Parameter, RobotState};
use gaze2act_recording::RecordedMessage;
use gaze2act_sim::{G1_FILE_PELVIS_Z, SceneConfig};
use serde_json::{Value, json};

use super::uint;

/// The topics read here.
pub const ACTION_CHUNK: &str = "action_chunk";
pub const ACTUATOR_STATE: &str = "robot_state";
pub const SIM_STATE: &str = "sim_robot_state";

/// One `sim_robot_state` sample.
#[derive(Debug, Clone)]
struct SimSample {
    stamp_ns: u64,
    /// Left, right hand points in g1-sim's frame, metres.
    hands: [[f64; 3]; 2],
    arm_sdk_ok: u64,
    hand_cmd_ok: u64,
    weight: f64,
}

/// What the actuator last said about the chunks.
#[derive(Debug, Clone, Default)]
struct ActuatorCounts {
    states: u64,
    accepted: u64,
    rejected: u64,
    last_rejection: Option<String>,
}

/// The robot side of a recording.
#[derive(Debug, Default)]
pub struct RobotSide {
    chunk_stamps: Vec<u64>,
    actuator: ActuatorCounts,
    sim: Vec<SimSample>,
}

fn point(params: &MetadataParameters, key: &str) -> Option<[f64; 3]> {
    match params.get(key) {
        Some(Parameter::ListFloat(v)) if v.len() == 3 && v.iter().all(|x| x.is_finite()) => {
            Some([v[0], v[1], v[2]])
        }
        _ => None,
    }
}

impl RobotSide {
    /// Takes one message if it is of a topic read here; `Ok(false)` otherwise.
    pub fn take(&mut self, m: &RecordedMessage) -> anyhow::Result<bool> {
        let (topic, array, params) = (m.topic.as_str(), m.array.as_ref(), &m.parameters);
        match topic {
            ACTION_CHUNK => {
                let chunk = ActionChunk::decode(topic, array, params)?;
                self.chunk_stamps.push(chunk.stamp_ns);
            }
            ACTUATOR_STATE => {
                RobotState::decode(topic, array, params)?;
                let a = &mut self.actuator;
                a.states += 1;
                a.accepted = a.accepted.max(uint(params, "chunks_accepted").unwrap_or(0));
                a.rejected = a.rejected.max(uint(params, "chunks_rejected").unwrap_or(0));
                if let Some(Parameter::String(r)) = params.get("last_rejection") {
                    a.last_rejection = Some(r.clone());
                }
            }
            SIM_STATE => {
                let state = RobotState::decode(topic, array, params)?;
                let hands = point(params, "left_hand_m").zip(point(params, "right_hand_m"));
                let Some((left, right)) = hands else {
                    anyhow::bail!("{topic}: no `left_hand_m`/`right_hand_m` metadata");
                };
                self.sim.push(SimSample {
                    stamp_ns: state.stamp_ns,
                    hands: [left, right],
                    arm_sdk_ok: uint(params, "arm_sdk_ok").unwrap_or(0),
                    hand_cmd_ok: uint(params, "hand_cmd_ok").unwrap_or(0),
                    weight: match params.get("arm_sdk_weight") {
                        Some(Parameter::Float(w)) => *w,
                        _ => 0.0,
                    },
                });
            }
            _ => return Ok(false),
        }
        Ok(true)
    }

    /// Whether the recording has any of the policy and robot topics.
    pub fn is_empty(&self) -> bool {
        self.chunk_stamps.is_empty() && self.actuator.states == 0 && self.sim.is_empty()
    }

    pub fn chunks(&self) -> usize {
        self.chunk_stamps.len()
    }

    /// `rt/arm_sdk` commands g1-sim took over the session.
    pub fn arm_sdk_received(&self) -> u64 {
        self.sim.iter().map(|s| s.arm_sdk_ok).max().unwrap_or(0)
    }

    /// How far the hands went (each its largest distance from where it started), metres.
    fn hand_travel(&self) -> [f64; 2] {
        let Some(first) = self.sim.first() else {
            return [0.0; 2];
        };
        std::array::from_fn(|h| {
            self.sim
                .iter()
                .map(|s| dist3(s.hands[h], first.hands[h]))
                .fold(0.0, f64::max)
        })
    }
}

/// Where the scene put its objects and the robot (from the scene script).
pub struct Places {
    objects: BTreeMap<String, [f64; 2]>,
    /// g1-sim's frame → the scene's world: pelvis position and yaw.
    pelvis: [f64; 3],
    yaw_rad: f64,
}

impl Places {
    pub fn load(path: &Path) -> anyhow::Result<Self> {
        let scene = SceneConfig::from_yaml_file(path)
            .with_context(|| format!("cannot read the scene script `{}`", path.display()))?;
        Ok(Self {
            objects: scene
                .objects
                .iter()
                .map(|o| (o.name.clone(), o.pos))
                .collect(),
            pelvis: scene.robot.pelvis_pos,
            yaw_rad: scene.robot.yaw_deg.to_radians(),
        })
    }

    /// A g1-sim point in the scene's world frame.
    fn world(&self, p: [f64; 3]) -> [f64; 3] {
        let (x, y, z) = (p[0], p[1], p[2] - G1_FILE_PELVIS_Z);
        let (s, c) = self.yaw_rad.sin_cos();
        [
            self.pelvis[0] + c * x - s * y,
            self.pelvis[1] + s * x + c * y,
            self.pelvis[2] + z,
        ]
    }
}

fn dist3(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

/// A trigger as the perception part of the report saw it.
pub struct TriggerOutcome {
    pub index: usize,
    pub keyword: String,
    pub slot: u8,
    pub stamp_ns: u64,
    /// The object the wearer looked at (ground truth), and the one grounding chose.
    pub gazed: Option<String>,
    pub chosen: Option<String>,
}

/// How close a hand came to an object after a trigger (distances in the table plane).
#[derive(Debug, Clone)]
pub struct Reach {
    pub object: String,
    pub hand: &'static str,
    pub start_m: f64,
    pub closest_m: f64,
    /// Seconds after the trigger the hand was closest.
    pub at_s: f64,
}

impl Reach {
    fn json(&self) -> Value {
        json!({
            "object": self.object, "hand": self.hand, "start_m": self.start_m,
            "closest_m": self.closest_m, "closest_after_s": self.at_s,
        })
    }

    pub fn describe(&self) -> String {
        format!(
            "the {} hand came within {:.0} cm of {} (from {:.0} cm)",
            self.hand,
            self.closest_m * 100.0,
            self.object,
            self.start_m * 100.0
        )
    }
}

/// The samples from `from_ns` up to `to_ns`, and the closest approach of either hand to `object`.
fn reach(
    samples: &[SimSample],
    places: &Places,
    object: &str,
    from_ns: u64,
    to_ns: u64,
) -> Option<Reach> {
    let target = places.objects.get(object)?;
    let window: Vec<&SimSample> = samples
        .iter()
        .filter(|s| s.stamp_ns >= from_ns && s.stamp_ns < to_ns)
        .collect();
    let first = window.first()?;
    let planar = |s: &SimSample, h: usize| {
        let p = places.world(s.hands[h]);
        ((p[0] - target[0]).powi(2) + (p[1] - target[1]).powi(2)).sqrt()
    };
    (0..2)
        .filter_map(|h| {
            let (at, closest) = window
                .iter()
                .map(|s| (s.stamp_ns, planar(s, h)))
                .min_by(|a, b| a.1.total_cmp(&b.1))?;
            Some(Reach {
                object: object.to_owned(),
                hand: if h == 0 { "left" } else { "right" },
                start_m: planar(first, h),
                closest_m: closest,
                at_s: at.saturating_sub(from_ns) as f64 * 1e-9,
            })
        })
        // The hand that moved toward it most.
        .max_by(|a, b| (a.start_m - a.closest_m).total_cmp(&(b.start_m - b.closest_m)))
}

/// The robot section: markdown, JSON, the phrases of the summary line, and problems found.
pub struct Section {
    pub markdown: String,
    pub json: Value,
    pub summary: Vec<String>,
    pub problems: Vec<String>,
}

pub fn section(side: &RobotSide, triggers: &[TriggerOutcome], places: Option<&Places>) -> Section {
    use std::fmt::Write as _;
    let mut md = String::new();
    let mut summary = Vec::new();
    let mut problems = Vec::new();
    let a = &side.actuator;
    let arm_sdk = side.arm_sdk_received();
    let hand_cmds = side.sim.iter().map(|s| s.hand_cmd_ok).max().unwrap_or(0);
    let peak_weight = side.sim.iter().map(|s| s.weight).fold(0.0, f64::max);
    let travel = side.hand_travel();
    let _ = writeln!(md, "## Policy and robot\n");
    let _ = writeln!(
        md,
        "- policy: **{}** action chunks (`action_chunk`)",
        side.chunks()
    );
    let _ = writeln!(
        md,
        "- g1-actuator: {} accepted, {} refused{} ({} `robot_state` messages)",
        a.accepted,
        a.rejected,
        a.last_rejection
            .as_ref()
            .map_or(String::new(), |r| format!("; last refusal: {r}")),
        a.states
    );
    let _ = writeln!(
        md,
        "- g1-sim: {arm_sdk} `rt/arm_sdk` and {hand_cmds} Dex3 commands taken, arm_sdk weight up \
         to {peak_weight:.2}; the hands moved up to {:.1} cm (left) and {:.1} cm (right) from \
         where they started ({} `sim_robot_state` messages)",
        travel[0] * 100.0,
        travel[1] * 100.0,
        side.sim.len()
    );
    summary.push(format!(
        "{} chunks ({} accepted by the actuator)",
        side.chunks(),
        a.accepted
    ));
    summary.push(format!("{arm_sdk} arm commands reached the simulated G1"));
    if side.chunks() == 0 {
        problems.push(
            "the policy produced no action chunk: read the policy node's log (frame and robot \
             state on different clocks? no checkpoint?)"
                .to_owned(),
        );
    } else if a.accepted == 0 && a.states > 0 {
        problems.push(format!(
            "the actuator accepted none of the {} chunks{}",
            side.chunks(),
            a.last_rejection
                .as_ref()
                .map_or(String::new(), |r| format!(": {r}"))
        ));
    }
    if !side.sim.is_empty() && arm_sdk == 0 {
        problems.push(
            "g1-sim received no rt/arm_sdk command: the actuator never engaged, or DDS never \
             connected the two"
                .to_owned(),
        );
    }

    let mut reaches_json = Vec::new();
    match places {
        None => {
            let _ = writeln!(
                md,
                "\nHand distances to the targets need the scene script (`--scene`)."
            );
        }
        Some(places) if !side.sim.is_empty() => {
            let _ = writeln!(
                md,
                "\nAfter each trigger of slot 0 (the object to manipulate), until the next one: \
                 how close the hand that moved toward it most came, in the table plane. The \
                 robot camera frames are replayed, so the policy does not see its own arm move: \
                 this is the replayed session's open-loop response, not a task success rate.\n"
            );
            let _ = writeln!(
                md,
                "| # | keyword | gazed object | hand to gazed | chosen object | hand to chosen |"
            );
            let _ = writeln!(md, "|---|---|---|---|---|---|");
            let slot0: Vec<&TriggerOutcome> = triggers.iter().filter(|t| t.slot == 0).collect();
            for (k, t) in slot0.iter().enumerate() {
                let until = slot0.get(k + 1).map_or(u64::MAX, |n| n.stamp_ns);
                let of = |o: &Option<String>| {
                    o.as_deref()
                        .and_then(|o| reach(&side.sim, places, o, t.stamp_ns, until))
                };
                let (to_gazed, to_chosen) = (of(&t.gazed), of(&t.chosen));
                let cell = |r: &Option<Reach>| {
                    r.as_ref().map_or("—".to_owned(), |r| {
                        format!(
                            "{}: {:.1} → {:.1} cm",
                            r.hand,
                            r.start_m * 100.0,
                            r.closest_m * 100.0
                        )
                    })
                };
                let _ = writeln!(
                    md,
                    "| {} | {} | {} | {} | {} | {} |",
                    t.index,
                    t.keyword,
                    t.gazed.as_deref().unwrap_or("—"),
                    cell(&to_gazed),
                    t.chosen.as_deref().unwrap_or("—"),
                    cell(&to_chosen)
                );
                reaches_json.push(json!({
                    "trigger": t.index,
                    "to_gazed": to_gazed.as_ref().map(Reach::json),
                    "to_chosen": to_chosen.as_ref().map(Reach::json),
                }));
                // The summary speaks of the session's last slot-0 trigger.
                if k + 1 == slot0.len()
                    && let Some(r) = to_chosen.as_ref().or(to_gazed.as_ref())
                {
                    summary.push(r.describe());
                }
            }
        }
        Some(_) => {}
    }
    let json = json!({
        "action_chunks": side.chunks(),
        "actuator": {
            "robot_states": a.states, "chunks_accepted": a.accepted,
            "chunks_rejected": a.rejected, "last_rejection": a.last_rejection,
        },
        "g1_sim": {
            "states": side.sim.len(), "arm_sdk_received": arm_sdk,
            "hand_commands_received": hand_cmds, "peak_arm_sdk_weight": peak_weight,
            "hand_travel_m": travel,
        },
        "reaches": reaches_json,
    });
    Section {
        markdown: md,
        json,
        summary,
        problems,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn places() -> Places {
        Places {
            objects: BTreeMap::from([("cup_b".to_owned(), [0.6, 0.0])]),
            pelvis: [0.0, 0.0, G1_FILE_PELVIS_Z],
            yaw_rad: 0.0,
        }
    }

    fn sample(stamp_ns: u64, right_x: f64, arm_sdk_ok: u64) -> SimSample {
        SimSample {
            stamp_ns,
            hands: [[0.2, 0.3, 0.8], [right_x, 0.0, 0.8]],
            arm_sdk_ok,
            hand_cmd_ok: 0,
            weight: 1.0,
        }
    }

    #[test]
    fn the_hand_that_moves_toward_the_target_is_reported() {
        let side = RobotSide {
            chunk_stamps: vec![1, 2, 3],
            actuator: ActuatorCounts {
                states: 10,
                accepted: 3,
                ..ActuatorCounts::default()
            },
            sim: vec![
                sample(0, 0.2, 0),
                sample(1_000, 0.4, 50),
                sample(2_000, 0.55, 100),
            ],
        };
        let trigger = TriggerOutcome {
            index: 1,
            keyword: "handover".into(),
            slot: 0,
            stamp_ns: 0,
            gazed: Some("cup_b".into()),
            chosen: Some("cup_b".into()),
        };
        let s = section(&side, &[trigger], Some(&places()));
        assert!(s.problems.is_empty(), "{:?}", s.problems);
        let last = s.summary.last().expect("a reach");
        assert!(
            last.contains("right hand came within 5 cm of cup_b (from 40 cm)"),
            "{last}"
        );
        assert!(s.summary[1].contains("100 arm commands"));
    }

    #[test]
    fn a_silent_chain_is_a_problem() {
        let side = RobotSide {
            sim: vec![sample(0, 0.2, 0)],
            ..RobotSide::default()
        };
        let s = section(&side, &[], None);
        assert_eq!(s.problems.len(), 2, "{:?}", s.problems);
        assert!(s.problems[0].contains("no action chunk"));
        assert!(s.problems[1].contains("no rt/arm_sdk"));
    }

    #[test]
    fn the_scene_pose_of_the_robot_is_applied() {
        let p = Places {
            yaw_rad: std::f64::consts::FRAC_PI_2,
            pelvis: [1.0, 0.0, 0.9],
            ..places()
        };
        let w = p.world([0.5, 0.0, G1_FILE_PELVIS_Z]);
        assert!((w[0] - 1.0).abs() < 1e-12 && (w[1] - 0.5).abs() < 1e-12);
        assert!((w[2] - 0.9).abs() < 1e-12);
    }
}
