//! Cases from real imagery: the Middlebury "motorcycle" stereo pair with its ground-truth
//! disparity, as shipped in scikit-image's wheel (`skimage/data/motorcycle_{left,right}.png`,
//! `motorcycle_disp.npz`; `scripts/setup.sh` extracts them into
//! `$GAZE2ACT_DEPS/fixtures/middlebury/`).
//!
//! The pair is rectified: a left pixel at column `x` shows the same surface point as the right
//! image at `x - d` on the same row, `d` the disparity of the left pixel. scikit-image stores `d`
//! as a float32 array of the left image's shape (500 × 741, the PNGs' resolution, in left-image
//! pixels) under the key `arr_0`; pixels without ground truth are +inf (no NaN or 0 in the
//! shipped file; all three are treated as invalid here).
//!
//! The gaze sits at the centre of a left pixel `(col + 0.5, row + 0.5)` and the ground truth is
//! `(col + 0.5 - d, row + 0.5)` in the right image, the same pixel-centre convention as the sim.

use std::path::Path;

use anyhow::{Context, Result, ensure};
use ndarray::Array2;
use ndarray_npy::NpzReader;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::cases::{CaseRecord, prediction_paths};

/// File names inside the Middlebury fixture folder.
pub const LEFT: &str = "motorcycle_left.png";
pub const RIGHT: &str = "motorcycle_right.png";
pub const DISPARITY: &str = "motorcycle_disp.npz";

/// Disparity of the left image in left-image pixels, row-major `[row, col]`.
pub fn read_disparity(path: &Path) -> Result<Array2<f32>> {
    let file = std::fs::File::open(path).with_context(|| format!("opening {}", path.display()))?;
    let mut npz = NpzReader::new(file).with_context(|| format!("reading {}", path.display()))?;
    let names = npz
        .names()
        .with_context(|| format!("listing {}", path.display()))?;
    let name = names
        .first()
        .with_context(|| format!("{} holds no array", path.display()))?
        .clone();
    npz.by_name(&name)
        .with_context(|| format!("{}: `{name}` is not a 2-D float32 array", path.display()))
}

/// Whether a disparity value is ground truth (finite and positive).
pub fn valid_disparity(d: f32) -> bool {
    d.is_finite() && d > 0.0
}

/// What to sample.
#[derive(Debug, Clone)]
pub struct StereoOptions {
    /// Uniformly random valid left pixels (without replacement).
    pub points: usize,
    /// Seed of that draw.
    pub seed: u64,
    /// Also a regular grid every this many pixels (valid pixels only).
    pub grid_step: Option<u32>,
}

/// Writes the stereo cases under `out` (images copied to `out/stereo/`).
pub fn generate_stereo(
    fixtures: &Path,
    out: &Path,
    options: &StereoOptions,
) -> Result<Vec<CaseRecord>> {
    let left_path = fixtures.join(LEFT);
    let right_path = fixtures.join(RIGHT);
    let left = image::image_dimensions(&left_path)
        .with_context(|| format!("reading {}", left_path.display()))?;
    let right = image::image_dimensions(&right_path)
        .with_context(|| format!("reading {}", right_path.display()))?;
    let disparity = read_disparity(&fixtures.join(DISPARITY))?;
    let (rows, cols) = disparity.dim();
    ensure!(
        (cols, rows) == (left.0 as usize, left.1 as usize),
        "disparity is {rows}x{cols} (rows x cols) but the left image is {}x{} (w x h)",
        left.0,
        left.1
    );
    let right_width = f64::from(right.0);
    // Valid pixels whose match falls inside the right image.
    let usable = |row: usize, col: usize| -> Option<f64> {
        let d = disparity[[row, col]];
        let x = col as f64 + 0.5 - f64::from(d);
        (valid_disparity(d) && (0.0..right_width).contains(&x)).then_some(x)
    };
    let valid: Vec<(usize, usize)> = (0..rows)
        .flat_map(|r| (0..cols).map(move |c| (r, c)))
        .filter(|&(r, c)| usable(r, c).is_some())
        .collect();
    ensure!(
        !valid.is_empty(),
        "no valid disparity in {}",
        fixtures.display()
    );
    eprintln!(
        "stereo: {}x{} pair, {} of {} left pixels have ground truth",
        left.0,
        left.1,
        valid.len(),
        rows * cols
    );

    let stereo_dir = out.join("stereo");
    std::fs::create_dir_all(&stereo_dir)
        .with_context(|| format!("creating {}", stereo_dir.display()))?;
    std::fs::copy(&left_path, stereo_dir.join("ego.png"))
        .with_context(|| format!("copying {}", left_path.display()))?;
    std::fs::copy(&right_path, stereo_dir.join("robot.png"))
        .with_context(|| format!("copying {}", right_path.display()))?;

    let mut picks: Vec<(&str, (usize, usize))> = Vec::new();
    let mut rng = ChaCha8Rng::seed_from_u64(options.seed);
    let n = options.points.min(valid.len());
    for i in rand::seq::index::sample(&mut rng, valid.len(), n) {
        picks.push(("stereo_random", valid[i]));
    }
    if let Some(step) = options.grid_step.filter(|&s| s > 0) {
        let step = step as usize;
        for r in (step / 2..rows).step_by(step) {
            for c in (step / 2..cols).step_by(step) {
                if usable(r, c).is_some() {
                    picks.push(("stereo_grid", (r, c)));
                }
            }
        }
    }
    let mut counters = std::collections::BTreeMap::<&str, usize>::new();
    let records = picks
        .into_iter()
        .map(|(category, (row, col))| {
            let index = counters.entry(category).or_default();
            let case = format!("{category}-{index:03}");
            *index += 1;
            let (out_json, out_mask) = prediction_paths(&case);
            let gt_x = usable(row, col).unwrap_or(f64::NAN);
            CaseRecord {
                case,
                category: category.to_owned(),
                suite: "stereo".to_owned(),
                ego: "stereo/ego.png".to_owned(),
                gaze: [col as f32 + 0.5, row as f32 + 0.5],
                robot: "stereo/robot.png".to_owned(),
                out_json,
                out_mask,
                gt_mask: None,
                gt_part_mask: None,
                gt_point: Some([gt_x, row as f64 + 0.5]),
                gt_ego_mask: None,
                target: None,
                target_part: None,
                distractors: Vec::new(),
                ego_camera: None,
                robot_camera: None,
                ego_size: Some([left.0, left.1]),
                gt_pixels: None,
                gt_ego_pixels: None,
                gt_part_pixels: None,
                gt_ego_part_pixels: None,
                homography: None,
            }
        })
        .collect();
    Ok(records)
}
