//! `replayer`: a dora node that stands in for source nodes by re-emitting a recording.
//!
//! See README.md for ports and configuration, and `gaze2act-recording` for the file format.

mod config;
mod run;

use anyhow::Context;
use dora_node_api::DoraNode;

fn main() -> anyhow::Result<()> {
    gaze2act_node_env::init_logging();
    let config = config::ReplayerConfig::from_env()?;
    let (node, events) = DoraNode::init_from_env()
        .map_err(|e| anyhow::anyhow!("{e}"))
        .context("dora init")?;
    run::run(node, events, &config)
}
