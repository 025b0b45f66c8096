//! `mask-tracker`: a dora node that follows every target slot's mask `m_t` and point `p_t`
//! through the robot frames and sends all live slots once per frame.
//!
//! See README.md for ports and configuration; the tracking is `gaze2act_perception::MaskTracker`.

mod config;
mod run;
mod tracking;

fn main() -> anyhow::Result<()> {
    gaze2act_node_env::init_logging();
    let config = config::NodeConfig::from_env()?;
    let (node, events) = gaze2act_node_env::init_node()?;
    run::run(node, events, &config)
}
