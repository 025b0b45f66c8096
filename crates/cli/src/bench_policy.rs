//! `gaze2act bench policy`: time of one action chunk (the 4 Euler steps of flow matching) of
//! the configured action head, on random conditioning.

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use clap::Args;
use gaze2act_policy::{ActionHead, ActionHeadConfig, Conditioning, GazeInput};
use tch::{Kind, Tensor};

use crate::bench_timing::{report, time_stage_warm};

#[derive(Args)]
pub struct PolicyBenchArgs {
    /// Policy config YAML (section `action_head`, e.g. `preset: small`); without it, `--preset`.
    /// Example: --config configs/policy.yml
    #[arg(long, value_name = "FILE.yml")]
    config: Option<PathBuf>,
    /// Sizes when no config is given: small (the built-in, CPU-trainable head) or n1_5 (GR00T
    /// N1.5's, 1.07 B parameters, 4.3 GB in f32).
    #[arg(long, default_value = "small")]
    preset: String,
    /// Timed chunks (after `--warmup` untimed ones).
    #[arg(long, default_value_t = 20)]
    iters: usize,
    #[arg(long, default_value_t = 3)]
    warmup: usize,
    /// Samples per chunk call.
    #[arg(long, default_value_t = 1)]
    batch: i64,
    /// Backbone tokens the head attends to.
    #[arg(long, default_value_t = 64)]
    vl_tokens: i64,
    /// Target slots with a gaze token each (0: no gaze input).
    #[arg(long, default_value_t = 1)]
    slots: i64,
    /// cpu, or cuda / cuda:N.
    #[arg(long, default_value = "cpu")]
    device: String,
}

pub fn run(args: PolicyBenchArgs) -> Result<()> {
    let config = match &args.config {
        Some(path) => crate::policy_cmd::read_config(path)?.0.action_head,
        None => match args.preset.as_str() {
            "small" => ActionHeadConfig::small(),
            "n1_5" => ActionHeadConfig::n1_5(),
            other => bail!("--preset {other}: use small or n1_5"),
        },
    };
    let device = gaze2act_policy::parse_device(&args.device)
        .with_context(|| format!("--device {}", args.device))?;
    let head = ActionHead::new(config.clone(), device)?;
    let batch = args.batch.max(1);
    let opts = (Kind::Float, device);
    let conditioning = Conditioning {
        vl_tokens: Tensor::randn(
            [batch, args.vl_tokens.max(1), config.backbone_embedding_dim],
            opts,
        ),
        vl_mask: None,
        state: Tensor::randn([batch, config.max_state_dim], opts),
        embodiment: Tensor::zeros([batch], (Kind::Int64, device)),
        gaze: (args.slots > 0).then(|| GazeInput {
            points: Tensor::rand([batch, args.slots, 2], opts),
            object_features: Tensor::randn(
                [batch, args.slots, config.gaze.object_feature_dim],
                opts,
            ),
            valid: Tensor::ones([batch, args.slots], (Kind::Bool, device)),
        }),
    };
    let mut failure = None;
    let timing = time_stage_warm(
        "policy",
        (batch as u32, config.action_horizon as u32),
        args.iters,
        args.warmup,
        || match head.sample(&conditioning, None) {
            // Waiting for the chunk's values makes the time the chunk's, on a GPU too.
            Ok(chunk) => drop(f64::try_from(chunk.sum(Kind::Float))),
            Err(e) => failure = Some(e),
        },
    );
    if let Some(e) = failure {
        return Err(e.into());
    }
    eprintln!(
        "policy: {} parameters, {} Euler steps, {} VL tokens, {} gaze slots, {} intra-op threads, device {:?}",
        head.var_store()
            .variables()
            .values()
            .map(|v| v.numel())
            .sum::<usize>(),
        config.flow.num_inference_timesteps,
        args.vl_tokens,
        args.slots,
        tch::get_num_threads(),
        device
    );
    report(&timing);
    Ok(())
}
