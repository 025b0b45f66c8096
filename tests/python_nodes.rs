//! The Python device nodes (`nodes/<node>/<node_name>.py`, started as `bin/<node>` through
//! `nodes/pylib/run-node`): their Python unit tests run here, so `cargo test` fails when they
//! fail, and each node runs in a real `dora run`.
//!
//! Sections: shared helpers; `gaze2act_nodes` (nodes/pylib); RealSense
//! (nodes/realsense-capture); Aria (nodes/aria-capture; its dataflows are in aria_dataflow.rs).
//! Each node keeps its tests in its own section.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

use anyhow::{Context, Result, bail, ensure};
use gaze2act_dataflow_tests::{aria_fixtures, dora_run, repo_root, yaml_path};
use gaze2act_messages::{DepthImage, Image, ImageEncoding, Message};
use gaze2act_recording::RecordingReader;

// ---- shared: run Python the way nodes/pylib/run-node does ----------------------------------

/// `$GAZE2ACT_DEPS/python-devices`, where scripts/setup.sh installs dora-rs, pyrealsense2 and
/// the Aria SDKs.
fn python_devices() -> Result<PathBuf> {
    let deps = match std::env::var_os("GAZE2ACT_DEPS") {
        Some(d) => PathBuf::from(d),
        None => {
            let cache = std::env::var_os("XDG_CACHE_HOME")
                .map(PathBuf::from)
                .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".cache")))
                .context("neither GAZE2ACT_DEPS nor HOME is set")?;
            cache.join("gaze2act/deps")
        }
    };
    let dir = deps.join("python-devices");
    ensure!(
        dir.is_dir(),
        "{} is missing: run ./scripts/setup.sh (it installs the Python device nodes' packages)",
        dir.display()
    );
    Ok(dir)
}

/// The launcher's PYTHONPATH for `node`: the device packages, our shared modules, the node's
/// folder (nothing else: the PyTorch folder's numpy must not shadow theirs).
fn launcher_pythonpath(node: &str) -> Result<String> {
    let root = repo_root();
    let paths = [
        python_devices()?,
        root.join("nodes/pylib"),
        root.join("nodes").join(node),
    ];
    Ok(paths
        .iter()
        .map(|p| p.display().to_string())
        .collect::<Vec<_>>()
        .join(":"))
}

/// Runs `python3 -m unittest discover` in `dir` (with `env` added); fails if any test fails,
/// is skipped, or none ran.
fn python_unittests(dir: &Path, pythonpath: &str, env: &[(&str, &Path)]) -> Result<()> {
    let mut command = Command::new("python3");
    for (key, value) in env {
        command.env(key, value);
    }
    let output = command
        .args(["-m", "unittest", "discover", "-v", "-s"])
        .arg(dir)
        .env("PYTHONPATH", pythonpath)
        .env("PYTHONDONTWRITEBYTECODE", "1")
        .current_dir(dir)
        .output()
        .context("starting python3")?;
    let log = String::from_utf8_lossy(&output.stderr);
    eprintln!("{log}");
    ensure!(
        output.status.success(),
        "Python unit tests in {} failed ({}):\n{log}",
        dir.display(),
        output.status
    );
    // Python 3.11 exits 0 when discovery finds nothing; a renamed folder must not pass silently.
    let ran = log
        .lines()
        .find_map(|l| {
            l.strip_prefix("Ran ")?
                .split(' ')
                .next()?
                .parse::<usize>()
                .ok()
        })
        .unwrap_or(0);
    ensure!(ran > 0, "no Python tests found in {}", dir.display());
    ensure!(
        !log.contains("skipped="),
        "Python tests in {} were skipped:\n{log}",
        dir.display()
    );
    Ok(())
}

/// `bin/<node>` as the dataflow files name it (scripts/setup.sh links it to the node folder's
/// launcher, which calls nodes/pylib/run-node).
fn python_node(node: &str) -> Result<PathBuf> {
    let link = repo_root().join("bin").join(node);
    ensure!(
        link.exists(),
        "{} is missing: run ./scripts/setup.sh (it links bin/{node} to nodes/{node}/{node})",
        link.display()
    );
    Ok(link)
}

/// The node's log as dora wrote it under `dir/out/<dataflow id>/log_<node>.jsonl`.
fn node_log(dir: &Path, node: &str) -> Result<String> {
    let mut log = String::new();
    for run in std::fs::read_dir(dir.join("out")).context("dora's out/ folder")? {
        let file = run?.path().join(format!("log_{node}.jsonl"));
        if file.exists() {
            log += &std::fs::read_to_string(&file)?;
        }
    }
    ensure!(!log.is_empty(), "no log of {node} under {}", dir.display());
    Ok(log)
}

fn assert_no_traceback(log: &str) -> Result<()> {
    ensure!(
        !log.contains("Traceback (most recent call last)"),
        "the node printed a Python traceback:\n{log}"
    );
    Ok(())
}

// ---- gaze2act_nodes (nodes/pylib): the contracts the Python nodes send -------------------

#[test]
fn pylib_unit_tests() -> Result<()> {
    let pythonpath = format!(
        "{}:{}",
        python_devices()?.display(),
        repo_root().join("nodes/pylib").display()
    );
    python_unittests(&repo_root().join("nodes/pylib/tests"), &pythonpath, &[])
}

// ---- RealSense (nodes/realsense-capture) -------------------------------------------------

const REALSENSE: &str = "realsense-capture";
const NO_DEVICE_MESSAGE: &str = "no RealSense device is connected";

#[test]
fn realsense_unit_tests() -> Result<()> {
    python_unittests(
        &repo_root().join("nodes/realsense-capture/tests"),
        &launcher_pythonpath(REALSENSE)?,
        &[],
    )
}

fn realsense_yaml(env: &str) -> Result<String> {
    Ok(format!(
        "nodes:
  - id: {REALSENSE}
    path: {path}
    outputs: [robot_image]
    env:
{env}",
        path = yaml_path(&python_node(REALSENSE)?),
    ))
}

/// No camera here: the node says so once, keeps looking, and ends cleanly when stopped.
#[test]
fn realsense_without_camera_waits_until_stopped() -> Result<()> {
    let dir = tempfile::tempdir()?;
    let yaml = realsense_yaml("      RETRY_S: \"1\"\n")?;
    let run = dora_run(dir.path(), &yaml, Duration::from_secs(5))
        .context("dora run must succeed: the waiting node ends cleanly on Stop")?;
    let log = node_log(dir.path(), REALSENSE)?;
    let all = format!("{log}\n{}\n{}", run.stdout, run.stderr);
    ensure!(
        log.matches(NO_DEVICE_MESSAGE).count() == 1,
        "the no-device message must appear once in the node's log (it looked ~5 times):\n{log}"
    );
    for hint in ["rs-enumerate-devices", "USB 3", "looking again every 1 s"] {
        ensure!(log.contains(hint), "`{hint}` missing from:\n{log}");
    }
    assert_no_traceback(&all)?;
    ensure!(
        run.elapsed < Duration::from_secs(25),
        "the node did not end on Stop ({:?})",
        run.elapsed
    );
    Ok(())
}

/// With NO_DEVICE=exit the node fails at once with the same message, and so does `dora run`.
#[test]
fn realsense_without_camera_exit_choice_fails() -> Result<()> {
    let dir = tempfile::tempdir()?;
    let yaml = realsense_yaml("      NO_DEVICE: exit\n")?;
    let err = match dora_run(dir.path(), &yaml, Duration::from_secs(30)) {
        Ok(run) => bail!("dora run succeeded without a camera:\n{}", run.stdout),
        Err(e) => format!("{e:#}"),
    };
    let log = node_log(dir.path(), REALSENSE)?;
    ensure!(log.contains(NO_DEVICE_MESSAGE), "{log}");
    ensure!(log.contains("exiting (NO_DEVICE=exit)"), "{log}");
    assert_no_traceback(&format!("{log}\n{err}"))
}

/// The node's loop with a scripted camera (tests/scripted_camera.py) in a real dataflow: what
/// it sends is what the Rust decoders accept, pixel for pixel.
#[test]
fn realsense_frames_decode_in_rust() -> Result<()> {
    let dir = tempfile::tempdir()?;
    let output = dir.path().join("frames.mcap");
    let script = repo_root().join("nodes/realsense-capture/tests/scripted_camera.py");
    let launcher = dir.path().join("scripted-camera");
    std::fs::write(
        &launcher,
        format!(
            "#!/bin/sh\nexport PYTHONPATH={}\nexec python3 {}\n",
            shell_quote(&launcher_pythonpath(REALSENSE)?),
            shell_quote(&script.display().to_string())
        ),
    )?;
    make_executable(&launcher)?;
    let yaml = format!(
        "nodes:
  - id: {REALSENSE}
    path: {launcher}
    outputs: [robot_image, robot_depth]
  - id: recorder
    path: {recorder}
    inputs:
      robot_image: {{ source: {REALSENSE}/robot_image, queue_size: 100, queue_policy: backpressure }}
      robot_depth: {{ source: {REALSENSE}/robot_depth, queue_size: 100, queue_policy: backpressure }}
    env:
      OUTPUT: {output}
      FOXGLOVE_IMAGES: \"false\"
",
        launcher = yaml_path(&launcher),
        recorder = yaml_path(&gaze2act_dataflow_tests::binary("recorder")?),
        output = yaml_path(&output),
    );
    let run = dora_run(dir.path(), &yaml, Duration::from_secs(8))?;
    assert_no_traceback(&format!("{}\n{}", run.stdout, run.stderr))?;
    let (messages, _) = RecordingReader::open(&output)?.read_all()?;
    let images: Vec<Image> = messages
        .iter()
        .filter(|m| m.topic == "robot_image")
        .map(|m| Image::decode(&m.topic, m.array.as_ref(), &m.parameters))
        .collect::<Result<_, _>>()?;
    let depths: Vec<DepthImage> = messages
        .iter()
        .filter(|m| m.topic == "robot_depth")
        .map(|m| DepthImage::decode(&m.topic, m.array.as_ref(), &m.parameters))
        .collect::<Result<_, _>>()?;
    // The scripted camera sends 5 frames; dora may drop the first while the recorder starts.
    ensure!(
        (4..=5).contains(&images.len()) && (4..=5).contains(&depths.len()),
        "{} images, {} depth frames\n{}",
        images.len(),
        depths.len(),
        run.stdout
    );
    for (image, depth) in images.iter().zip(&depths) {
        ensure!((image.width, image.height) == (64, 48));
        ensure!(image.encoding == ImageEncoding::Rgb8 && image.frame_id == "robot/head");
        // YUYV red and blue (BT.601 limited range) became rgb8 (255, 0, 0) and (0, 0, 255).
        ensure!(image.data[..3] == [255, 0, 0], "{:?}", &image.data[..3]);
        ensure!(image.data[63 * 3..64 * 3] == [0, 0, 255]);
        ensure!(depth.depth_scale_m == 0.001 && depth.frame_id == "robot/head");
        ensure!(depth.data[..3] == [0, 1, 2] && depth.data.len() == 64 * 48);
        ensure!(depth.metres_at(10, 0) == Some(0.01));
        // One capture: the same seq (device frame number) and stamp, 3 ms before receipt.
        ensure!(image.seq == depth.seq && image.stamp_ns == depth.stamp_ns);
        ensure!((101..=105).contains(&image.seq), "seq {}", image.seq);
    }
    ensure!(images.windows(2).all(|w| w[1].seq == w[0].seq + 1));
    Ok(())
}

fn shell_quote(s: &str) -> String {
    format!("'{}'", s.replace('\'', "'\\''"))
}

fn make_executable(path: &Path) -> Result<()> {
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(path, std::fs::Permissions::from_mode(0o755))?;
    Ok(())
}

// ---- Aria (nodes/aria-capture) -------------------------------------------------------------

const ARIA: &str = "aria-capture";

/// aria_data on the real recordings: calibration = the golden's, frames and MPS gaze in
/// device-time order, Gen2's combined gaze origin.
#[test]
fn aria_unit_tests() -> Result<()> {
    let fixtures = aria_fixtures()?;
    let dir = repo_root().join("nodes").join(ARIA).join("tests");
    python_unittests(
        &dir,
        &launcher_pythonpath(ARIA)?,
        &[("GAZE2ACT_ARIA_FIXTURES", fixtures.as_path())],
    )
}

/// Live streaming with no glasses attached: one clear error naming what to check, exit 1, no
/// traceback (this machine has no Aria glasses).
#[test]
fn aria_live_without_glasses_exits_with_a_clear_message() -> Result<()> {
    let dir = tempfile::tempdir()?;
    let yaml = format!(
        "nodes:
  - id: {ARIA}
    path: {path}
    outputs: [image, raw_gaze, calibration]
    env:
      SOURCE: live
      DEVICE: gen2
",
        path = yaml_path(&python_node(ARIA)?),
    );
    let err = match dora_run(dir.path(), &yaml, Duration::from_secs(60)) {
        Ok(run) => bail!("dora run succeeded without glasses:\n{}", run.stdout),
        Err(e) => format!("{e:#}"),
    };
    let log = node_log(dir.path(), ARIA)?;
    ensure!(log.contains("no Aria Gen2 glasses"), "{log}");
    ensure!(
        log.contains("SOURCE=vrs"),
        "the message says how to replay instead:\n{log}"
    );
    assert_no_traceback(&format!("{log}\n{err}"))
}
