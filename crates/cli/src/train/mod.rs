//! `gaze2act train --config FILE --out DIR`: trains the gaze-conditioned policy on
//! demonstrations from the simulated ambiguous-target task or from recordings, with
//! checkpoints that a later run resumes, then scores it on held-out demonstrations.

mod recordings;
mod segmenter;
pub(crate) mod sim_reach;

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use clap::Args;
use gaze2act_policy::dataset::BatchSampler;
use gaze2act_policy::normalize::Normalization;
use gaze2act_policy::train::{Progress, Trainer};
use gaze2act_policy::{Demonstration, Policy, PolicyConfig};
use indicatif::{ProgressBar, ProgressStyle};
use serde::{Deserialize, Serialize};

use recordings::RecordingsConfig;
use sim_reach::SimReachConfig;

#[derive(Args)]
#[command(
    after_help = EXAMPLES,
    args_conflicts_with_subcommands = true,
    subcommand_negates_reqs = true
)]
pub struct TrainArgs {
    /// Another model than the policy.
    #[command(subcommand)]
    model: Option<TrainModel>,
    /// Training config YAML: the policy's sections (`action_head`, `inputs`, `train`, as in
    /// configs/policy.yml) plus `dataset` (see configs/train-sim-reach.yml).
    #[arg(long, value_name = "FILE.yml", required = true)]
    config: Option<PathBuf>,
    /// Output folder: `checkpoint/` (weights.safetensors, policy.yml, progress.json) and
    /// `report.json`.
    #[arg(long, value_name = "DIR", required = true)]
    out: Option<PathBuf>,
    /// Continue from DIR/checkpoint (its policy.yml is used; the steps go on from its
    /// progress.json up to train.steps).
    #[arg(long)]
    resume: bool,
    /// Override train.steps.
    #[arg(long)]
    steps: Option<u64>,
    /// cpu, cuda or cuda:N.
    #[arg(long, default_value = "cpu")]
    device: String,
}

const EXAMPLES: &str = "Examples:
  gaze2act train --config configs/train-sim-reach.yml --out out/sim-reach
  gaze2act train --config configs/train-sim-reach.yml --out out/sim-reach --resume --steps 3000
  gaze2act train --config my-recordings.yml --out out/demo --device cuda

Prints one JSON line at the end (also written to DIR/report.json): the loss at the start and
the end, steps per second, and the held-out score. For `sim_reach`, `success_rate` is the
fraction of held-out episodes whose predicted final posture is nearer the gazed object's expert
posture than its look-alike's.";

#[derive(clap::Subcommand)]
enum TrainModel {
    /// The project's promptable segmenter, on scenes rendered by the simulator.
    Segmenter(segmenter::SegmenterTrainArgs),
}

/// Where the demonstrations come from (`dataset.source`).
#[derive(Debug, Clone, Deserialize)]
#[serde(tag = "source", rename_all = "snake_case")]
enum DatasetConfig {
    /// The simulated ambiguous-target reach task.
    SimReach(SimReachConfig),
    /// Recorded sessions (MCAP): prompted frames, targets, robot state.
    Recordings(RecordingsConfig),
}

/// The demonstrations of a run and how to score a prediction on a held-out one.
struct Data {
    train: Vec<Demonstration>,
    eval: Vec<Demonstration>,
    /// Per held-out demonstration, what else an expert might have done (sim_reach's decoys).
    decoys: Vec<Vec<Vec<f32>>>,
    summary: serde_json::Value,
}

/// The JSON line `train` prints.
#[derive(Debug, Serialize)]
struct Report {
    config: String,
    device: String,
    steps: u64,
    resumed_from: u64,
    batch_size: usize,
    /// Mean loss of the run's first and last 5% of steps (at least one step each).
    loss_start: f64,
    loss_end: f64,
    steps_per_s: f64,
    train_demonstrations: usize,
    dataset: serde_json::Value,
    eval: EvalReport,
}

#[derive(Debug, Default, Serialize)]
struct EvalReport {
    demonstrations: usize,
    /// RMS over the joints of the predicted chunk's last step against the demonstration's.
    final_rms_rad: f64,
    /// RMS over the whole chunk.
    chunk_rms_rad: f64,
    /// Held-out demonstrations whose final step is nearer the demonstration than any decoy
    /// (sim_reach only).
    success_rate: Option<f64>,
}

pub fn run(args: TrainArgs) -> Result<()> {
    let (config_path, out) = match (args.model, args.config, args.out) {
        (Some(TrainModel::Segmenter(segmenter)), _, _) => return segmenter::run(segmenter),
        (None, Some(config), Some(out)) => (config, out),
        _ => bail!("`gaze2act train` needs --config and --out (or a model: `train segmenter`)"),
    };
    let (mut policy_config, dataset) = crate::policy_cmd::read_config(&config_path)?;
    let dataset: DatasetConfig = serde_yaml::from_value(dataset.context(
        "no `dataset` section: say `dataset: { source: sim_reach }` or `{ source: recordings, paths: [...] }`",
    )?)
    .with_context(|| format!("{}: dataset", config_path.display()))?;
    if let Some(steps) = args.steps {
        policy_config.train.steps = steps;
    }
    let device = gaze2act_policy::parse_device(&args.device)
        .with_context(|| format!("--device {}", args.device))?;
    let checkpoint_dir = out.join("checkpoint");
    let resumed = if args.resume {
        let (policy, progress) = Policy::load(&checkpoint_dir, device)
            .with_context(|| format!("--resume: loading {}", checkpoint_dir.display()))?;
        if policy.config.action_head != policy_config.action_head
            || policy.config.inputs != policy_config.inputs
        {
            tracing::warn!(
                "--resume: the checkpoint's policy differs from --config's; training the checkpoint's"
            );
        }
        Some((policy, progress))
    } else {
        None
    };
    let base_dir = config_path.parent().map(Path::to_owned);
    let data_config = resumed.as_ref().map_or(&policy_config, |(p, _)| &p.config);
    let data = load_data(&dataset, data_config, base_dir)?;
    if data.train.is_empty() {
        bail!("the dataset has no training demonstrations");
    }
    let (policy, progress) = match resumed {
        Some((mut policy, progress)) => {
            policy.config.train = policy_config.train.clone();
            (policy, progress)
        }
        None => {
            let mut config = policy_config;
            if config.normalization.is_none() {
                config.normalization =
                    Some(Normalization::fit(&data.train, config.inputs.joints())?);
            }
            tch::manual_seed(config.train.seed as i64);
            let fresh = Progress {
                step: 0,
                loss: None,
            };
            (Policy::new(config, device)?, fresh)
        }
    };
    let train = &policy.config.train;
    let mut trainer = Trainer::new(&policy.head, train.clone())?;
    trainer.resume_from(progress);
    let resumed_from = progress.step;
    if resumed_from >= train.steps {
        bail!(
            "--resume: the checkpoint is at step {resumed_from} of train.steps = {}: raise --steps",
            train.steps
        );
    }
    tch::manual_seed((train.seed ^ resumed_from) as i64);
    let mut sampler = BatchSampler::new(data.train.len(), train.seed ^ resumed_from);
    let bar = progress_bar(train.steps, resumed_from);
    let started = Instant::now();
    let mut losses = Vec::new();
    while trainer.progress.step < train.steps {
        let batch: Vec<&Demonstration> = sampler
            .next_batch(train.batch_size)
            .into_iter()
            .map(|i| &data.train[i])
            .collect();
        let loss = trainer.step_demonstrations(&policy, &batch)?;
        losses.push(loss);
        bar.set_message(format!("loss {loss:.4}"));
        bar.inc(1);
        let step = trainer.progress.step;
        if bar.is_hidden() && (step % (train.steps / 10).max(1) == 0) {
            eprintln!("step {step}/{}: loss {loss:.4}", train.steps);
        }
        if train.checkpoint_every > 0 && step % train.checkpoint_every == 0 {
            policy.save(&trainer.progress, &checkpoint_dir)?;
        }
    }
    let seconds = started.elapsed().as_secs_f64();
    bar.finish_and_clear();
    policy.save(&trainer.progress, &checkpoint_dir)?;
    let eval = evaluate(&policy, &data, train.seed)?;
    let window = (losses.len() / 20).max(1);
    let mean = |xs: &[f64]| xs.iter().sum::<f64>() / xs.len().max(1) as f64;
    let report = Report {
        config: config_path.display().to_string(),
        device: format!("{device:?}"),
        steps: trainer.progress.step,
        resumed_from,
        batch_size: train.batch_size,
        loss_start: mean(&losses[..window]),
        loss_end: mean(&losses[losses.len() - window..]),
        steps_per_s: losses.len() as f64 / seconds,
        train_demonstrations: data.train.len(),
        dataset: data.summary,
        eval,
    };
    let line = serde_json::to_string(&report)?;
    std::fs::write(out.join("report.json"), &line)?;
    println!("{line}");
    Ok(())
}

fn load_data(
    dataset: &DatasetConfig,
    policy: &PolicyConfig,
    base_dir: Option<PathBuf>,
) -> Result<Data> {
    let horizon = policy.action_head.action_horizon as usize;
    let joints = policy.inputs.joints();
    match dataset {
        DatasetConfig::SimReach(config) => {
            if joints != sim_reach::JOINTS {
                bail!(
                    "sim_reach drives the G1's arms and hands ({} joints); inputs.joint_groups has {joints}",
                    sim_reach::JOINTS,
                );
            }
            let started = Instant::now();
            let bar = progress_bar((config.episodes + config.eval_episodes) as u64, 0);
            bar.set_message("rendering episodes");
            let episodes = sim_reach::generate(config, horizon, base_dir, |done, _| {
                bar.set_position(done as u64)
            })?;
            bar.finish_and_clear();
            let summary = serde_json::json!({
                "source": "sim_reach",
                "episodes": episodes.train.len(),
                "eval_episodes": episodes.eval.len(),
                "prompt": config.prompt.as_str(),
                "g1": episodes.g1,
                "render_s": started.elapsed().as_secs_f64(),
            });
            let (eval, decoys) = episodes
                .eval
                .into_iter()
                .map(|e| (e.demo, e.decoys))
                .unzip();
            Ok(Data {
                train: episodes.train.into_iter().map(|e| e.demo).collect(),
                eval,
                decoys,
                summary,
            })
        }
        DatasetConfig::Recordings(config) => {
            let loaded = recordings::load(config, horizon, &policy.inputs, base_dir.as_deref())?;
            let decoys = vec![Vec::new(); loaded.eval.len()];
            Ok(Data {
                train: loaded.train,
                eval: loaded.eval,
                decoys,
                summary: serde_json::to_value(&loaded.report)?,
            })
        }
    }
}

/// Scores the policy's chunks on the held-out demonstrations (noise drawn from `seed`).
fn evaluate(policy: &Policy, data: &Data, seed: u64) -> Result<EvalReport> {
    if data.eval.is_empty() {
        return Ok(EvalReport::default());
    }
    tch::manual_seed(seed as i64 + 1);
    let joints = policy.joints();
    let (mut final_sq, mut chunk_sq, mut wins, mut scored) = (0.0, 0.0, 0usize, 0usize);
    for (demo, decoys) in data.eval.iter().zip(&data.decoys) {
        let predicted = policy.predict(&demo.observation, None)?;
        let last = |c: &[f32]| c[c.len() - joints..].to_vec();
        let (p, d) = (last(&predicted), last(&demo.actions));
        let to_demo = mean_square(&p, &d);
        final_sq += to_demo;
        chunk_sq += mean_square(&predicted, &demo.actions);
        if !decoys.is_empty() {
            scored += 1;
            if decoys.iter().all(|c| to_demo < mean_square(&p, &last(c))) {
                wins += 1;
            }
        }
    }
    let n = data.eval.len() as f64;
    Ok(EvalReport {
        demonstrations: data.eval.len(),
        final_rms_rad: (final_sq / n).sqrt(),
        chunk_rms_rad: (chunk_sq / n).sqrt(),
        success_rate: (scored > 0).then(|| wins as f64 / scored as f64),
    })
}

fn mean_square(a: &[f32], b: &[f32]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| f64::from(x - y).powi(2))
        .sum::<f64>()
        / a.len().max(1) as f64
}

/// A bar on stderr (hidden when stderr is not a terminal).
fn progress_bar(len: u64, position: u64) -> ProgressBar {
    let bar = ProgressBar::new(len).with_position(position);
    if let Ok(style) =
        ProgressStyle::with_template("{bar:30} {pos}/{len} {msg} {per_sec} eta {eta}")
    {
        bar.set_style(style);
    }
    bar
}
