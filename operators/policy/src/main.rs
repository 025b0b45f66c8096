//! `policy`: a dora node that runs the gaze-conditioned policy of `gaze2act_policy` on a
//! checkpoint `gaze2act train` wrote, and emits an action chunk per tick.
//!
//! See README.md for inputs, outputs and settings; the event loop is the one every policy stage
//! shares (`gaze2act_node_env::policy_loop`), so this node and `groot-client` swap in YAML.

mod config;
mod source;

fn main() -> anyhow::Result<()> {
    gaze2act_node_env::init_logging();
    let config = config::NodeConfig::from_env()?;
    let mut source = source::PolicySource::load(&config)?;
    let (node, events) = gaze2act_node_env::init_node()?;
    gaze2act_node_env::policy_loop::run(node, events, &config.stage.policy_loop, &mut source)
}
