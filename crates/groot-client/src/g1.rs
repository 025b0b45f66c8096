//! The Unitree G1 as GR00T N1.5's G1 data config names it: the head camera as `video.rs_view`,
//! each arm and Dex3 hand as `state.<group>`, the instruction as
//! `annotation.human.task_description`; the reply's `action.<group>` arrays (H × D each).

use gaze2act_messages::{ActionChunk, Image, JointLayout, RobotState};
use ndarray::{ArrayD, IxDyn};

use crate::GrootError;
use crate::codec::{Array, Value, get};

/// The video key of the G1's head camera.
pub const VIDEO_KEY: &str = "video.rs_view";
/// The language key.
pub const TASK_KEY: &str = "annotation.human.task_description";

/// The `get_action` observation: the frame as 1 × H × W × 3 u8, each group of `groups` (their
/// order in `state.layout`) as a 1 × D f32 state, and the instruction.
pub fn observation(
    frame: &Image,
    state: &RobotState,
    groups: &JointLayout,
    instruction: &str,
) -> Result<Value, GrootError> {
    let rgb = frame
        .to_rgb8()
        .map_err(|e| GrootError::Mapping(format!("camera frame: {e}")))?;
    let (w, h) = rgb.dimensions();
    let video = ArrayD::from_shape_vec(IxDyn(&[1, h as usize, w as usize, 3]), rgb.into_raw())
        .map_err(|e| GrootError::Mapping(format!("camera frame: {e}")))?;
    let mut entries = vec![(VIDEO_KEY.to_owned(), Array::U8(video).to_value()?)];
    for group in &groups.groups {
        let range = state.layout.range_of(&group.name).ok_or_else(|| {
            GrootError::Mapping(format!(
                "the robot state has no `{}` group (it has {:?})",
                group.name,
                state
                    .layout
                    .groups
                    .iter()
                    .map(|g| &g.name)
                    .collect::<Vec<_>>()
            ))
        })?;
        if range.len() != group.dim {
            return Err(GrootError::Mapping(format!(
                "state group `{}` has {} joints, the policy expects {}",
                group.name,
                range.len(),
                group.dim
            )));
        }
        let values = state.positions[range].to_vec();
        entries.push((
            format!("state.{}", group.name),
            Array::f32(&[1, group.dim], values)?.to_value()?,
        ));
    }
    entries.push((
        TASK_KEY.to_owned(),
        Value::Array(vec![Value::from(instruction)]),
    ));
    Ok(Value::Map(
        entries
            .into_iter()
            .map(|(k, v)| (Value::from(k), v))
            .collect(),
    ))
}

/// How to label the chunk built from a reply.
#[derive(Debug, Clone, PartialEq)]
pub struct ChunkInfo {
    /// The groups to read (`action.<name>`), in the chunk's joint order.
    pub layout: JointLayout,
    pub lower: Vec<f32>,
    pub upper: Vec<f32>,
    pub dt: f64,
    pub stamp_ns: u64,
}

/// The reply's `action.<group>` arrays (H × D, or 1 × H × D) as one chunk in `info.layout`
/// order; every group must be there, with the same H and finite values.
pub fn action_chunk(reply: &Value, info: &ChunkInfo) -> Result<ActionChunk, GrootError> {
    let mut horizon = None;
    let mut columns: Vec<(usize, Vec<f32>)> = Vec::new();
    for group in &info.layout.groups {
        let key = format!("action.{}", group.name);
        let array = match get(reply, &key).map(Array::from_value) {
            Some(Some(array)) => array?,
            _ => {
                let keys: Vec<String> = reply
                    .as_map()
                    .map(|m| {
                        m.iter()
                            .filter_map(|(k, _)| k.as_str().map(str::to_owned))
                            .collect()
                    })
                    .unwrap_or_default();
                return Err(GrootError::Mapping(format!(
                    "the reply has no array `{key}` (it has {keys:?}); does the served policy use the G1 layout?"
                )));
            }
        };
        let (h, d) = match array.shape() {
            [h, d] | [1, h, d] => (*h, *d),
            other => {
                return Err(GrootError::Mapping(format!(
                    "`{key}` has shape {other:?}, expected [H, {}]",
                    group.dim
                )));
            }
        };
        if d != group.dim || h == 0 {
            return Err(GrootError::Mapping(format!(
                "`{key}` has shape [{h}, {d}], expected [H ≥ 1, {}]",
                group.dim
            )));
        }
        match horizon {
            None => horizon = Some(h),
            Some(first) if first != h => {
                return Err(GrootError::Mapping(format!(
                    "`{key}` has {h} steps, the groups before it {first}"
                )));
            }
            Some(_) => {}
        }
        columns.push((d, array.to_f32()));
    }
    let horizon = horizon.ok_or_else(|| GrootError::Mapping("no joint groups to read".into()))?;
    let mut values = Vec::with_capacity(horizon * info.layout.dim());
    for t in 0..horizon {
        for (d, column) in &columns {
            values.extend_from_slice(&column[t * d..(t + 1) * d]);
        }
    }
    if let Some(i) = values.iter().position(|v| !v.is_finite()) {
        return Err(GrootError::Mapping(format!(
            "action value {i} (step {}) is {}",
            i / info.layout.dim(),
            values[i]
        )));
    }
    Ok(ActionChunk {
        layout: info.layout.clone(),
        horizon,
        values,
        lower: info.lower.clone(),
        upper: info.upper.clone(),
        dt: info.dt,
        stamp_ns: info.stamp_ns,
    })
}

/// `{"status": "ok"}` from `ping`.
pub fn ping_ok(reply: &Value) -> bool {
    get(reply, "status").and_then(Value::as_str) == Some("ok")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn info() -> ChunkInfo {
        let layout = JointLayout::g1_arms_and_hands();
        let d = layout.dim();
        ChunkInfo {
            layout,
            lower: vec![-3.0; d],
            upper: vec![3.0; d],
            dt: 0.02,
            stamp_ns: 7,
        }
    }

    #[test]
    fn reply_groups_interleave_into_chunk_steps() {
        let info = info();
        let mut entries = Vec::new();
        for (gi, g) in info.layout.groups.iter().enumerate() {
            let values: Vec<f32> = (0..3 * g.dim).map(|i| (gi * 100 + i) as f32).collect();
            let key = format!("action.{}", g.name);
            entries.push((
                Value::from(key),
                Array::f32(&[3, g.dim], values).unwrap().to_value().unwrap(),
            ));
        }
        let reply = Value::Map(entries);
        let chunk = action_chunk(&reply, &info).unwrap();
        assert_eq!(chunk.horizon, 3);
        // Step 1: left_arm's 7..14, then right_arm's 107..114, …
        let step = chunk.step(1).unwrap();
        assert_eq!(step[0], 7.0);
        assert_eq!(step[7], 107.0);
        assert_eq!(step[27], 313.0);
        let missing = crate::codec::map(vec![]);
        let err = action_chunk(&missing, &info).unwrap_err().to_string();
        assert!(err.contains("action.left_arm"), "{err}");
    }
}
