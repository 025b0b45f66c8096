//! `replayer`: a dora node that stands in for source nodes by re-emitting a recording.
//!
//! See README.md for ports and configuration, and `gaze2act-recording` for the file format.

mod config;
mod run;

fn main() -> anyhow::Result<()> {
    gaze2act_node_env::init_logging();
    let config = config::ReplayerConfig::from_env()?;
    let (node, events) = gaze2act_node_env::init_node()?;
    run::run(node, events, &config)
}
