//! Startup helpers shared by the gaze2act dora nodes, so that every node logs the same way and
//! reads its `env:` settings from the dataflow YAML with the same spellings and error messages.
//! [`events::next_in_arrival_order`] reads dora events without the scheduler's reordering;
//! [`policy_loop`] is the event loop of the stages that turn observations into action chunks.

pub mod events;
pub mod policy_loop;

use std::fmt::Display;
use std::str::FromStr;

use anyhow::{Context, bail};

/// Logs to stderr (dora captures it per node), filtered by `RUST_LOG`, `info` by default
/// (rustdds only its errors: it warns about routine discovery and shutdown events).
pub fn init_logging() {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info,rustdds=error")),
        )
        .with_writer(std::io::stderr)
        .init();
}

/// Connects to the dora daemon (the node must be started by `dora run`/`dora start`).
pub fn init_node() -> anyhow::Result<(dora_node_api::DoraNode, dora_node_api::EventStream)> {
    dora_node_api::DoraNode::init_from_env()
        .map_err(|e| anyhow::anyhow!("{e}"))
        .context("cannot connect to dora (start this node from a dataflow with `dora run`)")
}

/// Sends one message (its dora metadata and Arrow data) on `output`; the error names the
/// output. A failing send means the daemon is gone, so callers stop on it.
pub fn send(
    node: &mut dora_node_api::DoraNode,
    output: &dora_node_api::dora_core::config::DataId,
    parameters: dora_node_api::MetadataParameters,
    data: impl Into<dora_node_api::DoraArray>,
) -> anyhow::Result<()> {
    node.send_output(output.clone(), parameters, data.into())
        .map_err(|e| anyhow::anyhow!("{e}"))
        .with_context(|| format!("cannot send `{output}`"))
}

/// The value of env `name`, unless unset or blank.
pub fn var(name: &str) -> Option<String> {
    std::env::var(name).ok().filter(|v| !v.trim().is_empty())
}

/// A yes/no setting: `true`/`false`, `1`/`0`, `yes`/`no`, `on`/`off` (any case).
pub fn parse_bool(name: &str, value: &str) -> anyhow::Result<bool> {
    match value.trim().to_ascii_lowercase().as_str() {
        "1" | "true" | "yes" | "on" => Ok(true),
        "0" | "false" | "no" | "off" => Ok(false),
        _ => bail!("env {name}={value:?}: expected true or false"),
    }
}

/// A number or other `FromStr` setting; the error names the variable and the value.
pub fn parse<T>(name: &str, value: &str) -> anyhow::Result<T>
where
    T: FromStr,
    T::Err: Display + Send + Sync + std::error::Error + 'static,
{
    value.trim().parse().with_context(|| {
        format!(
            "env {name}={value:?} is not a valid {}",
            std::any::type_name::<T>()
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bools_and_numbers_parse_with_named_errors() {
        assert!(parse_bool("LOOP", " On ").unwrap());
        assert!(!parse_bool("LOOP", "0").unwrap());
        let err = parse_bool("LOOP", "maybe").unwrap_err().to_string();
        assert!(err.contains("LOOP") && err.contains("maybe"), "{err}");
        assert_eq!(parse::<f64>("SPEED", " 2.5").unwrap(), 2.5);
        let err = format!("{:#}", parse::<u64>("CHUNK_SIZE", "-1").unwrap_err());
        assert!(err.contains("CHUNK_SIZE") && err.contains("-1"), "{err}");
    }
}
