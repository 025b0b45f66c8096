//! The grounding node's event loop: remember frames and gaze, ground on each trigger.

use std::sync::Arc;
use std::time::Instant;

use anyhow::Context;
use dora_node_api::dora_core::config::DataId;
use dora_node_api::{DoraNode, Event, EventStream};
use gaze2act_messages::{
    Encoded, Gaze, Image, Message, MetadataParameters, Parameter, Target, TargetStatus, Targets,
    Trigger,
};
use gaze2act_node_env::events::{Next, next_in_arrival_order};
use gaze2act_perception::{Cameras, Grounder, Grounding};

use crate::config::NodeConfig;
use crate::prepared::{PreparedFrame, PreparedRobot};
use crate::session::{Selection, Session};

pub const EGO_IMAGE: &str = "ego_image";
pub const GAZE: &str = "gaze";
pub const ROBOT_IMAGE: &str = "robot_image";
pub const TRIGGER: &str = "trigger";
pub const TARGETS: &str = "targets";

/// Runs until `Stop` or the end of the event stream. Bad input is logged and dropped; only a
/// failing send (or backends that cannot be built) stops the node.
pub fn run(mut node: DoraNode, mut events: EventStream, config: &NodeConfig) -> anyhow::Result<()> {
    let grounder = Arc::new(
        Grounder::new(config.perception.grounding.clone())
            .context("cannot build the grounding backends")?,
    );
    let prepared = PreparedRobot::start(Arc::clone(&grounder), config.max_prepared_lag);
    let mut session = Session::new(config.session.clone(), config.perception.fixation.clone());
    let output = DataId::from(TARGETS.to_owned());
    tracing::info!(
        config = ?config.config_path,
        session = ?config.session,
        "grounding ready"
    );
    let (mut sent, mut skipped) = (0u64, 0u64);
    loop {
        let event = match next_in_arrival_order(&mut events, None) {
            Next::Event(event) => event,
            Next::TimedOut => continue,
            Next::Ended => break,
        };
        match event {
            Event::Input { id, metadata, data } => {
                let array = data.as_array().as_ref();
                let params = &metadata.parameters;
                match id.as_str() {
                    EGO_IMAGE => match Image::decode(EGO_IMAGE, array, params) {
                        Ok(frame) => session.push_ego(frame),
                        Err(e) => tracing::warn!(error = %e, "ego frame dropped"),
                    },
                    GAZE => match Gaze::decode(GAZE, array, params) {
                        Ok(gaze) => {
                            if !session.push_gaze(&gaze) {
                                tracing::trace!(
                                    ?gaze,
                                    "gaze sample ignored (low confidence or out of order)"
                                );
                            }
                        }
                        Err(e) => tracing::warn!(error = %e, "gaze sample dropped"),
                    },
                    ROBOT_IMAGE => match Image::decode(ROBOT_IMAGE, array, params) {
                        Ok(frame) => {
                            if let Some(p) = &prepared {
                                p.offer(&frame);
                            }
                            session.push_robot(frame)
                        }
                        Err(e) => tracing::warn!(error = %e, "robot frame dropped"),
                    },
                    TRIGGER => match Trigger::decode(TRIGGER, array, params) {
                        Ok(trigger) => match on_trigger(
                            &grounder,
                            &session,
                            ready_frame(prepared.as_ref(), &session, config).as_deref(),
                            &trigger,
                        ) {
                            Some(message) => {
                                gaze2act_node_env::send(
                                    &mut node,
                                    &output,
                                    message.parameters,
                                    message.array,
                                )?;
                                sent += 1;
                            }
                            None => skipped += 1,
                        },
                        Err(e) => {
                            skipped += 1;
                            tracing::warn!(error = %e, "trigger dropped");
                        }
                    },
                    other => tracing::warn!(input = other, "ignoring unexpected input"),
                }
            }
            Event::InputClosed { id } => tracing::debug!(input = %id, "input closed"),
            Event::Stop(_) => break,
            Event::Error(e) => tracing::warn!(error = %e, "dora event error"),
            other => tracing::debug!(event = ?other, "ignoring event"),
        }
    }
    tracing::info!(
        sent,
        skipped,
        ego_buffered = session.ego_frames(),
        "grounding finished"
    );
    Ok(())
}

/// The prepared robot frame, when it is at most `MAX_PREPARED_LAG_S` older than the latest.
fn ready_frame(
    prepared: Option<&PreparedRobot>,
    session: &Session,
    config: &NodeConfig,
) -> Option<Arc<PreparedFrame>> {
    let ready = prepared?.latest()?;
    let latest = session.latest_robot()?;
    let lag = latest.stamp_ns.saturating_sub(ready.frame.stamp_ns);
    (u128::from(lag) <= config.max_prepared_lag.as_nanos()).then_some(ready)
}

/// Grounds one trigger, in the prepared robot frame when there is one; `None` (with the
/// reason logged) when it cannot.
fn on_trigger(
    grounder: &Grounder,
    session: &Session,
    ready: Option<&PreparedFrame>,
    trigger: &Trigger,
) -> Option<Encoded> {
    let (keyword, slot) = (trigger.keyword.as_str(), trigger.slot);
    let selection = match ready {
        Some(r) => session.select_with(trigger, &r.frame),
        None => session.select(trigger),
    };
    let selection = match selection {
        Ok(s) => s,
        Err(missing) => {
            tracing::warn!(
                keyword,
                slot,
                stamp_ns = trigger.stamp_ns,
                "trigger not grounded: {missing}"
            );
            return not_grounded(trigger, &missing.to_string());
        }
    };
    let decoded = selection
        .ego
        .to_rgb8()
        .map_err(|e| format!("ego frame seq {}: {e}", selection.ego.seq))
        .and_then(|ego| {
            selection
                .robot
                .to_rgb8()
                .map(|robot| (ego, robot))
                .map_err(|e| format!("robot frame seq {}: {e}", selection.robot.seq))
        });
    let (ego, robot) = match decoded {
        Ok(pair) => pair,
        Err(reason) => {
            tracing::warn!(keyword, slot, "trigger not grounded: {reason}");
            return not_grounded(trigger, &reason);
        }
    };
    let started = Instant::now();
    let features = ready.map(|r| &r.features);
    // Both frames' camera geometry, where their sources send it: the scene is then matched on
    // the table plane (docs/ARCHITECTURE.md, "Grounding").
    let cameras = selection
        .ego
        .camera
        .zip(selection.robot.camera)
        .map(|(ego, robot)| Cameras { ego, robot });
    let grounding = match grounder.ground_with_matches(
        &ego,
        selection.fixation.point,
        &robot,
        features,
        cameras.as_ref(),
    ) {
        Ok(g) => g,
        Err(e) => {
            tracing::error!(keyword, slot, fixation = ?selection.fixation.point, "grounding failed: {e}");
            return not_grounded(trigger, &format!("grounding failed: {e}"));
        }
    };
    let took_ms = started.elapsed().as_secs_f64() * 1e3;
    if let Some(reason) = &grounding.reason {
        tracing::warn!(
            keyword,
            slot,
            score = grounding.score,
            margin = grounding.margin,
            "ambiguous target (sent as `ambiguous`, not to be acted on): {reason}"
        );
    }
    tracing::info!(
        keyword,
        slot,
        ego_seq = selection.ego.seq,
        ego_by_seq = selection.ego_by_seq,
        robot_seq = selection.robot.seq,
        fixation = ?(selection.fixation.point.u, selection.fixation.point.v),
        bbox = ?(grounding.bbox.x0, grounding.bbox.y0, grounding.bbox.x1, grounding.bbox.y1),
        score = grounding.score,
        margin = grounding.margin,
        tie_break = %grounding.tie_break.describe(),
        robot_features_ready = features.is_some(),
        took_ms,
        "grounded"
    );
    match targets_message(trigger, &selection, &grounding) {
        Ok(message) => Some(message),
        Err(e) => {
            tracing::error!(keyword, slot, "cannot encode the target: {e:#}");
            None
        }
    }
}

/// The answer to a trigger that could not be grounded: no targets, with the trigger's
/// `keyword`, `slot` and the `reason` (and the contract's `trigger_stamp_ns`), so that downstream stages waiting
/// for this trigger's answer go on at once instead of timing out.
fn not_grounded(trigger: &Trigger, reason: &str) -> Option<Encoded> {
    let empty = Targets {
        targets: Vec::new(),
        stamp_ns: trigger.stamp_ns,
        frame_seq: None,
        trigger_stamp_ns: Some(trigger.stamp_ns),
    };
    match empty.encode() {
        Ok(mut message) => {
            for (key, value) in [
                ("keyword", Parameter::String(trigger.keyword.clone())),
                ("slot", int(u64::from(trigger.slot))),
                ("reason", Parameter::String(reason.to_owned())),
            ] {
                message.parameters.insert(key.into(), value);
            }
            Some(message)
        }
        Err(e) => {
            tracing::error!("cannot encode the not-grounded answer: {e}");
            None
        }
    }
}

/// The `targets` message of one grounding: one target (the trigger's slot) on the robot frame
/// it was grounded in, plus informational metadata about the trigger (see README).
pub fn targets_message(
    trigger: &Trigger,
    selection: &Selection<'_>,
    grounding: &Grounding,
) -> anyhow::Result<Encoded> {
    let robot = selection.robot;
    let target = Target {
        slot: trigger.slot,
        status: if grounding.ambiguous {
            TargetStatus::Ambiguous
        } else {
            TargetStatus::Grounded
        },
        mask: grounding.mask.to_rle().context("mask")?,
        bbox: grounding.bbox,
        point: Some(grounding.point),
        point_in_mask: grounding.point_in_mask,
        score: grounding.score,
        margin: grounding.margin,
        stamp_ns: robot.stamp_ns,
    };
    let targets = Targets {
        targets: vec![target],
        stamp_ns: robot.stamp_ns,
        frame_seq: Some(robot.seq),
        trigger_stamp_ns: Some(trigger.stamp_ns),
    };
    let mut message = targets.encode()?;
    add_trigger_metadata(&mut message.parameters, trigger, selection, grounding);
    Ok(message)
}

fn int(v: u64) -> Parameter {
    Parameter::Integer(i64::try_from(v).unwrap_or(i64::MAX))
}

/// Which trigger and fixation produced a `targets` message (for logs, recordings and reports;
/// consumers of the contract need none of it).
fn add_trigger_metadata(
    params: &mut MetadataParameters,
    trigger: &Trigger,
    selection: &Selection<'_>,
    grounding: &Grounding,
) {
    let f = &selection.fixation;
    let entries = [
        ("keyword", Parameter::String(trigger.keyword.clone())),
        (
            "fixation",
            Parameter::ListFloat(vec![f64::from(f.point.u), f64::from(f.point.v)]),
        ),
        ("fixation_end_ns", int(f.end_ns)),
        ("ego_seq", int(selection.ego.seq)),
        ("ego_stamp_ns", int(selection.ego.stamp_ns)),
        (
            "tie_break",
            Parameter::String(grounding.tie_break.describe()),
        ),
        ("candidates", int(grounding.candidates as u64)),
    ];
    for (key, value) in entries {
        params.insert(key.to_owned(), value);
    }
    if let Some(reason) = &grounding.reason {
        params.insert("reason".to_owned(), Parameter::String(reason.clone()));
    }
    if let Some(c) = &grounding.correspondence {
        for (key, value) in [
            ("correspondence_matches", int(c.matches as u64)),
            ("correspondence_inliers", int(c.inliers as u64)),
            (
                "correspondence_rotation_deg",
                int(u64::from(c.rotation_deg)),
            ),
            ("correspondence_support", int(c.support as u64)),
        ] {
            params.insert(key.to_owned(), value);
        }
    }
}
