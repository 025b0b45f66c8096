//! From the dataflow's messages (the contracts in `gaze2act-messages`) to an [`Observation`]: the policy node and the
//! recording dataset read frames, robot state and targets the same way.

use gaze2act_messages::{Image, RobotState, Target, Targets};

use crate::policy::{Observation, TargetView};
use crate::{InputsConfig, PolicyError};

/// The policy's view of each target with a non-empty mask: `p_t` when it lies in the mask,
/// else the mask's centre, normalised by the mask's (= the frame's) size.
pub fn target_views(targets: &Targets) -> Vec<TargetView> {
    targets.targets.iter().filter_map(target_view).collect()
}

fn target_view(t: &Target) -> Option<TargetView> {
    let (w, h) = (t.mask.width(), t.mask.height());
    if t.mask.area() == 0 || t.bbox.width() == 0 || t.bbox.height() == 0 {
        return None;
    }
    let point = match t.point {
        Some(p) if t.point_in_mask && p.is_finite() => (p.u, p.v),
        _ => t.mask.centroid()?,
    };
    Some(TargetView {
        slot: usize::from(t.slot),
        point: [point.0 / w as f32, point.1 / h as f32],
        bbox: [
            t.bbox.x0 as f32,
            t.bbox.y0 as f32,
            t.bbox.x1 as f32,
            t.bbox.y1 as f32,
        ],
    })
}

/// Checks that a robot state has the policy's joint groups, in order.
pub fn check_state_layout(state: &RobotState, inputs: &InputsConfig) -> Result<(), PolicyError> {
    let got: Vec<(&str, usize)> = state
        .layout
        .groups
        .iter()
        .map(|g| (g.name.as_str(), g.dim))
        .collect();
    let want: Vec<(&str, usize)> = inputs
        .joint_groups
        .iter()
        .map(|g| (g.name.as_str(), g.dim))
        .collect();
    if got != want {
        return Err(PolicyError::Shape(format!(
            "robot state has joint groups {got:?}, the policy reads {want:?} (inputs.joint_groups)"
        )));
    }
    Ok(())
}

/// An observation from a prompted frame, the robot state and the targets of that frame.
pub fn observation(
    frame: &Image,
    state: &RobotState,
    targets: Option<&Targets>,
    instruction: &str,
    inputs: &InputsConfig,
) -> Result<Observation, PolicyError> {
    check_state_layout(state, inputs)?;
    let rgb = frame
        .to_rgb8()
        .map_err(|e| PolicyError::Shape(format!("prompted frame: {e}")))?;
    let views = match targets {
        Some(t) => {
            if let Some(bad) = t
                .targets
                .iter()
                .find(|t| (t.mask.width(), t.mask.height()) != rgb.dimensions())
            {
                return Err(PolicyError::Shape(format!(
                    "target slot {} has a {}×{} mask for a {}×{} frame",
                    bad.slot,
                    bad.mask.width(),
                    bad.mask.height(),
                    rgb.width(),
                    rgb.height()
                )));
            }
            target_views(t)
        }
        None => Vec::new(),
    };
    Observation::from_rgb(
        rgb.as_raw(),
        rgb.width(),
        rgb.height(),
        instruction,
        state.positions.clone(),
        views,
    )
}
