//! `replayer`: a dora node that stands in for source nodes by re-emitting a recording.
//!
//! See README.md for ports and configuration, and `gaze2act-recording` for the file format.

mod config;
mod run;

use anyhow::Context;
use dora_node_api::DoraNode;

fn main() -> anyhow::Result<()> {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info")),
        )
        .with_writer(std::io::stderr)
        .init();
    let config = config::ReplayerConfig::from_env()?;
    let (node, events) = DoraNode::init_from_env()
        .map_err(|e| anyhow::anyhow!("{e}"))
        .context("dora init")?;
    run::run(node, events, &config)
}
