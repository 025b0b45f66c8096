//! The groot-client's chunk source: one `get_action` round trip to the GR00T policy server per
//! observation (the event loop is the one every policy stage shares,
//! `gaze2act_node_env::policy_loop`).

use gaze2act_groot_client::GrootClient;
use gaze2act_groot_client::g1::{self, ChunkInfo};
use gaze2act_messages::{ActionChunk, JointLayout};
use gaze2act_node_env::policy_loop::{ChunkSource, Observed};

use crate::config::NodeConfig;

/// Asks the server; targets are drawn into the prompted frame already, so they are not sent.
pub struct GrootSource {
    client: GrootClient,
    layout: JointLayout,
    config: NodeConfig,
    name: String,
}

impl GrootSource {
    pub fn new(config: &NodeConfig) -> anyhow::Result<Self> {
        let client = GrootClient::new(config.client.clone())?;
        Ok(Self {
            name: format!("groot-client {}", client.endpoint()),
            client,
            layout: JointLayout::g1_arms_and_hands(),
            config: config.clone(),
        })
    }
}

impl ChunkSource for GrootSource {
    fn name(&self) -> &str {
        &self.name
    }

    fn chunk(&mut self, o: &Observed<'_>) -> anyhow::Result<ActionChunk> {
        let observation = g1::observation(o.frame, o.state, &self.layout, o.instruction)?;
        let reply = self.client.get_action(observation)?;
        let d = self.layout.dim();
        let info = ChunkInfo {
            layout: self.layout.clone(),
            lower: vec![-self.config.stage.joint_limit; d],
            upper: vec![self.config.stage.joint_limit; d],
            dt: self.config.stage.dt,
            stamp_ns: o.frame.stamp_ns,
        };
        Ok(g1::action_chunk(&reply, &info)?)
    }
}
