//! The trainer: it fits a small dataset on its schedule, its checkpoints resume exactly, and
//! frozen parts stay as they were.

// The helpers below are test code too (clippy allows unwrap only inside #[test] functions).
#![allow(clippy::unwrap_used)]

mod common;

use common::conditioning;
use gaze2act_policy::train::{TrainConfig, Trainer, load_checkpoint};
use gaze2act_policy::{ActionHead, ActionHeadConfig, Conditioning, GazeInput, PolicyConfig};
use tch::{Device, Kind, Tensor};

/// Four demonstrations (smooth trajectories set by the state), eight copies of each per batch,
/// the last two action channels padding.
fn dataset(config: &ActionHeadConfig) -> (Conditioning, Tensor, Tensor) {
    let c = conditioning(config, 4, 40);
    let copies = 8;
    let c = Conditioning {
        vl_tokens: c.vl_tokens.repeat([copies, 1, 1]),
        vl_mask: None,
        state: c.state.repeat([copies, 1]),
        embodiment: c.embodiment.repeat([copies]),
        gaze: c.gaze.map(|g| GazeInput {
            points: g.points.repeat([copies, 1, 1]),
            object_features: g.object_features.repeat([copies, 1, 1]),
            valid: g.valid.repeat([copies, 1]),
        }),
    };
    let steps = Tensor::linspace(0.0, 1.0, config.action_horizon, (Kind::Float, Device::Cpu));
    let phase = c.state.narrow(1, 0, config.action_dim).unsqueeze(1);
    let actions = (steps.view([1, -1, 1]) * 3.0 + phase).sin();
    let mask = Tensor::ones_like(&actions);
    let _ = mask.narrow(2, config.action_dim - 2, 2).fill_(0.0);
    (c, actions, mask)
}

fn mean_loss(head: &ActionHead, data: &(Conditioning, Tensor, Tensor)) -> f64 {
    tch::manual_seed(50);
    let total: f64 = (0..16)
        .map(|_| f64::try_from(head.loss(&data.0, &data.1, &data.2, false).unwrap()).unwrap())
        .sum();
    total / 16.0
}

#[test]
fn trainer_fits_a_small_dataset_and_its_checkpoint_resumes() {
    let policy = PolicyConfig {
        action_head: ActionHeadConfig::tiny(),
        inputs: gaze2act_policy::InputsConfig {
            joint_groups: vec![gaze2act_policy::config::JointGroupConfig {
                name: "arm".into(),
                dim: 6,
            }],
            ..Default::default()
        },
        normalization: None,
        train: TrainConfig {
            steps: 600,
            lr: 2e-3,
            warmup_frac: 0.0,
            ..TrainConfig::default()
        },
    };
    tch::manual_seed(5);
    let head = ActionHead::new(policy.action_head.clone(), Device::Cpu).unwrap();
    let data = dataset(&policy.action_head);
    let start = mean_loss(&head, &data);
    let mut trainer = Trainer::new(&head, policy.train.clone()).unwrap();
    for _ in 0..policy.train.steps {
        trainer.step(&head, &data.0, &data.1, &data.2).unwrap();
    }
    let end = mean_loss(&head, &data);
    eprintln!(
        "flow-matching loss {start:.4} -> {end:.4} in {} steps",
        trainer.progress.step
    );
    assert!(start / end >= 10.0, "{start} -> {end}");
    let sampled = head.sample(&data.0, None).unwrap();
    let err = f64::try_from(((sampled - &data.1) * &data.2).abs().mean(Kind::Float)).unwrap();
    assert!(err < 0.1, "mean abs error of sampled chunks {err}");

    let dir = tempfile::tempdir().unwrap();
    trainer.save(&head, &policy, dir.path()).unwrap();
    let (config, loaded, progress) = load_checkpoint(dir.path(), Device::Cpu).unwrap();
    assert_eq!(config, policy);
    assert_eq!(progress.step, 600);
    let noise = Tensor::randn([32, 6, 8], (Kind::Float, Device::Cpu));
    let a = head.sample(&data.0, Some(&noise)).unwrap();
    let b = loaded.sample(&data.0, Some(&noise)).unwrap();
    assert_eq!(f64::try_from((a - b).abs().max()).unwrap(), 0.0);
}

#[test]
fn frozen_parts_do_not_move() {
    let config = ActionHeadConfig::tiny();
    let head = ActionHead::new(config.clone(), Device::Cpu).unwrap();
    let data = dataset(&config);
    let train = TrainConfig {
        steps: 3,
        lr: 1e-2,
        freeze: vec!["model.transformer_blocks".into(), "vlln".into()],
        ..TrainConfig::default()
    };
    let snapshot = |part: &str| -> Vec<Tensor> {
        let vars = head.var_store().variables();
        let mut names: Vec<&String> = vars.keys().filter(|k| k.contains(part)).collect();
        names.sort();
        names.iter().map(|k| vars[*k].copy()).collect()
    };
    let (frozen, trained) = (
        snapshot("model.transformer_blocks"),
        snapshot("action_encoder"),
    );
    let mut trainer = Trainer::new(&head, train).unwrap();
    for _ in 0..3 {
        trainer.step(&head, &data.0, &data.1, &data.2).unwrap();
    }
    let moved = |before: &[Tensor], part: &str| -> f64 {
        before
            .iter()
            .zip(snapshot(part))
            .map(|(a, b)| f64::try_from((a - b).abs().sum(Kind::Float)).unwrap())
            .sum()
    };
    assert_eq!(moved(&frozen, "model.transformer_blocks"), 0.0);
    assert!(moved(&trained, "action_encoder") > 0.0);
    let err = Trainer::new(
        &head,
        TrainConfig {
            freeze: vec!["no_such_module".into()],
            ..TrainConfig::default()
        },
    )
    .err()
    .unwrap()
    .to_string();
    assert!(err.contains("no_such_module"), "{err}");
}
