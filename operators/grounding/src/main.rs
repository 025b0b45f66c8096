//! `grounding`: a dora node that grounds the user's gaze fixation in the robot camera view when a
//! trigger (keyword) is heard, and sends the chosen target for the trigger's slot.
//!
//! See README.md for ports and configuration; the algorithm is `gaze2act_perception::Grounder`.

mod config;
mod prepared;
mod run;
mod session;

fn main() -> anyhow::Result<()> {
    gaze2act_node_env::init_logging();
    let config = config::NodeConfig::from_env()?;
    let (node, events) = gaze2act_node_env::init_node()?;
    run::run(node, events, &config)
}
