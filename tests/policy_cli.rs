//! `gaze2act policy info`: parameter counts of the shipped config and of the defaults, and a
//! config error that names the key.

use std::process::Command;

use anyhow::{Context, Result, ensure};
use gaze2act_dataflow_tests::{binary, repo_root};
use serde_json::Value;

fn policy_info(extra: &[&str]) -> Result<std::process::Output> {
    Command::new(binary("gaze2act")?)
        .args(["policy", "info"])
        .args(extra)
        .current_dir(repo_root())
        .output()
        .context("running gaze2act policy info")
}

#[test]
fn info_counts_the_n1_5_head_and_its_gaze_branch() -> Result<()> {
    for extra in [&[][..], &["--config", "configs/policy.yml"][..]] {
        let out = policy_info(extra)?;
        ensure!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let json: Value = serde_json::from_slice(&out.stdout)?;
        let total = json["total"].as_i64().context("total")?;
        let gaze = json["gaze_branch"].as_i64().context("gaze_branch")?;
        let modules = json["parameters"].as_object().context("parameters")?;
        let summed: i64 = modules.values().filter_map(Value::as_i64).sum();
        ensure!(summed == total, "modules sum to {summed}, total {total}");
        // GR00T N1.5's head is ~1.07 B; the gaze branch adds its K/V and output projections.
        ensure!(
            (1_060_000_000..1_080_000_000).contains(&(total - gaze)),
            "{json}"
        );
        ensure!(
            gaze > 0 && modules.contains_key("gaze_encoder.w_fuse"),
            "{json}"
        );
    }
    Ok(())
}

#[test]
fn info_names_an_unknown_key() -> Result<()> {
    let dir = tempfile::tempdir()?;
    let path = dir.path().join("bad.yml");
    std::fs::write(&path, "action_head:\n  action_horizn: 3\n")?;
    let out = policy_info(&["--config", path.to_str().context("utf-8 path")?])?;
    ensure!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    ensure!(
        err.contains("action_horizn") && err.contains("action_horizon"),
        "{err}"
    );
    Ok(())
}

#[test]
fn bench_policy_prints_one_timing_line() -> Result<()> {
    let out = Command::new(binary("gaze2act")?)
        .args([
            "bench", "policy", "--preset", "small", "--iters", "2", "--warmup", "0",
        ])
        .current_dir(repo_root())
        .output()
        .context("running gaze2act bench policy")?;
    ensure!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let json: Value = serde_json::from_slice(&out.stdout)?;
    ensure!(
        json["stage"] == "policy" && json["size"] == "1x50" && json["iters"] == 2,
        "{json}"
    );
    ensure!(
        json["median_ms"].as_f64().is_some_and(|m| m > 0.0),
        "{json}"
    );
    let bad = Command::new(binary("gaze2act")?)
        .args(["bench", "policy", "--device", "cuda:7"])
        .output()?;
    let err = String::from_utf8_lossy(&bad.stderr);
    ensure!(
        !bad.status.success() && err.contains("CUDA devices"),
        "{err}"
    );
    Ok(())
}

#[test]
fn a_training_config_is_a_policy_config_too() -> Result<()> {
    // `policy info` and `bench policy` read `gaze2act train`'s configs (their `dataset` aside).
    let out = policy_info(&["--config", "configs/train-sim-reach.yml"])?;
    ensure!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let json: Value = serde_json::from_slice(&out.stdout)?;
    let total = json["total"].as_i64().context("total")?;
    ensure!(
        total > 0 && total < 10_000_000,
        "the tiny training preset: {json}"
    );
    let bench = Command::new(binary("gaze2act")?)
        .args([
            "bench",
            "policy",
            "--config",
            "configs/train-sim-reach.yml",
            "--iters",
            "2",
            "--warmup",
            "0",
        ])
        .current_dir(repo_root())
        .output()?;
    ensure!(
        bench.status.success(),
        "{}",
        String::from_utf8_lossy(&bench.stderr)
    );
    Ok(())
}
