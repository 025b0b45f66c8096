//! The action head: GR00T N1.5's names and size, checkpoint round trips, the gaze branch's
//! zero start and its gradients, and named errors for bad input (training: `train.rs`).

// The helpers below are test code too (clippy allows unwrap only inside #[test] functions).
#![allow(clippy::unwrap_used)]

mod common;

use common::conditioning;
use gaze2act_policy::{ActionHead, ActionHeadConfig, Conditioning, Materialize, checkpoint};
use tch::{Device, Kind, Tensor, nn::OptimizerConfig};

fn max_abs_diff(a: &Tensor, b: &Tensor) -> f64 {
    f64::try_from((a - b).abs().max()).unwrap()
}

#[test]
fn n1_5_config_has_groots_names_and_about_1_07_billion_parameters() {
    let mut config = ActionHeadConfig::n1_5();
    config.gaze.enabled = false;
    let head = ActionHead::build(config, Device::Cpu, Materialize::ShapesOnly).unwrap();
    let counts = checkpoint::parameter_counts(&head);
    let total = counts["total"];
    eprintln!("N1.5 action head (H = 50): {total} parameters; by module {counts:?}");
    assert!((1_060_000_000..1_080_000_000).contains(&total), "{total}");
    let vars = head.var_store().variables();
    for name in [
        "action_head.model.timestep_encoder.timestep_embedder.linear_1.weight",
        "action_head.model.timestep_encoder.timestep_embedder.linear_2.bias",
        "action_head.model.transformer_blocks.0.norm1.linear.weight",
        "action_head.model.transformer_blocks.0.attn1.to_q.weight",
        "action_head.model.transformer_blocks.15.attn1.to_out.0.weight",
        "action_head.model.transformer_blocks.3.ff.net.0.proj.weight",
        "action_head.model.transformer_blocks.3.ff.net.2.bias",
        "action_head.model.proj_out_1.weight",
        "action_head.model.proj_out_2.weight",
        "action_head.vl_self_attention.transformer_blocks.3.attn1.to_k.weight",
        "action_head.vl_self_attention.transformer_blocks.0.norm1.weight",
        "action_head.vlln.weight",
        "action_head.state_encoder.layer1.W",
        "action_head.action_encoder.W2.b",
        "action_head.action_decoder.layer2.W",
        "action_head.future_tokens.weight",
        "action_head.position_embedding.weight",
    ] {
        assert!(vars.contains_key(name), "missing {name}");
    }
    let size = |n: &str| vars[n].size();
    // Even blocks read the 2048-wide backbone tokens, odd blocks their own 1536-wide ones.
    assert_eq!(
        size("action_head.model.transformer_blocks.0.attn1.to_k.weight"),
        [1536, 2048]
    );
    assert_eq!(
        size("action_head.model.transformer_blocks.1.attn1.to_k.weight"),
        [1536, 1536]
    );
    assert_eq!(size("action_head.state_encoder.layer1.W"), [32, 64, 1024]);
    assert_eq!(size("action_head.action_encoder.W2.W"), [32, 3072, 1536]);
    assert_eq!(size("action_head.action_decoder.layer2.W"), [32, 1024, 32]);
    assert_eq!(size("action_head.model.proj_out_2.weight"), [1024, 1536]);
    assert_eq!(size("action_head.position_embedding.weight"), [1024, 1536]);
    // The DiT's norms and the output norm have no weights; the VL blocks' do.
    assert!(
        !vars
            .keys()
            .any(|k| k.contains("model.transformer_blocks.0.norm3"))
    );
    assert!(vars.contains_key("action_head.vl_self_attention.transformer_blocks.0.norm3.bias"));
}

#[test]
fn tiny_head_round_trips_through_safetensors_in_f32_and_bf16() {
    let config = ActionHeadConfig::tiny();
    tch::manual_seed(1);
    let head = ActionHead::new(config.clone(), Device::Cpu).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("head.safetensors");
    checkpoint::save(&head, &path).unwrap();

    tch::manual_seed(2);
    let mut fresh = ActionHead::new(config.clone(), Device::Cpu).unwrap();
    let c = conditioning(&config, 3, 7);
    let noise = Tensor::randn(
        [3, config.action_horizon, config.action_dim],
        (Kind::Float, Device::Cpu),
    );
    let before = fresh.sample(&c, Some(&noise)).unwrap();
    let report = checkpoint::load(&mut fresh, &path).unwrap();
    assert_eq!(report.loaded, head.var_store().len());
    assert!(
        report.gaze_initialised.is_empty() && report.unused == 0,
        "{report:?}"
    );
    let want = head.sample(&c, Some(&noise)).unwrap();
    let got = fresh.sample(&c, Some(&noise)).unwrap();
    assert!(
        max_abs_diff(&before, &want) > 1e-3,
        "a fresh head must differ before loading"
    );
    assert_eq!(max_abs_diff(&got, &want), 0.0);

    // The same tensors in bf16 (as GR00T checkpoints ship) load into an f32 head.
    let bf16: Vec<(String, Tensor)> = head
        .var_store()
        .variables()
        .into_iter()
        .map(|(k, v)| (k, v.to_kind(Kind::BFloat16)))
        .collect();
    let path16 = dir.path().join("head-bf16.safetensors");
    Tensor::write_safetensors(&bf16, &path16).unwrap();
    checkpoint::load(&mut fresh, &path16).unwrap();
    assert_eq!(fresh.kind(), Kind::Float);
    let got = fresh.sample(&c, Some(&noise)).unwrap();
    let err = max_abs_diff(&got, &want);
    assert!(err > 0.0 && err < 0.2, "bf16 rounding only: {err}");

    // A checkpoint of another config is refused, naming what does not fit.
    let mut other = config.clone();
    other.hidden_size = 40;
    let mut wrong = ActionHead::new(other, Device::Cpu).unwrap();
    let err = checkpoint::load(&mut wrong, &path).unwrap_err().to_string();
    assert!(
        err.contains("wrong shape") && err.contains("state_encoder"),
        "{err}"
    );
}

#[test]
fn gaze_head_starts_as_the_vanilla_head_for_any_gaze() {
    let mut vanilla_config = ActionHeadConfig::tiny();
    vanilla_config.gaze.enabled = false;
    tch::manual_seed(3);
    let vanilla = ActionHead::new(vanilla_config.clone(), Device::Cpu).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("vanilla.safetensors");
    checkpoint::save(&vanilla, &path).unwrap();

    let config = ActionHeadConfig::tiny();
    let mut gazed = ActionHead::new(config.clone(), Device::Cpu).unwrap();
    // A vanilla (or GR00T) checkpoint lacks the gaze branch: it stays as initialised.
    let report = checkpoint::load(&mut gazed, &path).unwrap();
    assert!(
        report
            .gaze_initialised
            .iter()
            .any(|n| n.ends_with("to_out_gaze.weight"))
    );
    assert!(
        report
            .gaze_initialised
            .iter()
            .any(|n| n.contains("gaze_encoder.w_fuse"))
    );

    let noise = Tensor::randn(
        [2, config.action_horizon, config.action_dim],
        (Kind::Float, Device::Cpu),
    );
    for seed in [10, 11, 12] {
        let c = conditioning(&config, 2, seed);
        let with_gaze = gazed.sample(&c, Some(&noise)).unwrap();
        let plain = vanilla
            .sample(&Conditioning { gaze: None, ..c }, Some(&noise))
            .unwrap();
        let d = max_abs_diff(&with_gaze, &plain);
        assert!(d <= 1e-6, "seed {seed}: {d}");
    }
}

/// Gradient norm of every parameter whose name contains `part`.
fn grad_norm(head: &ActionHead, part: &str) -> f64 {
    head.var_store()
        .variables()
        .iter()
        .filter(|(k, _)| k.contains(part))
        .map(|(_, v)| {
            let g = v.grad();
            if g.defined() {
                f64::try_from(g.norm()).unwrap()
            } else {
                0.0
            }
        })
        .sum()
}

#[test]
fn gaze_branch_learns_after_one_step_and_single_tokens_starve_the_key() {
    for (tokens, key_learns) in [(1, false), (3, true)] {
        let mut config = ActionHeadConfig::tiny();
        config.gaze.tokens_per_target = tokens;
        tch::manual_seed(4);
        let head = ActionHead::new(config.clone(), Device::Cpu).unwrap();
        let mut opt = tch::nn::AdamW::default()
            .build(head.var_store(), 1e-3)
            .unwrap();
        let c = conditioning(&config, 4, 20);
        let actions = Tensor::randn(
            [4, config.action_horizon, config.action_dim],
            (Kind::Float, Device::Cpu),
        );
        let mask = Tensor::ones_like(&actions);
        let step = |opt: &mut tch::nn::Optimizer| {
            tch::manual_seed(30);
            opt.zero_grad();
            head.loss(&c, &actions, &mask, true).unwrap().backward();
        };
        step(&mut opt);
        // At zero init only the output projection sees a gradient.
        assert!(grad_norm(&head, "to_out_gaze") > 0.0);
        assert_eq!(grad_norm(&head, "to_v_gaze"), 0.0);
        opt.step();
        step(&mut opt);
        assert!(grad_norm(&head, "to_v_gaze") > 0.0, "tokens {tokens}");
        assert!(
            grad_norm(&head, "gaze_encoder.w_fuse") > 0.0,
            "tokens {tokens}"
        );
        let key = grad_norm(&head, "to_k_gaze");
        assert_eq!(
            key > 1e-9,
            key_learns,
            "tokens {tokens}: to_k_gaze gradient {key}"
        );
    }
}

#[test]
fn bad_inputs_are_named_errors() {
    let config = ActionHeadConfig::tiny();
    let head = ActionHead::new(config.clone(), Device::Cpu).unwrap();
    let mut c = conditioning(&config, 2, 60);
    c.state = Tensor::zeros([2, 3], (Kind::Float, Device::Cpu));
    let err = head.sample(&c, None).err().unwrap().to_string();
    assert!(
        err.contains("state") && err.contains("max_state_dim"),
        "{err}"
    );
    let mut c = conditioning(&config, 2, 60);
    c.embodiment = Tensor::from_slice(&[0i64, 9]);
    let err = head.sample(&c, None).err().unwrap().to_string();
    assert!(err.contains("max_num_embodiments"), "{err}");
    let mut c = conditioning(&config, 2, 60);
    c.gaze.as_mut().unwrap().object_features = Tensor::zeros([2, 2, 3], (Kind::Float, Device::Cpu));
    let err = head.sample(&c, None).err().unwrap().to_string();
    assert!(err.contains("object_feature_dim"), "{err}");
}
