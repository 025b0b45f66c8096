//! `gaze2act voice detect` on Debian's real speech (pocketsphinx-testdata): one JSON line per
//! detection, nothing for a clip without the phrase, named errors for an unknown word and a
//! truncated file.

use std::process::{Command, Output};

use anyhow::{Context, Result, ensure};
use gaze2act_dataflow_tests::{binary, repo_root};
use gaze2act_voice::testdata;

fn detect(args: &[&str]) -> Result<Output> {
    Command::new(binary("gaze2act")?)
        .args(["voice", "detect"])
        .args(args)
        .current_dir(repo_root())
        .output()
        .context("running gaze2act voice detect")
}

fn clip(name: &str) -> Result<String> {
    let path = testdata::clip(name).map_err(anyhow::Error::msg)?;
    Ok(path.display().to_string())
}

fn lines(out: &Output) -> Result<Vec<serde_json::Value>> {
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).with_context(|| format!("not JSON: {l:?}")))
        .collect()
}

#[test]
fn detect_prints_one_json_line_per_detection() -> Result<()> {
    let out = detect(&[
        "--audio",
        &clip("goforward.raw")?,
        "--keyword",
        "go forward",
    ])?;
    ensure!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let found = lines(&out)?;
    println!("{found:?}");
    ensure!(found.len() == 1, "{found:?}");
    ensure!(found[0]["keyword"] == "go forward", "{found:?}");
    let t_s = found[0]["t_s"].as_f64().context("t_s is a number")?;
    ensure!(
        (1.2..1.7).contains(&t_s),
        "t_s {t_s}: the spotter fires about 1.4 s in"
    );
    let (start, end) = (found[0]["start_s"].as_f64(), found[0]["end_s"].as_f64());
    ensure!(
        matches!((start, end), (Some(a), Some(b)) if a < b && b <= t_s),
        "the phrase's bounds {start:?}..{end:?} come before t_s {t_s}"
    );
    // PocketSphinx says nothing on stderr (its log is off).
    ensure!(
        out.stderr.is_empty(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );

    // Two keywords, one with its own threshold, in time order.
    let out = detect(&[
        "--audio",
        &clip("goforward.raw")?,
        "--keyword",
        "ten meters/1e-5",
        "--keyword",
        "go forward",
    ])?;
    ensure!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let found: Vec<String> = lines(&out)?
        .iter()
        .map(|v| v["keyword"].as_str().unwrap_or_default().to_owned())
        .collect();
    ensure!(found == ["go forward", "ten meters"], "{found:?}");
    Ok(())
}

#[test]
fn a_clip_without_the_phrase_prints_nothing() -> Result<()> {
    for name in ["numbers.raw", "cards/002.wav"] {
        let out = detect(&[
            "--audio",
            &clip(name)?,
            "--keyword",
            "go forward",
            "--threshold",
            "1e-5",
        ])?;
        ensure!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        ensure!(
            out.stdout.is_empty(),
            "{name}: {}",
            String::from_utf8_lossy(&out.stdout)
        );
    }
    // The threshold matters: low enough, "four queen of clubs" passes for "go forward".
    let out = detect(&[
        "--audio",
        &clip("cards/002.wav")?,
        "--keyword",
        "go forward/1e-20",
    ])?;
    ensure!(
        lines(&out)?.len() == 1,
        "{}",
        String::from_utf8_lossy(&out.stdout)
    );
    Ok(())
}

#[test]
fn unknown_words_and_bad_files_fail_with_their_name() -> Result<()> {
    let out = detect(&[
        "--audio",
        &clip("goforward.raw")?,
        "--keyword",
        "go gazetoactzz",
    ])?;
    let stderr = String::from_utf8_lossy(&out.stderr);
    ensure!(!out.status.success(), "an unknown word must fail");
    ensure!(
        stderr.contains("\"gazetoactzz\"") && stderr.contains("dictionary"),
        "{stderr}"
    );

    let dir = tempfile::tempdir()?;
    let cut = dir.path().join("cut.raw");
    let bytes = std::fs::read(clip("goforward.raw")?)?;
    std::fs::write(&cut, &bytes[..1001])?;
    let out = detect(&[
        "--audio",
        &cut.display().to_string(),
        "--keyword",
        "go forward",
    ])?;
    let stderr = String::from_utf8_lossy(&out.stderr);
    ensure!(!out.status.success());
    ensure!(
        stderr.contains("cut.raw") && stderr.contains("1001 bytes"),
        "{stderr}"
    );
    Ok(())
}
