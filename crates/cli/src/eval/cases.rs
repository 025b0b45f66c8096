//! One line of `cases.jsonl`: the input of `gaze2act ground --batch` plus the ground truth the
//! scorer reads. Paths are relative to the folder of the JSONL file.

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use serde::{Deserialize, Serialize};

/// One evaluation case.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CaseRecord {
    /// Unique case id, `<category>-<index>` (e.g. `ambiguous_cup-003`).
    pub case: String,
    /// Reported category (a suite group, `stereo_random` / `stereo_grid`, or
    /// `homography_rot{angle}`).
    pub category: String,
    /// Suite name (`object-level`, `part-level`, `stereo`, …).
    pub suite: String,
    /// Ego image (PNG, RGB8).
    pub ego: String,
    /// Gaze point `[u, v]` in ego-image pixels (top-left corner at (0, 0), centre of the top-left
    /// pixel at (0.5, 0.5)).
    pub gaze: [f32; 2],
    /// Robot image (PNG, RGB8).
    pub robot: String,
    /// Where `ground` writes its JSON answer.
    pub out_json: String,
    /// Where `ground` writes its mask (8-bit PNG, 255 inside).
    pub out_mask: String,
    /// Ground-truth target object mask in the robot view (8-bit PNG, 255 inside).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gt_mask: Option<String>,
    /// Ground-truth target part mask in the robot view (part-level cases).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gt_part_mask: Option<String>,
    /// Ground-truth corresponding point `[x, y]` in robot-image pixels (same convention as
    /// `gaze`), where known (stereo and homography cases).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gt_point: Option<[f64; 2]>,
    /// Ground-truth target mask in the ego view (for diagnosing the ego-side segmentation).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gt_ego_mask: Option<String>,
    /// The sim object the gaze is on.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub target: Option<String>,
    /// The target part (part-level cases).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub target_part: Option<String>,
    /// The look-alike distractors in the scene.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub distractors: Vec<String>,
    /// The ego camera's pinhole model and gravity in its frame (simulated cases; what the
    /// Aria's calibration and IMU give), for grounding on the table plane.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ego_camera: Option<gaze2act_messages::CameraGeometry>,
    /// The robot camera's, likewise.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub robot_camera: Option<gaze2act_messages::CameraGeometry>,
    /// Ego image size `[width, height]`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ego_size: Option<[u32; 2]>,
    /// Robot-view pixel count of the target object.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gt_pixels: Option<usize>,
    /// Ego-view pixel count of the target object.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gt_ego_pixels: Option<usize>,
    /// Robot-view pixel count of the target part (part-level cases).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gt_part_pixels: Option<usize>,
    /// Ego-view pixel count of the target part (part-level cases).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gt_ego_part_pixels: Option<usize>,
    /// The ego→robot plane homography, row-major 3×3, in the pixel convention of `gaze`
    /// (homography cases: `gt_point = H(gaze)`; for debugging).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub homography: Option<[f64; 9]>,
}

/// Reads a cases file; blank lines are skipped, a malformed line is an error naming its number.
pub fn read_cases(path: &Path) -> Result<Vec<CaseRecord>> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    text.lines()
        .enumerate()
        .filter(|(_, line)| !line.trim().is_empty())
        .map(|(i, line)| {
            serde_json::from_str(line)
                .with_context(|| format!("{} line {}: not a case record", path.display(), i + 1))
        })
        .collect()
}

/// Writes `cases` as JSONL to `dir/cases.jsonl` (through a temporary name, so a file that exists
/// is complete).
pub fn write_cases(dir: &Path, cases: &[CaseRecord]) -> Result<PathBuf> {
    let path = dir.join("cases.jsonl");
    let partial = dir.join("cases.jsonl.partial");
    let mut out = std::io::BufWriter::new(
        std::fs::File::create(&partial)
            .with_context(|| format!("creating {}", partial.display()))?,
    );
    for case in cases {
        serde_json::to_writer(&mut out, case)?;
        out.write_all(b"\n")?;
    }
    out.flush()
        .with_context(|| format!("writing {}", partial.display()))?;
    drop(out);
    std::fs::rename(&partial, &path)
        .with_context(|| format!("renaming {} to {}", partial.display(), path.display()))?;
    Ok(path)
}

/// The folder `ground` writes its answers into, relative to the cases file.
pub const PRED_DIR: &str = "pred";

/// `out_json` and `out_mask` of a case.
pub fn prediction_paths(case: &str) -> (String, String) {
    (
        format!("{PRED_DIR}/{case}.json"),
        format!("{PRED_DIR}/{case}_mask.png"),
    )
}
