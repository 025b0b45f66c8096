//! `gaze2act eval`: the evaluation harness of cross-view gaze grounding (paper §3.2, §4).
//!
//! - `eval cases` makes cases: simulated suites (`configs/eval/*.yml`, look-alike distractors,
//!   part targets), the real Middlebury stereo pair or real photos under a known homography
//!   (`--homography`), written as PNGs plus a `cases.jsonl` that
//!   `gaze2act ground --batch` consumes directly (extra ground-truth fields are ignored by it).
//! - `eval score` reads what `ground` wrote and reports intent accuracy, mean IoU, part accuracy
//!   and point error per category.
//!
//! It knows nothing of the grounding algorithm; configs/eval/README.md defines the metrics.

mod cases;
pub(crate) mod generate;
mod homography;
mod labelled;
mod masks;
mod score;
mod segment;
mod stereo;
pub(crate) mod suite;
mod track;

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::{Args, Subcommand};

#[derive(Args)]
pub struct EvalArgs {
    #[command(subcommand)]
    command: EvalCommand,
}

#[derive(Subcommand)]
enum EvalCommand {
    /// Generate evaluation cases (images, ground-truth masks, DIR/cases.jsonl for `ground --batch`).
    ///
    /// Examples:
    ///   gaze2act eval cases --suite configs/eval/object-level.yml --out /tmp/eval/object-level
    ///   gaze2act eval cases --suite configs/eval/part-level.yml --out /tmp/eval/part --limit 3
    ///   gaze2act eval cases --stereo "$GAZE2ACT_DEPS/fixtures/middlebury" --out /tmp/eval/stereo --points 100 --seed 0
    ///   gaze2act eval cases --homography ../shared/fixtures/aria/frames/*.png --out /tmp/eval/homography --seed 0
    Cases(CasesArgs),
    /// Score what `gaze2act ground --batch DIR/cases.jsonl` wrote (table, or JSON with --json).
    ///
    /// Example: gaze2act eval score --cases /tmp/eval/object-level/cases.jsonl --json
    Score(ScoreArgs),
    /// Score the configured segmenter's masks on a suite's cases (robot candidates against the
    /// target, the ego click against the ego ground truth), whatever grounding would pick.
    ///
    /// Examples:
    ///   gaze2act eval segment --cases /tmp/eval/object-level/cases.jsonl
    ///   gaze2act eval segment --cases /tmp/eval/object-level/cases.jsonl --config configs/perception-sim-sam.yml --json
    Segment(SegmentArgs),
    /// Follow a target through a simulated episode in which the G1's hand reaches onto it,
    /// scoring each frame's tracked mask against the target's visible pixels.
    ///
    /// Examples:
    ///   gaze2act eval track
    ///   gaze2act eval track --config configs/perception-sim-sam.yml --seconds 10 --json
    Track(TrackArgs),
}

#[derive(Args)]
struct TrackArgs {
    /// Scene script (objects, camera, G1); its triggers and duration are ignored.
    #[arg(long, default_value_os_t = track::default_scene())]
    scene: PathBuf,
    /// The scene object to track.
    #[arg(long, default_value = "cup_a")]
    object: String,
    /// Robot camera size WxH.
    #[arg(long, default_value = "640x480", value_parser = crate::bench_render::parse_size)]
    size: (u32, u32),
    /// Episode length and frame rate.
    #[arg(long, default_value_t = 10.0)]
    seconds: f64,
    #[arg(long, default_value_t = 30.0)]
    rate: f64,
    /// How far the arm goes toward the reach expert's goal posture (1.1: into the object).
    #[arg(long, default_value_t = 1.1)]
    reach: f32,
    /// Perception config (`tracker:` section); defaults when absent.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Print one JSON object (summary and per-frame scores) instead of a summary.
    #[arg(long)]
    json: bool,
    /// Fail (exit 1) when the median mask IoU is below this.
    #[arg(long, value_name = "IOU")]
    min_median: Option<f32>,
}

#[derive(Args)]
struct SegmentArgs {
    /// The cases file written by `eval cases` (simulated suites: they have ground-truth masks).
    #[arg(long)]
    cases: PathBuf,
    /// Perception config (YAML, `grounding.segmenter`); defaults when absent.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Print one JSON object (summaries and per-case scores) instead of a table.
    #[arg(long)]
    json: bool,
    /// Fail (exit 1) when the fraction of cases with a candidate of IoU ≥ 0.5 is below this.
    #[arg(long, value_name = "FRACTION")]
    min_candidate: Option<f64>,
}

#[derive(Args)]
struct CasesArgs {
    /// A simulated suite (YAML; see configs/eval/README.md).
    #[arg(
        long,
        required_unless_present_any = ["stereo", "homography", "labelled"],
        conflicts_with_all = ["stereo", "homography", "labelled"]
    )]
    suite: Option<PathBuf>,
    /// Hand-labelled object outlines on real photographs (JSON, e.g.
    /// tests/fixtures/real-masks/aria-objects.json): one case per object, ego and robot image
    /// the same photo, for `eval segment` on real imagery.
    #[arg(long, conflicts_with_all = ["stereo", "homography"])]
    labelled: Option<PathBuf>,
    /// `--labelled`: the folder of its photos (default: the shared Aria frames,
    /// ../shared/fixtures/aria/frames or $GAZE2ACT_DEPS/shared/fixtures/aria/frames).
    #[arg(long, requires = "labelled")]
    images: Option<PathBuf>,
    /// Folder with the Middlebury motorcycle pair (motorcycle_left.png, motorcycle_right.png,
    /// motorcycle_disp.npz); ./scripts/setup.sh puts it in $GAZE2ACT_DEPS/fixtures/middlebury.
    #[arg(long, conflicts_with = "homography")]
    stereo: Option<PathBuf>,
    /// Real photos (PNG/JPEG): each is resized to the ego image and warped by random plane
    /// homographies into 640×480 robot images, so the gaze point's match is known exactly
    /// (categories `homography_rot{angle}`).
    #[arg(long, num_args = 1.., value_name = "IMAGES")]
    homography: Vec<PathBuf>,
    /// Homography: in-plane rotations of the robot view, degrees, clockwise on screen (each ±10°).
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "0,90,180",
        allow_hyphen_values = true
    )]
    rotations: Vec<i32>,
    /// Homography: pairs per image and rotation.
    #[arg(long, default_value_t = 2)]
    pairs_per_image: usize,
    /// Homography: long side of the ego image, pixels (Aria Gen2 RGB is 1408×1408; below about
    /// 800 the photo, scaled by 0.5–0.9, cannot cover 70 % of the 640×480 robot frame).
    #[arg(long, default_value_t = 1024)]
    ego_side: u32,
    /// Output folder (created; existing case files are overwritten).
    #[arg(long)]
    out: PathBuf,
    /// Suites: generate at most N cases, round-robin over the groups.
    #[arg(long)]
    limit: Option<usize>,
    /// Stereo: number of uniformly random gaze points over the valid-disparity pixels (default
    /// 100). Homography: gaze points per pair (default 10).
    #[arg(long)]
    points: Option<usize>,
    /// Stereo, homography: seed of every draw (default 0). Suites: overrides the suite's `seed`.
    #[arg(long)]
    seed: Option<u64>,
    /// Stereo: also gaze points on a regular grid every STEP pixels (category `stereo_grid`).
    #[arg(long, value_name = "STEP")]
    grid: Option<u32>,
}

#[derive(Args)]
struct ScoreArgs {
    /// The cases file written by `eval cases` (outputs are read relative to its folder).
    #[arg(long)]
    cases: PathBuf,
    /// Print one JSON object (summary per category, failures, per-case scores) instead of a table.
    #[arg(long)]
    json: bool,
    /// Fail (exit 1) when an overall metric is below VALUE: `intent`, `point_on_object`,
    /// `part`, `within_5px` (fractions), e.g. `--min intent=0.6`. The accuracy gate of .ci/run.
    #[arg(long, value_name = "METRIC=VALUE", value_parser = score::parse_bound)]
    min: Vec<(score::Metric, f64)>,
    /// Fail when an overall metric is above VALUE: the fractions above, `wrong`, or
    /// `median_px` (point error), e.g. `--max wrong=0.1`.
    #[arg(long, value_name = "METRIC=VALUE", value_parser = score::parse_bound)]
    max: Vec<(score::Metric, f64)>,
}

pub fn run(args: EvalArgs) -> Result<()> {
    match args.command {
        EvalCommand::Segment(args) => {
            let segmenter = crate::segment_cmd::configured_segmenter(args.config.as_deref())?;
            let report = segment::score_segmenter(&args.cases, segmenter.as_ref())?;
            if args.json {
                println!("{}", serde_json::to_string(&report)?);
            } else {
                print!("{}", segment::render_table(&report));
            }
            if let Some(min) = args.min_candidate {
                anyhow::ensure!(
                    report.overall.candidate_at_05 >= min,
                    "{}: {:.3} of cases have a candidate of IoU ≥ 0.5, below --min-candidate {min}",
                    args.cases.display(),
                    report.overall.candidate_at_05
                );
            }
            Ok(())
        }
        EvalCommand::Track(args) => {
            let config =
                gaze2act_perception::PerceptionConfig::from_optional_file(args.config.as_deref())?;
            let episode = track::TrackEpisode {
                scene: &args.scene,
                object: &args.object,
                size: args.size,
                seconds: args.seconds,
                rate_hz: args.rate,
                reach: args.reach,
            };
            let report = track::run_episode(&episode, &config)?;
            if args.json {
                println!("{}", serde_json::to_string(&report)?);
            } else {
                print!("{}", track::render_summary(&report));
            }
            if let Some(min) = args.min_median {
                let median = report.median_iou.unwrap_or(0.0);
                anyhow::ensure!(
                    median >= min,
                    "median tracked-mask IoU {median:.3} is below --min-median {min}"
                );
            }
            Ok(())
        }
        EvalCommand::Cases(args) => run_cases(args),
        EvalCommand::Score(args) => {
            let report = score::score_file(&args.cases)?;
            score::print_report(&report, args.json)?;
            let violations = score::check_bounds(&report.overall, &args.min, &args.max);
            for v in &violations {
                eprintln!("accuracy gate: {v}");
            }
            anyhow::ensure!(
                violations.is_empty(),
                "{}: {} accuracy bound(s) not met",
                args.cases.display(),
                violations.len()
            );
            Ok(())
        }
    }
}

/// The shared Aria RGB frames: beside the checkout, or setup.sh's copy in the deps folder.
fn aria_frames_dir() -> Option<PathBuf> {
    let deps = std::env::var_os("GAZE2ACT_DEPS")
        .map(PathBuf::from)
        .or_else(|| {
            std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".cache/gaze2act/deps"))
        });
    let roots = [
        std::env::var_os("GAZE2ACT_ROOT").map(PathBuf::from),
        Some(PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")),
    ];
    roots
        .into_iter()
        .flatten()
        .map(|r| r.join("../shared/fixtures/aria/frames"))
        .chain(deps.map(|d| d.join("shared/fixtures/aria/frames")))
        .find(|d| d.is_dir())
}

fn run_cases(args: CasesArgs) -> Result<()> {
    std::fs::create_dir_all(args.out.join(cases::PRED_DIR))
        .with_context(|| format!("creating {}", args.out.display()))?;
    let records = if let Some(labels) = &args.labelled {
        let images = match &args.images {
            Some(dir) => dir.clone(),
            None => aria_frames_dir().context(
                "no Aria frames found (../shared/fixtures/aria/frames or \
                 $GAZE2ACT_DEPS/shared/fixtures/aria/frames): pass --images DIR or run scripts/setup.sh",
            )?,
        };
        labelled::generate_labelled(labels, &images, &args.out)?
    } else if !args.homography.is_empty() {
        let options = homography::HomographyOptions {
            rotations: args.rotations,
            pairs_per_image: args.pairs_per_image,
            ego_side: args.ego_side,
            points: args.points.unwrap_or(10),
            seed: args.seed.unwrap_or(0),
        };
        homography::generate_homography(&args.homography, &args.out, &options)?
    } else if let Some(fixtures) = &args.stereo {
        let options = stereo::StereoOptions {
            points: args.points.unwrap_or(100),
            seed: args.seed.unwrap_or(0),
            grid_step: args.grid,
        };
        stereo::generate_stereo(fixtures, &args.out, &options)?
    } else {
        let path = args
            .suite
            .context("--suite, --stereo or --homography is required")?;
        let mut suite = suite::Suite::from_file(&path)?;
        if let Some(seed) = args.seed {
            suite.seed = seed;
        }
        eprintln!(
            "suite {}: {} cases in {} groups{}",
            suite.name,
            suite.case_count(),
            suite.groups.len(),
            args.limit
                .map(|n| format!(", generating {n}"))
                .unwrap_or_default()
        );
        let (records, report) = generate::generate_suite(&path, &suite, &args.out, args.limit)?;
        let report_path = args.out.join("generation.json");
        std::fs::write(&report_path, serde_json::to_string_pretty(&report)?)
            .with_context(|| format!("writing {}", report_path.display()))?;
        eprintln!(
            "generated {} cases in {:.1} s ({:.2} s per case); {} fixation retries; resampled: {}{}",
            report.cases,
            report.seconds,
            report.seconds_per_case,
            report.fixation_retries,
            if report.resampled.is_empty() {
                "none".to_owned()
            } else {
                report
                    .resampled
                    .iter()
                    .map(|(k, v)| format!("{v} {k}"))
                    .collect::<Vec<_>>()
                    .join(", ")
            },
            if report.g1 {
                ""
            } else {
                " (no G1 model: fixed robot camera mount)"
            }
        );
        records
    };
    let path = cases::write_cases(&args.out, &records)?;
    eprintln!("wrote {} cases to {}", records.len(), path.display());
    Ok(())
}
