//! `gaze2act policy`: inspect the gaze-conditioned policy.

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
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
        Some(p) => read_config(p)?.0,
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

/// Reads a policy config (`configs/policy.yml`) or a training config (the same plus a
/// `dataset` section, returned as it is), so that `policy info`, `bench policy` and `train`
/// take the same files.
pub(crate) fn read_config(
    path: &std::path::Path,
) -> Result<(PolicyConfig, Option<serde_yaml::Value>)> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    split_config(&text).with_context(|| format!("in {}", path.display()))
}

fn split_config(text: &str) -> Result<(PolicyConfig, Option<serde_yaml::Value>)> {
    let mut root: serde_yaml::Value = serde_yaml::from_str(text)?;
    if root.is_null() {
        root = serde_yaml::Value::Mapping(Default::default());
    }
    let Some(map) = root.as_mapping_mut() else {
        bail!("expected a mapping of sections (action_head, inputs, train, dataset)");
    };
    let dataset = map.remove("dataset");
    let policy = PolicyConfig::from_yaml_str(&serde_yaml::to_string(&root)?)?;
    Ok((policy, dataset))
}
