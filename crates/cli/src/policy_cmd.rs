//! `gaze2act policy`: inspect the gaze-conditioned policy.

use std::path::PathBuf;

use anyhow::Result;
use clap::{Args, Subcommand};
use gaze2act_policy::{ActionHead, Materialize, PolicyConfig, checkpoint};

#[derive(Args)]
pub struct PolicyArgs {
    #[command(subcommand)]
    command: PolicyCommand,
}

#[derive(Subcommand)]
enum PolicyCommand {
    /// Parameter counts per module of the configured action head, as one JSON object.
    #[command(after_help = INFO_EXAMPLES)]
    Info {
        /// Policy config YAML (section `action_head`; every key optional, defaults: GR00T N1.5
        /// sizes with a 50-step horizon). Example: --config configs/policy.yml
        #[arg(long, value_name = "FILE.yml")]
        config: Option<PathBuf>,
    },
}

const INFO_EXAMPLES: &str = "Examples:
  gaze2act policy info
  gaze2act policy info --config configs/policy.yml

Prints {\"config\":..,\"parameters\":{\"<module>\":n,..},\"total\":n,\"gaze_branch\":n}; modules are the
first two name components under `action_head.` (GR00T's names). Nothing is initialised or run, so
the 1-billion-parameter config takes no time.";

pub fn run(args: PolicyArgs) -> Result<()> {
    match args.command {
        PolicyCommand::Info { config } => info(config),
    }
}

fn info(path: Option<PathBuf>) -> Result<()> {
    let config = match &path {
        Some(p) => PolicyConfig::from_yaml_file(p)?,
        None => PolicyConfig::default(),
    };
    let head = ActionHead::build(
        config.action_head,
        tch::Device::Cpu,
        Materialize::ShapesOnly,
    )?;
    let mut counts = checkpoint::parameter_counts(&head);
    let total = counts.remove("total").unwrap_or(0);
    let gaze = counts.remove("gaze_branch").unwrap_or(0);
    let out = serde_json::json!({
        "config": path.map_or("default (GR00T N1.5, H = 50)".to_owned(), |p| p.display().to_string()),
        "parameters": counts,
        "total": total,
        "gaze_branch": gaze,
    });
    println!("{out}");
    Ok(())
}
