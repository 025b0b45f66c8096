//! `recorder`: a dora node that records every one of its inputs into one MCAP file.
//!
//! See README.md for ports and configuration, and `gaze2act-recording` for the file format.

mod config;
mod run;

use anyhow::Context;
use dora_node_api::DoraNode;

fn main() -> anyhow::Result<()> {
    gaze2act_node_env::init_logging();
    let config = config::RecorderConfig::from_env(std::env::args().skip(1))?;
    let (node, events) = DoraNode::init_from_env()
        .map_err(|e| anyhow::anyhow!("{e}"))
        .context("dora init")?;
    run::run(node, events, &config)
}
