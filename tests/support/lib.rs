//! Helpers for the dataflow tests: find the built node binaries and run a dataflow with `dora run`.
//!
//! The binaries come from `./scripts/setup.sh` (which `./scripts/test.sh` runs first): it builds
//! the workspace in release and links every binary into `bin/` at the repository root.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};

/// The repository root.
pub fn repo_root() -> PathBuf {
    manifest_dir()
        .parent()
        .expect("tests/ has a parent")
        .to_path_buf()
}

/// This package's folder, as `cargo test` tells the test at run time. Not `env!`: clones of
/// the repository share one build cache, and a test binary built in another clone (sources
/// unchanged, so not rebuilt) would point into that clone.
pub fn manifest_dir() -> PathBuf {
    std::env::var_os("CARGO_MANIFEST_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")))
}

/// Absolute path of a workspace binary, e.g. `replayer`.
pub fn binary(name: &str) -> Result<PathBuf> {
    let linked = repo_root().join("bin").join(name);
    let path = std::fs::canonicalize(&linked).with_context(|| {
        format!(
            "binary `{name}` not found at {} — run ./scripts/setup.sh (or ./scripts/test.sh) first",
            linked.display()
        )
    })?;
    Ok(path)
}

/// What a finished `dora run` printed.
#[derive(Debug)]
pub struct RunOutput {
    pub stdout: String,
    pub stderr: String,
    pub elapsed: Duration,
}

/// Writes `yaml` to `dir/dataflow.yml` and runs it with `dora run`, failing if dora fails or the
/// dataflow outlives `stop_after` by a wide margin.
pub fn dora_run(dir: &Path, yaml: &str, stop_after: Duration) -> Result<RunOutput> {
    let file = dir.join("dataflow.yml");
    std::fs::write(&file, yaml).with_context(|| format!("writing {}", file.display()))?;
    let start = Instant::now();
    let output = Command::new("dora")
        .arg("run")
        .arg(&file)
        .arg("--stop-after")
        .arg(format!("{}s", stop_after.as_secs().max(1)))
        .current_dir(dir)
        .output()
        .context("starting `dora run` (is the dora CLI on PATH? source scripts/env.sh)")?;
    let out = RunOutput {
        stdout: String::from_utf8_lossy(&output.stdout).into_owned(),
        stderr: String::from_utf8_lossy(&output.stderr).into_owned(),
        elapsed: start.elapsed(),
    };
    if !output.status.success() {
        bail!(
            "dora run failed ({}):\nstdout:\n{}\nstderr:\n{}",
            output.status,
            out.stdout,
            out.stderr
        );
    }
    Ok(out)
}

/// YAML-quoted absolute path, for dataflow files written by tests.
pub fn yaml_path(path: &Path) -> String {
    serde_json::to_string(&path.display().to_string()).expect("a path serialises")
}

/// The Project Aria test recordings: `GAZE2ACT_ARIA_FIXTURES`, `../shared/fixtures/aria` beside
/// the checkout, or the copy scripts/setup.sh keeps in the deps folder (for clones elsewhere).
pub fn aria_fixtures() -> Result<PathBuf> {
    let deps = std::env::var_os("GAZE2ACT_DEPS")
        .map(PathBuf::from)
        .or_else(|| {
            std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".cache/gaze2act/deps"))
        });
    let candidates: Vec<PathBuf> = std::env::var_os("GAZE2ACT_ARIA_FIXTURES")
        .map(PathBuf::from)
        .into_iter()
        .chain([repo_root().join("../shared/fixtures/aria")])
        .chain(deps.map(|d| d.join("shared/fixtures/aria")))
        .collect();
    candidates
        .iter()
        .find(|d| d.join("gen1_gaze_to_rgb_pixel_golden.json").is_file())
        .cloned()
        .with_context(|| {
            format!("the Aria fixtures are in none of {candidates:?}: run ./scripts/setup.sh")
        })
}
