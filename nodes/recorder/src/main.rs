//! `recorder`: a dora node that records every one of its inputs into one MCAP file.
//!
//! See README.md for ports and configuration, and `gaze2act-recording` for the file format.

mod config;
mod run;

fn main() -> anyhow::Result<()> {
    gaze2act_node_env::init_logging();
    let config = config::RecorderConfig::from_env(std::env::args().skip(1))?;
    let (node, events) = gaze2act_node_env::init_node()?;
    run::run(node, events, &config)
}
