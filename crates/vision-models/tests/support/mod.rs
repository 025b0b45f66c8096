//! Shared by the parity tests: the reference implementations (PyTorch code from the wheels and
//! transformers, in `$GAZE2ACT_DEPS/python-vision`, installed by scripts/setup.sh), the real test
//! images, and the exchange of tensors through safetensors files.
#![allow(dead_code)]

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::process::Command;

use gaze2act_vision_models::sam::{Prompt, PromptTensors};
use tch::{Kind, Tensor};

pub fn deps() -> PathBuf {
    std::env::var_os("GAZE2ACT_DEPS").map_or_else(
        || {
            let home = std::env::var_os("HOME").expect("HOME is set");
            PathBuf::from(home).join(".cache/gaze2act/deps")
        },
        PathBuf::from,
    )
}

/// Runs `tests/reference/<script>` with the reference packages and PyTorch on the path, offline.
/// Panics with the script's stderr when it fails.
pub fn run_reference(script: &str, args: &[&str]) {
    let script_path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/reference")
        .join(script);
    let deps = deps();
    let python_path = format!(
        "{}:{}",
        deps.join("python-vision").display(),
        deps.join("python").display()
    );
    let output = Command::new("python3")
        .arg(&script_path)
        .args(args)
        .env("PYTHONPATH", python_path)
        .env("HF_HUB_OFFLINE", "1")
        .env("USE_HUB_KERNELS", "0")
        .env("TRANSFORMERS_NO_ADVISORY_WARNINGS", "1")
        .env("OMP_NUM_THREADS", "2")
        .output()
        .expect("python3 runs");
    assert!(
        output.status.success(),
        "reference {script} failed (run scripts/setup.sh to install $GAZE2ACT_DEPS/python-vision):\n{}",
        String::from_utf8_lossy(&output.stderr)
    );
}

/// The real photographs the parity tests run on: the Aria RGB frames beside the checkout and
/// the Middlebury motorcycle pair (both put in place by scripts/setup.sh).
pub fn real_images() -> Vec<PathBuf> {
    let mut found = Vec::new();
    let aria_dirs = [
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/fixtures/aria/frames"),
        deps().join("shared/fixtures/aria/frames"),
    ];
    if let Some(dir) = aria_dirs.iter().find(|d| d.is_dir()) {
        let mut frames: Vec<PathBuf> = std::fs::read_dir(dir)
            .expect("Aria frames folder is readable")
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|x| x == "png"))
            .collect();
        frames.sort();
        found.extend(frames);
    }
    let middlebury = deps().join("fixtures/middlebury");
    for name in ["motorcycle_left.png", "motorcycle_right.png"] {
        found.push(middlebury.join(name));
    }
    for path in &found {
        assert!(
            path.is_file(),
            "{} is missing: run scripts/setup.sh",
            path.display()
        );
    }
    assert!(
        found.len() >= 4,
        "expected the Aria frames and the Middlebury pair, found {found:?}"
    );
    found
}

pub fn read_tensors(path: &Path) -> HashMap<String, Tensor> {
    Tensor::read_safetensors(path)
        .unwrap_or_else(|e| panic!("reading {}: {e}", path.display()))
        .into_iter()
        .collect()
}

pub fn max_abs_diff(a: &Tensor, b: &Tensor) -> f64 {
    assert_eq!(a.size(), b.size(), "shapes differ");
    (a - b).abs().max().double_value(&[])
}

/// The parity tests' tolerance: max abs difference of every output (masks as logits).
pub const TOLERANCE: f64 = 1e-4;

/// Max abs differences, printed and checked against [`TOLERANCE`].
#[derive(Default)]
pub struct Diffs {
    line: String,
    pub worst: f64,
}

impl Diffs {
    pub fn check(&mut self, what: &str, ours: &Tensor, reference: &Tensor) -> f64 {
        let d = max_abs_diff(ours, reference);
        let scale = reference.abs().max().double_value(&[]);
        self.line += &format!(" {what} {d:.1e} (|ref| ≤ {scale:.2});");
        assert!(
            d <= TOLERANCE,
            "{what}: max abs diff {d:.3e} above {TOLERANCE}"
        );
        self.worst = self.worst.max(d);
        d
    }

    pub fn print(&mut self, head: &str) {
        println!("{head}:{}", self.line);
        self.line.clear();
    }
}

pub fn floats(t: &Tensor) -> Vec<f64> {
    Vec::<f64>::try_from(t.to_kind(Kind::Double).flatten(0, -1)).expect("floats")
}

/// A reference case's prompt tensors (`{case}.points` etc. in the reference's outputs).
pub fn case_prompts(outputs: &HashMap<String, Tensor>, case: &str) -> PromptTensors {
    let take = |k: &str| {
        outputs
            .get(&format!("{case}.{k}"))
            .map(Tensor::shallow_clone)
    };
    PromptTensors {
        points: take("points"),
        labels: take("labels"),
        boxes: take("boxes"),
        masks: take("masks"),
    }
}

/// The single-image API's [`Prompt`] holding the values of a batch-1 case's tensors.
pub fn prompt_of(prompts: &PromptTensors) -> Prompt {
    let points = prompts.points.as_ref().map_or_else(Vec::new, |p| {
        floats(p).chunks(2).map(|c| [c[0], c[1]]).collect()
    });
    let labels = prompts.labels.as_ref().map_or_else(Vec::new, |l| {
        floats(l).into_iter().map(|v| v as i64).collect()
    });
    let bbox = prompts.boxes.as_ref().map(|b| {
        let v = floats(b);
        [v[0], v[1], v[2], v[3]]
    });
    Prompt {
        points,
        labels,
        bbox,
        mask_logits: prompts.masks.as_ref().map(|m| m.get(0).get(0)),
    }
}
