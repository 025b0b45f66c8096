//! `gaze2act train segmenter --config configs/train-segmenter.yml --out DIR`: trains SimSam,
//! the project's promptable segmenter, on scenes the simulator renders (see
//! `docs/ARCHITECTURE.md`, "Segmentation").
//!
//! 1. [`data`]: the scenes, rendered once into `DIR/data/` (reused while `data:` is unchanged);
//! 2. [`examples`]: augmented crops and their masks; [`fit`]: prompts, loss, optimiser;
//! 3. `DIR/model/` (config.json + model.safetensors, what `segmenter: {backend: sim_sam}`
//!    loads), written at every evaluation; `DIR/report.json` and `DIR/report.png` at the end.

mod data;
mod examples;
mod fit;
mod plot;
mod report;

use std::path::{Path, PathBuf};
use std::sync::mpsc;

use anyhow::{Context, Result, ensure};
use clap::Args;
use gaze2act_vision_models::sim_sam::{self, Config as ModelConfig};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use data::{DataConfig, Manifest, read_label_names, read_view, scene_rng};
use examples::{AugmentConfig, Example, instance_labels, make_example};
use fit::{Clock, FitConfig, Fitter, PromptKind, PromptSample, StepLoss, draw_kind, draw_prompts};

#[derive(Debug, Args)]
#[command(after_help = "Examples:
  gaze2act train segmenter --config configs/train-segmenter.yml --out out/segmenter
  gaze2act train segmenter --config configs/train-segmenter.yml --out out/segmenter --data-only
  gaze2act train segmenter --config configs/train-segmenter-finetune.yml --init out/segmenter/model --out out/segmenter-ft

DIR/data/ holds the rendered scenes (reused by a later run with the same `data:` settings),
DIR/model/ the trained SimSam (point `segmenter: {backend: sim_sam, model: DIR/model}` at it),
DIR/report.json and DIR/report.png the loss curve and the held-out mask IoU per category.")]
pub struct SegmenterTrainArgs {
    /// Training config YAML (configs/train-segmenter.yml).
    #[arg(long, value_name = "FILE.yml")]
    config: PathBuf,
    /// Output folder.
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// Render (or check) the training scenes and stop.
    #[arg(long)]
    data_only: bool,
    /// Override train.steps.
    #[arg(long)]
    steps: Option<usize>,
    /// Override train.init: start from this trained model folder (fine-tuning).
    #[arg(long, value_name = "MODEL_DIR")]
    init: Option<PathBuf>,
    /// cpu, cuda or cuda:N.
    #[arg(long, default_value = "cpu")]
    device: String,
}

/// configs/train-segmenter.yml.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SegmenterTrainConfig {
    pub data: DataConfig,
    #[serde(default)]
    pub model: ModelConfig,
    #[serde(default)]
    pub augment: AugmentConfig,
    #[serde(default)]
    pub train: FitConfig,
}

impl SegmenterTrainConfig {
    fn from_file(path: &Path) -> Result<Self> {
        let text =
            std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
        serde_yaml::from_str(&text).with_context(|| format!("parsing {}", path.display()))
    }
}

/// One view of one frame of a rendered scene.
#[derive(Debug, Clone)]
struct Item {
    scene: usize,
    frame: usize,
    ego: bool,
}

/// A step's worth of examples and prompts, made on the producer thread.
struct Batch {
    examples: Vec<Example>,
    prompts: Vec<Vec<PromptSample>>,
    kind: PromptKind,
    correction: bool,
}

pub fn run(args: SegmenterTrainArgs) -> Result<()> {
    let mut config = SegmenterTrainConfig::from_file(&args.config)?;
    if let Some(steps) = args.steps {
        config.train.steps = steps;
    }
    if let Some(dir) = &args.init {
        config.train.init = Some(dir.clone());
    }
    config.model.validate().context("model:")?;
    let config_dir = args.config.parent().unwrap_or(Path::new("."));
    let suite_path = config_dir.join(&config.data.scenes);
    let data_dir = args.out.join("data");
    let manifest = data::render_dataset(&config.data, &suite_path, &data_dir)?;
    eprintln!(
        "[data] {} scenes ({} held out), rendered in {:.0} s",
        manifest.scenes.len(),
        manifest.scenes.iter().filter(|s| s.held_out).count(),
        manifest.seconds
    );
    if args.data_only {
        return Ok(());
    }
    let device = gaze2act_policy::parse_device(&args.device)
        .with_context(|| format!("--device {}", args.device))?;
    let items = |held_out: bool| -> Vec<Item> {
        manifest
            .scenes
            .iter()
            .enumerate()
            .filter(|(_, s)| s.held_out == held_out)
            .flat_map(|(k, s)| {
                (0..s.frames).flat_map(move |f| {
                    [false, true].map(|ego| Item {
                        scene: k,
                        frame: f,
                        ego,
                    })
                })
            })
            .collect()
    };
    let (train_items, eval_items) = (items(false), items(true));
    ensure!(
        !train_items.is_empty() && !eval_items.is_empty(),
        "the dataset needs training and held-out scenes (data.count ≥ data.held_out_every)"
    );

    // The producer: PNG decoding and augmentation overlap the model's compute.
    let (tx, rx) = mpsc::sync_channel::<Result<Batch>>(4);
    let producer = {
        let config = config.clone();
        let manifest = manifest.clone();
        let data_dir = data_dir.clone();
        std::thread::spawn(move || {
            let mut rng = scene_rng(config.train.seed, usize::MAX >> 1);
            let fixed = config.train.fixed_batches.map(|n| {
                (0..n.max(1))
                    .map(|_| scene_rng(config.train.seed, 7).random::<u64>())
                    .enumerate()
                    .map(|(k, _)| scene_rng(config.train.seed ^ 0xF1, k))
                    .collect::<Vec<_>>()
            });
            for k in 0.. {
                let batch = match &fixed {
                    // The same draw each time the cycle comes round.
                    Some(rngs) => make_batch(
                        &config,
                        &manifest,
                        &data_dir,
                        &train_items,
                        &mut rngs[k % rngs.len()].clone(),
                    ),
                    None => make_batch(&config, &manifest, &data_dir, &train_items, &mut rng),
                };
                if tx.send(batch).is_err() {
                    break;
                }
            }
        })
    };
    // A fixed held-out set: the same crops and prompts at every evaluation.
    let eval_batches: Vec<Batch> = {
        let mut rng = scene_rng(config.train.seed ^ 0xE7A1, 0);
        (0..12)
            .map(|_| make_batch(&config, &manifest, &data_dir, &eval_items, &mut rng))
            .collect::<Result<_>>()?
    };

    let mut fitter = Fitter::new(&config.model, &config.train, device)?;
    let model_dir = args.out.join("model");
    let clock = Clock::start();
    let mut curve = report::Curve::default();
    let mut window: Vec<StepLoss> = Vec::new();
    let mut rng = scene_rng(config.train.seed, 1);
    let steps = config.train.steps;
    for step in 0..steps {
        let batch = rx
            .recv()
            .context("the example producer stopped")?
            .context("making training examples")?;
        let loss = fitter.batch(
            &batch.examples,
            &batch.prompts,
            batch.kind,
            batch.correction,
            true,
            &mut rng,
        )?;
        window.push(loss);
        if window.len() == 25 || step + 1 == steps {
            let mean = report::mean(&window);
            curve.train.push((step + 1, mean));
            eprintln!(
                "[train] step {}/{steps}: loss {:.4} (focal {:.4}, dice {:.3}, iou mse {:.4}), mask IoU {:.3}, lr {:.2e}, {:.2} s/step",
                step + 1,
                mean.total,
                mean.focal,
                mean.dice,
                mean.iou_mse,
                mean.mask_iou,
                config.train.lr_at(step),
                clock.seconds() / (step + 1) as f64
            );
            window.clear();
        }
        let every = config.train.eval_every.max(1);
        if (step + 1) % every == 0 || step + 1 == steps {
            let held_out = evaluate(&mut fitter, &eval_batches)?;
            eprintln!(
                "[eval] step {}: held-out loss {:.4}, mask IoU {:.3}",
                step + 1,
                held_out.total,
                held_out.mask_iou
            );
            curve.held_out.push((step + 1, held_out));
            sim_sam::save(&model_dir, &fitter.vs, &config.model)
                .with_context(|| format!("saving {}", model_dir.display()))?;
        }
    }
    drop(rx);
    let _ = producer.join();
    let seconds = clock.seconds();
    eprintln!(
        "[train] {steps} steps in {seconds:.0} s; model in {}",
        model_dir.display()
    );
    let mut report = report::Report::new(
        &args, &config, &manifest, curve, seconds, &model_dir, &data_dir,
    )?;
    report.warm_start = fitter.warm_start.clone();
    report.write(&args.out)?;
    println!("{}", serde_json::to_string(&report.summary())?);
    Ok(())
}

fn evaluate(fitter: &mut Fitter, batches: &[Batch]) -> Result<StepLoss> {
    let mut rng = scene_rng(0, 0);
    let losses = batches
        .iter()
        .map(|b| {
            fitter.batch(
                &b.examples,
                &b.prompts,
                b.kind,
                b.correction,
                false,
                &mut rng,
            )
        })
        .collect::<Result<Vec<_>>>()?;
    Ok(report::mean(&losses))
}

/// One step's examples: `images_per_step` crops of random items, each with prompts of one
/// drawn kind (crops without a usable mask are redrawn).
fn make_batch(
    config: &SegmenterTrainConfig,
    manifest: &Manifest,
    data_dir: &Path,
    items: &[Item],
    rng: &mut ChaCha8Rng,
) -> Result<Batch> {
    let t = &config.train;
    let side = config.model.image_size;
    let kind = draw_kind(t, rng);
    let correction = rng.random_bool(t.correction_probability.clamp(0.0, 1.0));
    let mut examples = Vec::with_capacity(t.images_per_step);
    let mut prompts = Vec::with_capacity(t.images_per_step);
    let mut tries = 0;
    while examples.len() < t.images_per_step {
        tries += 1;
        ensure!(
            tries < 50 * t.images_per_step.max(1),
            "no crop with a mask of at least {} px in {} tries: lower train.min_area_px",
            t.min_area_px,
            tries
        );
        let item = &items[rng.random_range(0..items.len())];
        let scene_dir = data_dir.join(&manifest.scenes[item.scene].dir);
        let view_name = if item.ego { "ego" } else { "robot" };
        let view = read_view(&scene_dir, item.frame, view_name)?;
        let names = read_label_names(&scene_dir)?;
        let labels = instance_labels(&names);
        let mut augment = config.augment.clone();
        let focus = if item.ego {
            augment.crop_scale = t.ego_crop_scale;
            // Centre ego crops near an object pixel: the ego view's objects are small.
            focus_pixel(&view, &labels, rng)
        } else {
            None
        };
        let example = make_example(
            &view,
            &labels,
            side as u32,
            t.min_area_px,
            &augment,
            focus,
            rng,
        )?;
        let p = draw_prompts(&example, side, kind, t.prompts_per_image, t, rng);
        if p.is_empty() {
            continue;
        }
        examples.push(example);
        prompts.push(p);
    }
    Ok(Batch {
        examples,
        prompts,
        kind,
        correction,
    })
}

/// A random pixel of a random object (not table, robot or background) of the view.
fn focus_pixel(
    view: &data::LabelledView,
    labels: &[(String, examples::InstanceKind, Vec<u8>)],
    rng: &mut ChaCha8Rng,
) -> Option<(f64, f64)> {
    let objects: Vec<&Vec<u8>> = labels
        .iter()
        .filter(|(_, k, _)| *k == examples::InstanceKind::Object)
        .map(|(_, _, ids)| ids)
        .collect();
    if objects.is_empty() {
        return None;
    }
    let ids = objects[rng.random_range(0..objects.len())];
    let w = view.labels.width() as usize;
    let hits: Vec<usize> = view
        .labels
        .as_raw()
        .iter()
        .enumerate()
        .filter(|(_, l)| ids.contains(l))
        .map(|(i, _)| i)
        .collect();
    if hits.is_empty() {
        return None;
    }
    let i = hits[rng.random_range(0..hits.len())];
    Some(((i % w) as f64 + 0.5, (i / w) as f64 + 0.5))
}
