//! What a tick produces and reports: the phase, the commands, the events worth logging.

use std::fmt;

use gaze2act_unitree::hg::{HandCmd, LowCmd};

use crate::joints::{Group, Side};

/// Where the controller is in its engage/track/release cycle.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Phase {
    /// Nothing commanded: the robot's own controller has the arms.
    Idle,
    /// The arm_sdk weight rises 0→1 while the target blends from the engage pose to the chunk.
    RampIn,
    /// Following the latest chunk at weight 1.
    Tracking,
    /// No chunk for `hold_after_ms`: frozen at the last command, weight 1.
    Holding,
    /// Holding the last command while the weight falls to 0.
    RampOut,
}

impl Phase {
    /// Whether commands are being sent.
    pub fn is_active(self) -> bool {
        self != Phase::Idle
    }
}

/// Why the controller is releasing the arms.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RampOutReason {
    /// `Controller::stop`.
    Stopped,
    /// No accepted chunk for `release_after_ms`.
    Watchdog { silent_ms: u64 },
    /// No valid lowstate for more than `lowstate_timeout_ms`.
    LowStateStale { age_ms: u64 },
}

/// What happened since the previous tick, for the node to log.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ControlEvent {
    /// A chunk engaged the controller; `hands[side]` says which hands are commanded.
    Engaged {
        hands: [bool; 2],
    },
    /// The ramp-in finished.
    Tracking,
    /// The watchdog froze the target.
    Holding {
        silent_ms: u64,
    },
    /// A chunk arrived while holding.
    Resumed,
    RampOut {
        reason: RampOutReason,
    },
    /// The ramp-out finished and the arms are back with the robot's controller.
    Idle,
    /// A hand pose arrived after engaging: that hand is commanded from its measured pose on.
    HandEngaged {
        side: Side,
    },
    /// A warning, once per engagement: no Dex3 pose has arrived for this hand, so it is not
    /// commanded.
    HandNotCommanded {
        side: Side,
    },
}

impl ControlEvent {
    /// Whether the node should log this as a warning rather than as information.
    pub fn is_warning(self) -> bool {
        matches!(
            self,
            ControlEvent::HandNotCommanded { .. }
                | ControlEvent::RampOut {
                    reason: RampOutReason::Watchdog { .. } | RampOutReason::LowStateStale { .. }
                }
                | ControlEvent::Holding { .. }
        )
    }
}

impl fmt::Display for ControlEvent {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ControlEvent::Engaged { hands } => write!(
                f,
                "engaged: ramping in (left hand {}, right hand {})",
                on_off(hands[0]),
                on_off(hands[1])
            ),
            ControlEvent::Tracking => f.write_str("ramp-in done: tracking"),
            ControlEvent::Holding { silent_ms } => {
                write!(
                    f,
                    "no action chunk for {silent_ms} ms: holding the last command"
                )
            }
            ControlEvent::Resumed => f.write_str("action chunk arrived: tracking again"),
            ControlEvent::RampOut { reason } => match reason {
                RampOutReason::Stopped => f.write_str("stop: ramping out"),
                RampOutReason::Watchdog { silent_ms } => {
                    write!(f, "no action chunk for {silent_ms} ms: ramping out")
                }
                RampOutReason::LowStateStale { age_ms } => {
                    write!(f, "no lowstate on rt/lowstate for {age_ms} ms: ramping out")
                }
            },
            ControlEvent::Idle => f.write_str("ramp-out done: idle"),
            ControlEvent::HandEngaged { side } => {
                write!(f, "{side} hand pose arrived: commanding the {side} hand")
            }
            ControlEvent::HandNotCommanded { side } => write!(
                f,
                "no {side} Dex3 hand pose received: the {side} hand is not commanded"
            ),
        }
    }
}

fn on_off(on: bool) -> &'static str {
    if on { "commanded" } else { "not commanded" }
}

/// One tick's output.
#[derive(Debug, Clone, PartialEq)]
pub struct Tick {
    /// For `rt/arm_sdk`, sealed with its CRC; `None` while idle.
    pub arm_sdk: Option<LowCmd>,
    /// For `rt/dex3/{left,right}/cmd` (`Side::index` order); `None` for a hand not commanded.
    pub hands: [Option<HandCmd>; 2],
    /// The phase after this tick.
    pub phase: Phase,
    /// The arm_sdk blend weight sent (0 while idle).
    pub weight: f32,
    pub events: Vec<ControlEvent>,
}

/// A chunk the controller took.
#[derive(Debug, Clone, PartialEq)]
pub struct Accepted {
    /// The phase after taking it.
    pub phase: Phase,
    /// Whether this chunk engaged the controller (started the ramp-in).
    pub engaged: bool,
    /// The groups it carried; the others hold their current command.
    pub groups: Vec<Group>,
}
