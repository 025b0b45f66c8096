//! Startup helpers shared by the gaze2act dora nodes, so that every node logs the same way and
//! reads its `env:` settings from the dataflow YAML with the same spellings and error messages.
//! [`events::next_in_arrival_order`] reads dora events without the scheduler's reordering;
//! [`policy_loop`] is the event loop of the stages that turn observations into action chunks.

pub mod events;
pub mod policy_loop;

use std::fmt::Display;
use std::str::FromStr;

use anyhow::{Context, bail};

/// The log filter unless `RUST_LOG` says otherwise: our crates at `info`, the transports under
/// them (rustdds, zenoh and its crates, whose targets all start with these names) only at
/// `error`, because they warn about routine discovery, scouting and shutdown events; likewise
/// dora's node API, which warns of every output's first sends as a "dora-rs/dora#2742
/// diagnostic".
pub const DEFAULT_LOG_FILTER: &str = "info,rustdds=error,zenoh=error,dora_node_api::node=error";

/// Logs to stderr (dora captures it per node), filtered by `RUST_LOG`, else
/// [`DEFAULT_LOG_FILTER`].
pub fn init_logging() {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(DEFAULT_LOG_FILTER)),
        )
        .with_writer(std::io::stderr)
        .init();
}

/// Rate-limits a repeated log line: the first call is let through, then at most one per
/// `every`, each saying how many were held back in between. For "still waiting" messages:
/// said once, then at a slow interval.
#[derive(Debug, Clone)]
pub struct Throttle {
    every: std::time::Duration,
    last: Option<std::time::Instant>,
    held: u64,
}

impl Throttle {
    pub fn new(every: std::time::Duration) -> Self {
        Self {
            every,
            last: None,
            held: 0,
        }
    }

    /// `Some(occurrences since the last line, this one included)` when a line is due.
    pub fn ready(&mut self) -> Option<u64> {
        self.held += 1;
        let now = std::time::Instant::now();
        if self
            .last
            .is_some_and(|t| now.duration_since(t) < self.every)
        {
            return None;
        }
        self.last = Some(now);
        Some(std::mem::take(&mut self.held))
    }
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
    fn throttle_says_it_once_then_slowly() {
        let mut t = Throttle::new(std::time::Duration::from_millis(50));
        assert_eq!(t.ready(), Some(1));
        assert_eq!(t.ready(), None);
        assert_eq!(t.ready(), None);
        std::thread::sleep(std::time::Duration::from_millis(60));
        assert_eq!(t.ready(), Some(3));
    }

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
