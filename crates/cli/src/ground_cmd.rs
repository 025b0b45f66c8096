//! `gaze2act ground`: ground a gaze point of an ego image in a robot image — how demonstrations
//! are annotated and how grounding results are checked.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use gaze2act_messages::{CameraGeometry, PixelPoint};
use gaze2act_perception::{Cameras, Grounder, Grounding, PerceptionConfig};
use serde::Deserialize;
use serde_json::json;

/// Ground one gaze point, or a batch of cases in one process.
#[derive(Debug, clap::Args)]
#[command(after_help = "Examples:
  gaze2act ground --ego ego.png --gaze 251.5,233 --robot robot.png --out-json g.json --out-mask g.png
  gaze2act ground --batch cases.jsonl --config configs/perception.yml

OUT.json: {\"point\":[x,y],\"point_in_mask\":bool,\"bbox\":[x0,y0,x1,y1],\"score\":f,\"margin\":f,
           \"ambiguous\":bool, \"reason\":…, \"tie_break\":…}  (robot-image pixels; bbox max exclusive)
On bad input OUT.json is {\"error\": …} and no mask is written.
CASES.jsonl: one {\"ego\":…, \"gaze\":[u,v] or \"u,v\", \"robot\":…, \"out_json\":…, \"out_mask\":…,
             \"ego_camera\"/\"robot_camera\": {\"focal_px\":[fx,fy], \"principal_px\":[cx,cy], \"gravity\":[x,y,z]} (optional)}
per line, paths relative to the JSONL file's folder; other fields are ignored.")]
pub struct GroundArgs {
    /// Ego (first-person) image, PNG or JPEG, any size, colour or grayscale.
    #[arg(long, required_unless_present = "batch")]
    ego: Option<PathBuf>,
    /// Gaze point in ego-image pixels, `U,V`.
    #[arg(long, value_name = "U,V", required_unless_present = "batch")]
    gaze: Option<String>,
    /// Robot camera image, PNG or JPEG.
    #[arg(long, required_unless_present = "batch")]
    robot: Option<PathBuf>,
    /// Perception config (YAML, `grounding:` section); defaults when absent.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Where to write the result JSON.
    #[arg(long, required_unless_present = "batch")]
    out_json: Option<PathBuf>,
    /// Where to write the mask (8-bit PNG, 255 inside).
    #[arg(long)]
    out_mask: Option<PathBuf>,
    /// Also write the ego reference mask `M_ref` (8-bit PNG, ego-image size) — to check what
    /// the gaze selected.
    #[arg(long)]
    out_reference: Option<PathBuf>,
    /// JSONL file of cases, all grounded in one process.
    #[arg(long, conflicts_with_all = ["ego", "gaze", "robot", "out_json", "out_mask", "out_reference"])]
    batch: Option<PathBuf>,
    /// Keep the segmenter's answers in this folder and reuse them on later runs: a sweep over
    /// grounding settings (`scene:`, `correspondence:`) then segments each image once. Keyed by
    /// the segmenter's config, its model files and the image, so nothing stale is reused.
    #[arg(long, value_name = "DIR")]
    segment_cache: Option<PathBuf>,
}

#[derive(Debug, Deserialize)]
struct Case {
    ego: PathBuf,
    gaze: GazeField,
    robot: PathBuf,
    out_json: PathBuf,
    #[serde(default)]
    out_mask: Option<PathBuf>,
    /// Both cameras' geometry, where the case has it: grounding then matches the scene on the
    /// table plane (`scene.ground_plane`).
    #[serde(default)]
    ego_camera: Option<CameraGeometry>,
    #[serde(default)]
    robot_camera: Option<CameraGeometry>,
}

#[derive(Debug, Deserialize)]
#[serde(untagged)]
enum GazeField {
    Pair([f64; 2]),
    Text(String),
}

pub fn run(args: GroundArgs) -> Result<()> {
    let config = PerceptionConfig::from_optional_file(args.config.as_deref())?;
    let mut grounder =
        Grounder::new(config.grounding).context("building the grounding backends")?;
    if let Some(dir) = &args.segment_cache {
        grounder = grounder.with_segment_cache(dir)?;
    }
    if let Some(batch) = &args.batch {
        return run_batch(&grounder, batch);
    }
    let (Some(ego), Some(gaze), Some(robot), Some(out_json)) =
        (&args.ego, &args.gaze, &args.robot, &args.out_json)
    else {
        bail!("--ego, --gaze, --robot and --out-json are required without --batch");
    };
    let outcome = parse_gaze(gaze).and_then(|g| ground_files(&grounder, ego, g, robot, None));
    write_outcome(&outcome, out_json, args.out_mask.as_deref())?;
    match outcome {
        Ok(g) => {
            if let Some(path) = &args.out_reference {
                g.reference
                    .to_gray()
                    .save(path)
                    .with_context(|| format!("writing {}", path.display()))?;
            }
            eprintln!("{}", summary(&g));
            Ok(())
        }
        Err(e) => Err(e),
    }
}

fn run_batch(grounder: &Grounder, batch: &Path) -> Result<()> {
    let text = std::fs::read_to_string(batch)
        .with_context(|| format!("reading the batch file {}", batch.display()))?;
    let base = batch.parent().unwrap_or(Path::new("."));
    let (mut ok, mut failed) = (0usize, 0usize);
    let started = Instant::now();
    let lines: Vec<(usize, &str)> = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
        .collect();
    for (n, (i, line)) in lines.iter().enumerate() {
        let case: Case = match serde_json::from_str(line) {
            Ok(c) => c,
            Err(e) => {
                eprintln!("{}:{}: not a case ({e}); skipped", batch.display(), i + 1);
                failed += 1;
                continue;
            }
        };
        let out_json = base.join(&case.out_json);
        let out_mask = case.out_mask.as_ref().map(|m| base.join(m));
        let gaze = match &case.gaze {
            GazeField::Pair([u, v]) => Ok(PixelPoint::new(*u as f32, *v as f32)),
            GazeField::Text(t) => parse_gaze(t),
        };
        let cameras = match (case.ego_camera, case.robot_camera) {
            (Some(ego), Some(robot)) => Some(Cameras { ego, robot }),
            _ => None,
        };
        let outcome = gaze.and_then(|g| {
            let (ego, robot) = (base.join(&case.ego), base.join(&case.robot));
            ground_files(grounder, &ego, g, &robot, cameras.as_ref())
        });
        if let Err(e) = write_outcome(&outcome, &out_json, out_mask.as_deref()) {
            eprintln!("{}:{}: {e:#}", batch.display(), i + 1);
            failed += 1;
            continue;
        }
        match outcome {
            Ok(g) => {
                ok += 1;
                eprintln!(
                    "[{}/{}] {}: {}",
                    n + 1,
                    lines.len(),
                    case.out_json.display(),
                    summary(&g)
                );
            }
            Err(e) => {
                failed += 1;
                eprintln!(
                    "[{}/{}] {}: error: {e:#}",
                    n + 1,
                    lines.len(),
                    case.out_json.display()
                );
            }
        }
    }
    eprintln!(
        "{ok} grounded, {failed} failed, in {:.1} s",
        started.elapsed().as_secs_f64()
    );
    if failed > 0 {
        bail!("{failed} of {} cases failed (see above)", ok + failed);
    }
    Ok(())
}

fn parse_gaze(text: &str) -> Result<PixelPoint> {
    parse_pixel(text, "--gaze", "ego-image pixels")
}

/// `U,V` of option `flag` as a finite pixel (`what`: whose pixels, for the error).
pub(crate) fn parse_pixel(text: &str, flag: &str, what: &str) -> Result<PixelPoint> {
    let parts: Vec<&str> = text.split(',').map(str::trim).collect();
    let [u, v] = parts.as_slice() else {
        bail!("{flag} `{text}` must be `U,V` ({what})");
    };
    let (u, v): (f32, f32) = (
        u.parse()
            .with_context(|| format!("{flag} U `{u}` is not a number"))?,
        v.parse()
            .with_context(|| format!("{flag} V `{v}` is not a number"))?,
    );
    if !u.is_finite() || !v.is_finite() {
        bail!("{flag} ({u}, {v}) is not finite");
    }
    Ok(PixelPoint::new(u, v))
}

/// Reads an image file as RGB, whatever its colour type or format.
pub fn read_rgb(path: &Path, what: &str) -> Result<image::RgbImage> {
    let img = image::ImageReader::open(path)
        .with_context(|| format!("opening the {what} image {}", path.display()))?
        .with_guessed_format()
        .with_context(|| format!("reading the {what} image {}", path.display()))?
        .decode()
        .with_context(|| {
            format!(
                "decoding the {what} image {} (PNG or JPEG expected)",
                path.display()
            )
        })?;
    Ok(img.to_rgb8())
}

fn ground_files(
    grounder: &Grounder,
    ego: &Path,
    gaze: PixelPoint,
    robot: &Path,
    cameras: Option<&Cameras>,
) -> Result<Grounding> {
    let ego = read_rgb(ego, "ego")?;
    let robot = read_rgb(robot, "robot")?;
    Ok(grounder.ground_with_matches(&ego, gaze, &robot, None, cameras)?)
}

fn write_outcome(
    outcome: &Result<Grounding>,
    out_json: &Path,
    out_mask: Option<&Path>,
) -> Result<()> {
    if let Some(dir) = out_json.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    let value = match outcome {
        Ok(g) => json!({
            "point": [g.point.u, g.point.v],
            "point_in_mask": g.point_in_mask,
            "bbox": [g.bbox.x0, g.bbox.y0, g.bbox.x1, g.bbox.y1],
            "score": g.score,
            "margin": g.margin,
            "ambiguous": g.ambiguous,
            "reason": g.reason,
            "tie_break": g.tie_break.describe(),
            "candidates": g.candidates,
            "correspondence": g.correspondence.as_ref().map(|c| json!({
                "rotation_deg": c.rotation_deg,
                "matches": c.matches,
                "inliers": c.inliers,
                "reliable": c.reliable,
                "transferred": c.transferred.map(|p| [p.u, p.v]),
                "local_matches": c.local_matches,
                "support": c.support,
            })),
        }),
        Err(e) => json!({ "error": format!("{e:#}") }),
    };
    std::fs::write(out_json, format!("{value}\n"))
        .with_context(|| format!("writing {}", out_json.display()))?;
    if let Some(mask_path) = out_mask {
        match outcome {
            Ok(g) => g
                .mask
                .to_gray()
                .save(mask_path)
                .with_context(|| format!("writing {}", mask_path.display()))?,
            // No selection: don't leave an older mask behind that looks like one.
            Err(_) => {
                let _ = std::fs::remove_file(mask_path);
            }
        }
    }
    Ok(())
}

fn summary(g: &Grounding) -> String {
    format!(
        "point ({:.1}, {:.1}) bbox [{}, {}, {}, {}] score {:.3} margin {:.3}{}{}",
        g.point.u,
        g.point.v,
        g.bbox.x0,
        g.bbox.y0,
        g.bbox.x1,
        g.bbox.y1,
        g.score,
        g.margin,
        if g.ambiguous { " AMBIGUOUS" } else { "" },
        match &g.tie_break {
            gaze2act_perception::grounding::TieBreak::NotNeeded => String::new(),
            t => format!(" ({})", t.describe()),
        }
    )
}
