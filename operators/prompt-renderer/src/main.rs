//! `prompt-renderer`: a dora node that draws the visual prompt of every live target slot onto the
//! robot frame the targets were computed for, and sends the prompted frame to the policy.
//!
//! See README.md for ports and configuration; the drawing is `gaze2act_perception::render_prompts`.

mod config;
mod pairing;
mod render;
mod run;

fn main() -> anyhow::Result<()> {
    gaze2act_node_env::init_logging();
    let config = config::NodeConfig::from_env()?;
    let (node, events) = gaze2act_node_env::init_node()?;
    run::run(node, events, &config)
}
