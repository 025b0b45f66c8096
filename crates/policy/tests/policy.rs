//! The policy as the node and the trainer use it: observations in, chunks out; checkpoints
//! that round-trip; bad observations rejected with the field named; training reaches the
//! built-in encoders.

// The helpers below are test code too (clippy allows unwrap only inside #[test] functions).
#![allow(clippy::unwrap_used)]

use gaze2act_policy::config::JointGroupConfig;
use gaze2act_policy::normalize::Normalization;
use gaze2act_policy::train::{Progress, TrainConfig, Trainer};
use gaze2act_policy::{
    ActionHeadConfig, Demonstration, InputsConfig, Observation, Policy, PolicyConfig, TargetView,
};
use tch::{Device, Kind, Tensor};

const JOINTS: usize = 6;

fn config() -> PolicyConfig {
    PolicyConfig {
        action_head: ActionHeadConfig::tiny(),
        inputs: InputsConfig {
            joint_groups: vec![JointGroupConfig {
                name: "arm".into(),
                dim: JOINTS,
            }],
            ..InputsConfig::default()
        },
        ..PolicyConfig::default()
    }
}

fn observation(x: f32) -> Observation {
    let rgb: Vec<u8> = (0..40 * 30 * 3).map(|k| (k % 200) as u8).collect();
    Observation::from_rgb(
        &rgb,
        40,
        30,
        "pick it up",
        vec![0.1; JOINTS],
        vec![TargetView {
            slot: 0,
            point: [x, 0.5],
            bbox: [x * 40.0 - 4.0, 10.0, x * 40.0 + 4.0, 20.0],
        }],
    )
    .unwrap()
}

#[test]
fn a_saved_policy_predicts_the_same_chunks() {
    tch::manual_seed(1);
    let policy = Policy::new(config(), Device::Cpu).unwrap();
    let horizon = policy.config.action_head.action_horizon;
    let noise = Tensor::randn(
        [1, horizon, policy.config.action_head.action_dim],
        (Kind::Float, Device::Cpu),
    );
    let chunk = policy.predict(&observation(0.3), Some(&noise)).unwrap();
    assert_eq!(chunk.len(), horizon as usize * JOINTS);

    let dir = tempfile::tempdir().unwrap();
    policy
        .save(
            &Progress {
                step: 7,
                loss: Some(0.5),
            },
            dir.path(),
        )
        .unwrap();
    let (loaded, progress) = Policy::load(dir.path(), Device::Cpu).unwrap();
    assert_eq!(progress.step, 7);
    let again = loaded.predict(&observation(0.3), Some(&noise)).unwrap();
    let d = chunk
        .iter()
        .zip(&again)
        .map(|(a, b)| (a - b).abs())
        .fold(0f32, f32::max);
    assert!(d < 1e-6, "reloaded policy differs by {d}");

    // A head-only file is not a whole policy.
    let head_only = tempfile::tempdir().unwrap();
    let (_, head, _) = {
        let trainer = Trainer::new(&policy.head, TrainConfig::default()).unwrap();
        trainer
            .save(&policy.head, &policy.config, head_only.path())
            .unwrap();
        gaze2act_policy::train::load_checkpoint(head_only.path(), Device::Cpu).unwrap()
    };
    assert_eq!(head.config, policy.config.action_head);
    let err = Policy::load(&dir.path().join("missing"), Device::Cpu)
        .err()
        .unwrap();
    assert!(err.to_string().contains("weights.safetensors"), "{err}");
}

#[test]
fn bad_observations_name_what_is_wrong() {
    let policy = Policy::new(config(), Device::Cpu).unwrap();
    let expect = |o: Observation, needle: &str| {
        let err = policy.predict(&o, None).unwrap_err().to_string();
        assert!(err.contains(needle), "{err}");
    };
    let mut o = observation(0.5);
    o.state.pop();
    expect(o, "joints");
    let mut o = observation(0.5);
    o.state[2] = f32::NAN;
    expect(o, "joint 2");
    let mut o = observation(0.5);
    o.targets.push(o.targets[0]);
    expect(o, "twice");
    let mut o = observation(0.5);
    o.targets[0].bbox = [5.0, 5.0, 5.0, 9.0];
    expect(o, "slot 0");
    let mut o = observation(0.5);
    o.targets[0].point = [f32::INFINITY, 0.0];
    expect(o, "not finite");
    // A slot past inputs.slots is ignored, not an error.
    let mut o = observation(0.5);
    o.targets[0].slot = 5;
    assert!(policy.predict(&o, None).is_ok());
    let other =
        Observation::from_rgb(&[0; 20 * 10 * 3], 20, 10, "x", vec![0.0; JOINTS], vec![]).unwrap();
    let err = policy
        .conditioning(&[&observation(0.5), &other])
        .err()
        .unwrap();
    assert!(err.to_string().contains("differ in size"), "{err}");
}

#[test]
fn training_steps_reach_the_backbone_and_the_object_encoder_and_ranges_map_back() {
    let demos: Vec<Demonstration> = (0..4)
        .map(|i| {
            let x = 0.2 + 0.2 * i as f32;
            Demonstration {
                observation: observation(x),
                actions: (0..ActionHeadConfig::tiny().action_horizon as usize * JOINTS)
                    .map(|k| 2.0 * x + 0.01 * k as f32)
                    .collect(),
            }
        })
        .collect();
    let mut config = config();
    config.normalization = Some(Normalization::fit(&demos, JOINTS).unwrap());
    tch::manual_seed(2);
    let policy = Policy::new(config, Device::Cpu).unwrap();
    let snapshot = |prefix: &str| -> Vec<(String, Tensor)> {
        let mut vars: Vec<(String, Tensor)> = policy
            .head
            .var_store()
            .variables()
            .into_iter()
            .filter(|(n, _)| n.starts_with(prefix))
            .map(|(n, t)| (n, t.detach().copy()))
            .collect();
        vars.sort_by(|a, b| a.0.cmp(&b.0));
        vars
    };
    let (backbone, objects) = (snapshot("backbone."), snapshot("object_encoder."));
    assert!(!backbone.is_empty() && !objects.is_empty());
    let mut trainer = Trainer::new(
        &policy.head,
        TrainConfig {
            steps: 3,
            lr: 1e-3,
            warmup_frac: 0.0,
            ..TrainConfig::default()
        },
    )
    .unwrap();
    let batch: Vec<&Demonstration> = demos.iter().collect();
    for _ in 0..3 {
        assert!(
            trainer
                .step_demonstrations(&policy, &batch)
                .unwrap()
                .is_finite()
        );
    }
    let moved = |before: &[(String, Tensor)], prefix: &str| {
        snapshot(prefix)
            .iter()
            .zip(before)
            .any(|((_, a), (_, b))| f64::try_from((a - b).abs().max()).unwrap() > 0.0)
    };
    assert!(moved(&backbone, "backbone."), "the backbone did not train");
    assert!(
        moved(&objects, "object_encoder."),
        "the object encoder did not train"
    );
    // Predictions come back in radians, inside (about) the demonstrated range.
    let chunk = policy.predict(&demos[0].observation, None).unwrap();
    let range = &policy.config.normalization.as_ref().unwrap().action;
    for (i, v) in chunk.iter().enumerate() {
        let (lo, hi) = (range.min[i % JOINTS], range.max[i % JOINTS]);
        assert!(
            *v > lo - 3.0 * (hi - lo) && *v < hi + 3.0 * (hi - lo),
            "{v} vs [{lo}, {hi}]"
        );
    }
}

/// Sum of |w| over every parameter: changes when any of them moves.
fn parameter_mass(policy: &Policy) -> f64 {
    let vars = policy.head.var_store().variables();
    vars.values()
        .map(|t| f64::try_from(t.detach().abs().sum(Kind::Float)).unwrap())
        .sum()
}

#[test]
fn bf16_matrix_products_keep_the_chunk_and_train_the_f32_parameters() {
    let demos: Vec<Demonstration> = (0..4)
        .map(|i| Demonstration {
            observation: observation(0.2 + 0.2 * i as f32),
            actions: vec![
                0.3 * i as f32;
                ActionHeadConfig::tiny().action_horizon as usize * JOINTS
            ],
        })
        .collect();
    let batch: Vec<&Demonstration> = demos.iter().collect();
    tch::manual_seed(4);
    let policy = Policy::new(config(), Device::Cpu).unwrap();
    // The same chunk from the same noise, to bfloat16's ~3 significant digits.
    let h = policy.config.action_head.action_horizon;
    let noise = Tensor::randn([1, h, 8], (Kind::Float, Device::Cpu));
    let predict = |kind: Option<Kind>| {
        gaze2act_policy::with_compute_kind(kind, || {
            policy.predict(&demos[1].observation, Some(&noise)).unwrap()
        })
    };
    let (f32_chunk, bf16_chunk) = (predict(None), predict(Some(Kind::BFloat16)));
    let scale = f32_chunk.iter().fold(0f32, |m, v| m.max(v.abs()));
    let diff = f32_chunk
        .iter()
        .zip(&bf16_chunk)
        .fold(0f32, |m, (a, b)| m.max((a - b).abs()));
    assert!(
        diff < 0.02 * scale,
        "bf16 chunk off by {diff} (scale {scale})"
    );
    assert!(diff > 0.0, "bf16 changed nothing: were the products cast?");
    let mut trainer = Trainer::new(
        &policy.head,
        TrainConfig {
            steps: 2,
            warmup_frac: 0.0,
            precision: gaze2act_policy::train::Precision::Bf16,
            ..TrainConfig::default()
        },
    )
    .unwrap();
    let before = parameter_mass(&policy);
    assert!(
        trainer
            .step_demonstrations(&policy, &batch)
            .unwrap()
            .is_finite()
    );
    let kinds: Vec<Kind> = policy
        .head
        .var_store()
        .variables()
        .values()
        .map(Tensor::kind)
        .collect();
    assert!(
        kinds.iter().all(|k| *k == Kind::Float),
        "parameters left float32"
    );
    let after = parameter_mass(&policy);
    assert_ne!(before, after, "the bf16 step did not move the parameters");
}
