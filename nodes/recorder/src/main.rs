//! `recorder`: a dora node that records every one of its inputs into one MCAP file.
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
    let config = config::RecorderConfig::from_env(std::env::args().skip(1))?;
    let (node, events) = DoraNode::init_from_env()
        .map_err(|e| anyhow::anyhow!("{e}"))
        .context("dora init")?;
    run::run(node, events, &config)
}
