//! The robot side of the actuator: Unitree's topics on DDS. A dry run reads the robot's state
//! like a live link but never writes a command.

use gaze2act_g1_control::{Side, Tick};
use gaze2act_unitree::dds::{Channels, DdsError, Decoded, Publisher, Subscriber, topics};
use gaze2act_unitree::hg::{HandCmd, HandState, LowCmd, LowState};

use crate::DdsConfig;

#[derive(Debug, thiserror::Error)]
pub enum LinkError {
    #[error("cannot open the G1's DDS link: {0}")]
    Open(#[source] DdsError),
    #[error(transparent)]
    Send(#[from] DdsError),
}

/// The writers a live link has.
struct Writers {
    arm_sdk: Publisher<LowCmd>,
    hands: [Publisher<HandCmd>; 2],
}

/// What arrived from the robot since the last [`Link::receive`], oldest first.
pub struct Received {
    pub lowstate: Vec<Decoded<LowState>>,
    /// `Side::index` order.
    pub hands: [Vec<Decoded<HandState>>; 2],
}

/// Unitree's topics: `rt/lowstate` and `rt/dex3/*/state` in; `rt/arm_sdk` and
/// `rt/dex3/*/cmd` out (not in a dry run).
pub struct Link {
    lowstate: Subscriber<LowState>,
    hand_state: [Subscriber<HandState>; 2],
    writers: Option<Writers>,
    // The participant the readers and writers live in; declared last so that it is dropped
    // after them (rustdds logs errors for endpoints that outlive their participant).
    _channels: Channels,
}

fn hand_topic(side: Side, cmd: bool) -> &'static str {
    match (side, cmd) {
        (Side::Left, true) => topics::DEX3_LEFT_CMD,
        (Side::Right, true) => topics::DEX3_RIGHT_CMD,
        (Side::Left, false) => topics::DEX3_LEFT_STATE,
        (Side::Right, false) => topics::DEX3_RIGHT_STATE,
    }
}

impl Link {
    pub fn open(dds: &DdsConfig, dry_run: bool) -> Result<Self, LinkError> {
        let channels =
            Channels::new(dds.domain, dds.network_interface.as_deref()).map_err(LinkError::Open)?;
        let lowstate = channels
            .subscriber(topics::LOW_STATE)
            .map_err(LinkError::Open)?;
        let hand_state = [
            channels
                .subscriber(hand_topic(Side::Left, false))
                .map_err(LinkError::Open)?,
            channels
                .subscriber(hand_topic(Side::Right, false))
                .map_err(LinkError::Open)?,
        ];
        let writers = if dry_run {
            None
        } else {
            Some(Writers {
                arm_sdk: channels
                    .publisher(topics::ARM_SDK)
                    .map_err(LinkError::Open)?,
                hands: [
                    channels
                        .publisher(hand_topic(Side::Left, true))
                        .map_err(LinkError::Open)?,
                    channels
                        .publisher(hand_topic(Side::Right, true))
                        .map_err(LinkError::Open)?,
                ],
            })
        };
        Ok(Self {
            lowstate,
            hand_state,
            writers,
            _channels: channels,
        })
    }

    pub fn is_dry_run(&self) -> bool {
        self.writers.is_none()
    }

    pub fn receive(&mut self) -> Received {
        Received {
            lowstate: self.lowstate.take(),
            hands: [self.hand_state[0].take(), self.hand_state[1].take()],
        }
    }

    /// Writes a tick's commands; returns how many messages went out (0 in a dry run).
    pub fn send(&self, tick: &Tick) -> Result<usize, LinkError> {
        let Some(w) = &self.writers else {
            return Ok(0);
        };
        let mut sent = 0;
        if let Some(cmd) = &tick.arm_sdk {
            w.arm_sdk.write(cmd.clone())?;
            sent += 1;
        }
        for (writer, cmd) in w.hands.iter().zip(&tick.hands) {
            if let Some(cmd) = cmd {
                writer.write(cmd.clone())?;
                sent += 1;
            }
        }
        Ok(sent)
    }
}
