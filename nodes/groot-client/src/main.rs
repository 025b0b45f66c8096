//! `groot-client`: a dora node that sends the prompted robot frame, the robot state and the
//! instruction to an Isaac-GR00T policy server and emits the action chunks it answers.
//!
//! See README.md for ports and configuration; the protocol is `gaze2act_groot_client`.

mod config;
mod run;

fn main() -> anyhow::Result<()> {
    gaze2act_node_env::init_logging();
    let config = config::NodeConfig::from_env()?;
    let mut source = run::GrootSource::new(&config)?;
    let (node, events) = gaze2act_node_env::init_node()?;
    gaze2act_node_env::policy_loop::run(node, events, &config.stage.policy_loop, &mut source)
}
