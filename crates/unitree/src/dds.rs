//! Unitree SDK2's DDS channels in pure Rust (rustdds): a participant on the robot's domain,
//! bound to one network interface, with a typed publisher or subscriber per topic, as
//! `ChannelFactoryInitialize` / `ChannelPublisher` / `ChannelSubscriber` are in Unitree's SDK.
//!
//! Samples go through this crate's byte-exact XCDR1 encoding ([`UnitreeMessage`]), not serde,
//! so what travels is what Unitree's own serialiser writes.
//!
//! # Discovery without multicast
//!
//! rustdds finds peers by SPDP multicast (239.255.0.1) and, for peers on the same host, by
//! unicast SPDP to `127.0.0.1` at the well-known SPDP ports of participant ids
//! 0..[`SAME_HOST_PARTICIPANT_IDS`] (its `same_host_loopback`, on by default), answering a
//! newly found participant at once. An interface without the `MULTICAST` flag (`lo` in most
//! containers, CI runners and fresh network namespaces) leaves only that unicast path; rustdds
//! 0.15 has no list of unicast peers (no "initial peers" in `DomainParticipantBuilder`), so a
//! peer on another host is not found there at all, and a same-host peer is found promptly only
//! if it listens on a well-known port (has a participant index) or sends its SPDP to ours.
//! CycloneDDS, as Unitree's SDK configures it, does neither (random ports on `lo`, SPDP by
//! multicast only, every 8 s);
//! [`CYCLONEDDS_SAME_HOST`] is the configuration that makes it meet us within a second (see the
//! crate's README).

use std::marker::PhantomData;
use std::net::IpAddr;

use rustdds::no_key::{DataReader, DataWriter, DeserializerAdapter, SerializerAdapter};
use rustdds::policy::{Durability, History, Reliability};
use rustdds::{
    DataWriterStatus, DomainParticipant, DomainParticipantBuilder, QosPolicies, QosPolicyBuilder,
    RepresentationIdentifier, StatusEvented, TopicKind,
};

use crate::CdrError;
use crate::cdr::CDR_LE;
use crate::hg::{
    HAND_CMD_TYPE, HAND_STATE_TYPE, HandCmd, HandState, LOW_CMD_TYPE, LOW_STATE_TYPE, LowCmd,
    LowState,
};

/// Unitree's topic names.
pub mod topics {
    /// Upper-body command blended into the robot's own controller (weight in motor 29's `q`).
    pub const ARM_SDK: &str = "rt/arm_sdk";
    /// Whole-body command (the robot's own controller off; debug mode).
    pub const LOW_CMD: &str = "rt/lowcmd";
    pub const LOW_STATE: &str = "rt/lowstate";
    pub const DEX3_LEFT_CMD: &str = "rt/dex3/left/cmd";
    pub const DEX3_RIGHT_CMD: &str = "rt/dex3/right/cmd";
    pub const DEX3_LEFT_STATE: &str = "rt/dex3/left/state";
    pub const DEX3_RIGHT_STATE: &str = "rt/dex3/right/state";
}

/// The domain the G1 talks on; Unitree's simulator uses 1.
pub const ROBOT_DOMAIN: u16 = 0;
pub const SIM_DOMAIN: u16 = 1;

/// rustdds' same-host unicast discovery reaches the participants with these ids (0..12: its
/// `SPDP_LOCALHOST_PEER_COUNT`), i.e. those whose SPDP unicast port is
/// `7400 + 250 * domain + 10 + 2 * id`.
pub const SAME_HOST_PARTICIPANT_IDS: u16 = 12;

/// CycloneDDS settings for a robot or simulator on Unitree's SDK running on the same host as
/// gaze2act over `lo`: a participant index (so that it listens on a well-known port that our
/// unicast SPDP reaches) and `127.0.0.1` as a unicast discovery peer (so that its SPDP reaches
/// ours), multicast left as it is. Without them, on an `lo` without the `MULTICAST` flag and
/// the SDK started first, it is found only at its next periodic SPDP (every 8 s).
/// `CYCLONEDDS_URI` carries it to a plain CycloneDDS program; Unitree's
/// `ChannelFactoryInitialize` hands CycloneDDS its own XML, so the variable never reaches it and
/// the XML must replace `unitree_sdk2py.core.channel.ChannelConfigHasInterface` (the README
/// shows both, with this text).
pub const CYCLONEDDS_SAME_HOST: &str = r#"<CycloneDDS>
  <Domain Id="any">
    <General>
      <Interfaces>
        <NetworkInterface name="lo" priority="default" multicast="default"/>
      </Interfaces>
    </General>
    <Discovery>
      <ParticipantIndex>auto</ParticipantIndex>
      <Peers>
        <Peer address="127.0.0.1"/>
      </Peers>
    </Discovery>
  </Domain>
</CycloneDDS>"#;

/// A message with its DDS type name and its XCDR1 sample (header included).
pub trait UnitreeMessage: Sized + 'static {
    const TYPE_NAME: &'static str;
    fn to_cdr(&self) -> Vec<u8>;
    fn from_cdr(sample: &[u8]) -> Result<Self, CdrError>;
}

macro_rules! unitree_message {
    ($t:ty, $name:expr) => {
        impl UnitreeMessage for $t {
            const TYPE_NAME: &'static str = $name;
            fn to_cdr(&self) -> Vec<u8> {
                <$t>::to_cdr(self)
            }
            fn from_cdr(sample: &[u8]) -> Result<Self, CdrError> {
                <$t>::from_cdr(sample)
            }
        }
    };
}
unitree_message!(LowCmd, LOW_CMD_TYPE);
unitree_message!(LowState, LOW_STATE_TYPE);
unitree_message!(HandCmd, HAND_CMD_TYPE);
unitree_message!(HandState, HAND_STATE_TYPE);

/// What DDS could not do, naming the topic or interface.
#[derive(Debug, thiserror::Error)]
pub enum DdsError {
    #[error(
        "network interface {name:?} not found or has no IPv4 address (have: {available}); set \
         the actuator's `network_interface` to one of them"
    )]
    Interface { name: String, available: String },
    #[error("DDS participant on domain {domain}: {reason}")]
    Participant { domain: u16, reason: String },
    #[error("DDS topic {topic}: {reason}")]
    Topic { topic: String, reason: String },
    #[error("DDS write on {topic}: {reason}")]
    Write { topic: String, reason: String },
}

/// The IPv4 addresses of a network interface, by name (`lo`, `eth0`, `enp3s0`, …).
pub fn interface_addresses(name: &str) -> Result<Vec<IpAddr>, DdsError> {
    let interfaces = netdev::get_interfaces();
    let found: Vec<IpAddr> = interfaces
        .iter()
        .filter(|i| i.name == name)
        .flat_map(|i| i.ipv4.iter().map(|net| IpAddr::V4(net.addr())))
        .collect();
    if found.is_empty() {
        let available = interfaces
            .iter()
            .map(|i| i.name.clone())
            .collect::<Vec<_>>()
            .join(", ");
        return Err(DdsError::Interface {
            name: name.to_owned(),
            available,
        });
    }
    Ok(found)
}

/// Whether an interface has the `MULTICAST` flag (`ip link set <name> multicast on`), by name;
/// `None` if there is no such interface.
pub fn interface_multicast(name: &str) -> Option<bool> {
    netdev::get_interfaces()
        .iter()
        .find(|i| i.name == name)
        .map(netdev::Interface::is_multicast)
}

/// Says once, at participant creation, how discovery will go when multicast is out.
fn log_discovery_path(domain: u16, interface: Option<&str>) {
    let interfaces = netdev::get_interfaces();
    let used = interfaces
        .iter()
        .filter(|i| interface.is_none_or(|name| i.name == name) && !i.ipv4.is_empty());
    let (multicast, plain): (Vec<_>, Vec<_>) = used.partition(|i| i.is_multicast());
    if !multicast.is_empty() || plain.is_empty() {
        return;
    }
    let names = plain
        .iter()
        .map(|i| i.name.as_str())
        .collect::<Vec<_>>()
        .join(", ");
    let first = 7400 + 250 * u32::from(domain) + 10;
    let last = first + 2 * (u32::from(SAME_HOST_PARTICIPANT_IDS) - 1);
    if plain.iter().all(|i| i.is_loopback()) {
        tracing::info!(
            "DDS domain {domain} on {names}: no MULTICAST flag, so discovery is unicast to \
             same-host peers (127.0.0.1, SPDP ports {first}-{last}; rustdds' \"No multicast \
             joins succeeded\" is expected); Unitree's SDK is found promptly with the CycloneDDS \
             settings in gaze2act-unitree's README"
        );
    } else {
        tracing::warn!(
            "DDS domain {domain} on {names}: no MULTICAST flag, so discovery is unicast to \
             same-host peers only (127.0.0.1, SPDP ports {first}-{last}); a robot on another \
             host will not be found (rustdds has no list of unicast peers): enable multicast on \
             the interface"
        );
    }
}

/// A DDS participant on one domain, optionally pinned to one network interface.
///
/// No list of unicast discovery peers: rustdds 0.15's `DomainParticipantBuilder` has none (its
/// only unicast discovery is the fixed same-host one; see the module's docs).
pub struct Channels {
    participant: DomainParticipant,
    domain: u16,
}

impl Channels {
    /// `interface`: e.g. `eth0` on the robot's network, `lo` for the simulator; `None` uses
    /// every interface.
    ///
    /// On an interface without multicast it logs one line saying that discovery is unicast to
    /// same-host peers (INFO on loopback, WARN elsewhere, where a robot on another host cannot
    /// be found).
    pub fn new(domain: u16, interface: Option<&str>) -> Result<Self, DdsError> {
        // Same-host unicast SPDP (rustdds' default, relied on): see the module's docs.
        let mut builder = DomainParticipantBuilder::new(domain).same_host_loopback(true);
        if let Some(name) = interface {
            builder = builder.with_only_networks(interface_addresses(name)?);
        }
        log_discovery_path(domain, interface);
        let participant = builder.build().map_err(|e| DdsError::Participant {
            domain,
            reason: e.to_string(),
        })?;
        Ok(Self {
            participant,
            domain,
        })
    }

    pub fn domain(&self) -> u16 {
        self.domain
    }

    fn topic<M: UnitreeMessage>(
        &self,
        name: &str,
        qos: &QosPolicies,
    ) -> Result<rustdds::Topic, DdsError> {
        self.participant
            .create_topic(
                name.to_owned(),
                M::TYPE_NAME.to_owned(),
                qos,
                TopicKind::NoKey,
            )
            .map_err(|e| DdsError::Topic {
                topic: name.to_owned(),
                reason: e.to_string(),
            })
    }

    /// A writer: reliable (it matches readers of either kind), volatile, latest sample only —
    /// a command that was not delivered in time is stale, not worth queueing.
    pub fn publisher<M: UnitreeMessage>(&self, topic: &str) -> Result<Publisher<M>, DdsError> {
        let qos = QosPolicyBuilder::new()
            .reliability(Reliability::Reliable {
                max_blocking_time: rustdds::Duration::from_millis(2),
            })
            .durability(Durability::Volatile)
            .history(History::KeepLast { depth: 1 })
            .build();
        let err = |e: String| DdsError::Topic {
            topic: topic.to_owned(),
            reason: e,
        };
        let t = self.topic::<M>(topic, &qos)?;
        let publisher = self
            .participant
            .create_publisher(&qos)
            .map_err(|e| err(e.to_string()))?;
        let writer = publisher
            .create_datawriter_no_key::<M, UnitreeCdr<M>>(&t, None)
            .map_err(|e| err(e.to_string()))?;
        Ok(Publisher {
            writer,
            topic: topic.to_owned(),
            matched: std::cell::Cell::new(0),
        })
    }

    /// A reader: best effort (as Unitree's own readers), keeping the latest few samples.
    pub fn subscriber<M: UnitreeMessage>(&self, topic: &str) -> Result<Subscriber<M>, DdsError> {
        let qos = QosPolicyBuilder::new()
            .reliability(Reliability::BestEffort)
            .durability(Durability::Volatile)
            .history(History::KeepLast { depth: 8 })
            .build();
        let err = |e: String| DdsError::Topic {
            topic: topic.to_owned(),
            reason: e,
        };
        let t = self.topic::<M>(topic, &qos)?;
        let subscriber = self
            .participant
            .create_subscriber(&qos)
            .map_err(|e| err(e.to_string()))?;
        let reader = subscriber
            .create_datareader_no_key::<Decoded<M>, UnitreeCdr<M>>(&t, None)
            .map_err(|e| err(e.to_string()))?;
        Ok(Subscriber {
            reader,
            topic: topic.to_owned(),
        })
    }
}

/// Writes one topic.
pub struct Publisher<M: UnitreeMessage> {
    writer: DataWriter<M, UnitreeCdr<M>>,
    topic: String,
    /// Readers matched so far, from the writer's status events.
    matched: std::cell::Cell<usize>,
}

impl<M: UnitreeMessage> Publisher<M> {
    pub fn write(&self, message: M) -> Result<(), DdsError> {
        self.writer
            .write(message, None)
            .map_err(|e| DdsError::Write {
                topic: self.topic.clone(),
                reason: e.to_string(),
            })
    }

    /// How many readers (ours or Unitree's) this writer has matched.
    pub fn matched_readers(&self) -> usize {
        while let Some(status) = self.writer.try_recv_status() {
            if let DataWriterStatus::PublicationMatched { current, .. } = status {
                self.matched.set(current.count().max(0) as usize);
            }
        }
        self.matched.get()
    }

    pub fn topic(&self) -> &str {
        &self.topic
    }
}

/// A received sample, or why it did not decode (the sample is dropped; the reader goes on).
pub type Decoded<M> = Result<M, CdrError>;

/// Reads one topic without blocking.
pub struct Subscriber<M: UnitreeMessage> {
    reader: DataReader<Decoded<M>, UnitreeCdr<M>>,
    topic: String,
}

impl<M: UnitreeMessage> Subscriber<M> {
    /// Every sample that arrived since the last call, oldest first.
    pub fn take(&mut self) -> Vec<Decoded<M>> {
        let mut out = Vec::new();
        while let Ok(Some(sample)) = self.reader.take_next_sample() {
            out.push(sample.into_value());
        }
        out
    }

    pub fn topic(&self) -> &str {
        &self.topic
    }
}

/// rustdds' (de)serialiser hook: the sample body as this crate encodes it.
pub struct UnitreeCdr<M>(PhantomData<M>);

impl<M: UnitreeMessage> SerializerAdapter<M> for UnitreeCdr<M> {
    type Error = std::convert::Infallible;

    fn output_encoding() -> RepresentationIdentifier {
        RepresentationIdentifier::CDR_LE
    }

    fn to_bytes(value: &M) -> Result<rustdds::bytes::Bytes, Self::Error> {
        // rustdds writes the encapsulation header itself.
        let mut sample = value.to_cdr();
        sample.drain(..CDR_LE.len());
        Ok(sample.into())
    }
}

impl<M: UnitreeMessage> DeserializerAdapter<Decoded<M>> for UnitreeCdr<M> {
    type Error = std::convert::Infallible;
    type Decoded = Decoded<M>;

    fn supported_encodings() -> &'static [RepresentationIdentifier] {
        &[RepresentationIdentifier::CDR_LE]
    }

    fn transform_decoded(decoded: Self::Decoded) -> Decoded<M> {
        decoded
    }
}

impl<M: UnitreeMessage> rustdds::no_key::DefaultDecoder<Decoded<M>> for UnitreeCdr<M> {
    type Decoder = BodyDecoder<M>;
    const DECODER: Self::Decoder = BodyDecoder(PhantomData);
}

/// Decodes a sample body (rustdds strips the header) with this crate's decoder.
pub struct BodyDecoder<M>(PhantomData<M>);

impl<M> Clone for BodyDecoder<M> {
    fn clone(&self) -> Self {
        Self(PhantomData)
    }
}

impl<'de, M: UnitreeMessage> rustdds::no_key::Decode<'de, Decoded<M>> for BodyDecoder<M> {
    type Error = std::convert::Infallible;

    fn decode_bytes(
        self,
        input_bytes: &'de [u8],
        _encoding: RepresentationIdentifier,
    ) -> Result<Decoded<M>, Self::Error> {
        let mut sample = Vec::with_capacity(CDR_LE.len() + input_bytes.len());
        sample.extend_from_slice(&CDR_LE);
        sample.extend_from_slice(input_bytes);
        Ok(M::from_cdr(&sample))
    }
}
