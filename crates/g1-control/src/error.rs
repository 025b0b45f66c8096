//! What the controller refuses, each error naming what was wrong where.

use std::path::PathBuf;

use crate::joints::Group;

/// A control config that does not load or breaks a bound.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("reading control config {path}: {source}")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("parsing control config {origin}: {source}")]
    Parse {
        origin: String,
        source: serde_yaml::Error,
    },
    #[error("control config `{field}`: {reason}")]
    Invalid { field: String, reason: String },
}

impl ConfigError {
    pub(crate) fn invalid(field: impl Into<String>, reason: impl Into<String>) -> Self {
        Self::Invalid {
            field: field.into(),
            reason: reason.into(),
        }
    }
}

/// An action chunk the controller did not take. The previous target stays in force.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ChunkRejected {
    #[error("empty chunk (horizon {horizon}, {dim} joints)")]
    Empty { horizon: usize, dim: usize },
    #[error("chunk has {found} values, expected horizon {horizon} × {dim} joints")]
    Shape {
        found: usize,
        horizon: usize,
        dim: usize,
    },
    #[error("chunk dt {dt} s is not in (0, 1] s")]
    BadDt { dt: f64 },
    #[error("unknown joint group `{name}` (expected left_arm, right_arm, left_hand, right_hand)")]
    UnknownGroup { name: String },
    #[error("group `{group}` has {dim} joints, expected 7")]
    WrongDim { group: Group, dim: usize },
    #[error("group `{group}` appears twice in the chunk")]
    DuplicateGroup { group: Group },
    #[error("{group} step {step} {joint}: target {value} is not finite")]
    NonFinite {
        group: Group,
        step: usize,
        joint: &'static str,
        value: f32,
    },
    #[error(
        "{group} step {step} {joint}: target {value} rad is {excess} rad outside [{lower}, {upper}] \
         (more than reject_beyond_rad = {allowed})"
    )]
    BeyondLimit {
        group: Group,
        step: usize,
        joint: &'static str,
        value: f32,
        lower: f32,
        upper: f32,
        excess: f32,
        allowed: f32,
    },
    #[error("{}", no_lowstate(*age_ms, *timeout_ms))]
    NoLowState {
        /// How old the last lowstate is; `None` when none ever arrived.
        age_ms: Option<u64>,
        timeout_ms: u64,
    },
    #[error("the controller is ramping out; chunks are refused until it is idle")]
    RampingOut,
}

fn no_lowstate(age_ms: Option<u64>, timeout_ms: u64) -> String {
    let hint = "check the DDS domain id and the network interface";
    match age_ms {
        Some(age) => format!(
            "not engaging: no lowstate arrived on rt/lowstate for {age} ms \
             (more than lowstate_timeout_ms = {timeout_ms}; {hint})"
        ),
        None => format!("not engaging: no lowstate has arrived on rt/lowstate yet ({hint})"),
    }
}

/// A `rt/lowstate` sample the controller did not take; the previous one stays in force.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LowStateRejected {
    #[error(
        "lowstate CRC {found:#010x} does not match its contents ({computed:#010x}): corrupt sample"
    )]
    BadCrc { found: u32, computed: u32 },
    #[error("lowstate motor {motor} {field} is {value}")]
    NonFinite {
        motor: usize,
        field: &'static str,
        value: f32,
    },
}

/// A Dex3 hand pose with a non-finite joint; the previous pose stays in force.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{side} hand pose joint {joint} is {value}")]
pub struct HandPoseRejected {
    pub side: crate::joints::Side,
    pub joint: usize,
    pub value: f32,
}
