//! DINOv3 ViT against transformers' DINOv3ViTModel (tests/reference/dinov3_reference.py) with
//! every parameter random: a tiny config with a plain MLP, a tiny one with SwiGLU and a key bias,
//! and the full-size ViT-S/16; square, non-square (batch of two) and real-photograph inputs; the
//! Hub's, Meta's and (tiny) transformers 5's key layouts.

mod support;

use std::path::{Path, PathBuf};

use gaze2act_vision_models::VisionError;
use gaze2act_vision_models::dinov3::{self, Config, DinoV3};
use tch::{Device, Kind, Tensor};

/// The bound on every compared tensor.
const TOLERANCE: f64 = 1e-4;

struct Reference {
    dir: tempfile::TempDir,
    outputs: std::collections::HashMap<String, Tensor>,
}

impl Reference {
    fn run(config: &str, extra_inputs: Option<&Path>) -> Self {
        let dir = tempfile::tempdir().expect("temp dir");
        let out = dir.path().to_str().expect("utf-8 temp path").to_string();
        let mut args = vec![out.as_str(), config];
        let extra = extra_inputs.map(|p| p.to_str().expect("utf-8 path").to_string());
        if let Some(extra) = &extra {
            args.push(extra);
        }
        support::run_reference("dinov3_reference.py", &args);
        let outputs = support::read_tensors(&dir.path().join("outputs.safetensors"));
        Reference { dir, outputs }
    }

    fn path(&self, file: &str) -> PathBuf {
        self.dir.path().join(file)
    }

    fn config(&self) -> Config {
        Config::from_json_file(&self.path("config.json")).expect("reference config.json parses")
    }

    fn inputs(&self) -> Vec<String> {
        let mut names: Vec<String> = self
            .outputs
            .keys()
            .filter_map(|k| k.strip_suffix(".pixels").map(str::to_string))
            .collect();
        names.sort();
        names
    }

    /// Max abs differences of the model loaded from `weights` against the reference, over every
    /// input, the last hidden state and every layer 0..=L; asserts each is within TOLERANCE.
    fn check(&self, weights: &str, config: &Config) -> f64 {
        let model = DinoV3::load(&self.path(weights), config, Device::Cpu)
            .unwrap_or_else(|e| panic!("loading {weights}: {e}"));
        let layers: Vec<usize> = (0..=config.num_hidden_layers).collect();
        let mut worst = 0.0f64;
        for input in self.inputs() {
            let pixels = &self.outputs[&format!("{input}.pixels")];
            let out = model.forward_with_layers(pixels, &layers).expect("forward");
            let last = support::max_abs_diff(
                &out.last_hidden_state,
                &self.outputs[&format!("{input}.last_hidden_state")],
            );
            let mut line = format!("{weights} {input} {:?}: last {last:.2e}", pixels.size());
            let mut worst_here = last;
            for (&l, hs) in layers.iter().zip(&out.hidden_states) {
                let d =
                    support::max_abs_diff(hs, &self.outputs[&format!("{input}.hidden_states.{l}")]);
                line += &format!(", h{l} {d:.1e}");
                worst_here = worst_here.max(d);
            }
            println!("{line}");
            assert!(worst_here <= TOLERANCE, "{line}: above {TOLERANCE}");
            worst = worst.max(worst_here);
        }
        worst
    }
}

#[test]
fn tiny_configs_match_in_every_key_layout() {
    for name in ["tiny", "tiny_gated"] {
        let reference = Reference::run(name, None);
        let config = reference.config();
        assert_eq!(config.use_gated_mlp, name == "tiny_gated");
        assert_eq!(reference.inputs(), ["square", "wide"]);
        for weights in [
            "weights_hf.safetensors",
            "weights_meta.safetensors",
            "weights_tf5.safetensors",
        ] {
            let worst = reference.check(weights, &config);
            println!("{name} {weights}: max abs diff {worst:.3e}");
        }
        if name == "tiny_gated" {
            // A config without the key bias this checkpoint has must not drop it silently.
            let no_key_bias = Config {
                key_bias: false,
                ..config.clone()
            };
            for weights in ["weights_hf.safetensors", "weights_meta.safetensors"] {
                match DinoV3::load(&reference.path(weights), &no_key_bias, Device::Cpu) {
                    Err(e @ VisionError::WeightsMismatch { .. }) => println!("{e}"),
                    other => panic!("{weights}: expected WeightsMismatch, got {:?}", other.err()),
                }
            }
        }
    }
}

#[test]
fn vits16_matches_on_noise_and_a_real_image() {
    // The photograph goes through this crate's preprocessing; the reference runs on the same
    // tensor.
    // The Middlebury left view (741×500): a non-square photograph.
    let photo = support::real_images()
        .into_iter()
        .find(|p| p.ends_with("motorcycle_left.png"))
        .expect("Middlebury pair");
    let image = image::open(&photo).expect("real image opens").to_rgb8();
    let image = dinov3::resize_to_patch_multiple(&image, 16, Some(256));
    let pixels = dinov3::preprocess(&image, Device::Cpu);
    let inputs_dir = tempfile::tempdir().expect("temp dir");
    let extra = inputs_dir.path().join("real.safetensors");
    Tensor::write_safetensors(&[("real", &pixels)], &extra).expect("writes inputs");

    let reference = Reference::run("vits16", Some(&extra));
    let config = reference.config();
    assert_eq!(
        config,
        Config::vits16(),
        "transformers' ViT-S/16 config equals Config::vits16()"
    );
    assert_eq!(reference.inputs(), ["real", "square", "wide"]);
    for weights in ["weights_hf.safetensors", "weights_meta.safetensors"] {
        let worst = reference.check(weights, &config);
        println!("vits16 {weights}: max abs diff {worst:.3e}");
    }

    // φ from the reference's hidden states, by the definition, against dense_features.
    let model = DinoV3::load(
        &reference.path("weights_hf.safetensors"),
        &config,
        Device::Cpu,
    )
    .expect("loads");
    let layers = [3usize, 6, 9, 12];
    let wide = &reference.outputs["wide.pixels"];
    let features = model.dense_features(wide, &layers).expect("dense features");
    assert_eq!(features.size(), [2, 384, 10, 16]);
    let mut expected = Tensor::zeros([2, 160, 384], (Kind::Float, Device::Cpu));
    for l in layers {
        let patches = reference.outputs[&format!("wide.hidden_states.{l}")].narrow(1, 5, 160);
        let norm = patches.norm_scalaropt_dim(2.0, [-1i64].as_slice(), true);
        expected += patches / norm;
    }
    let expected = (expected / layers.len() as f64)
        .view([2, 10, 16, 384])
        .permute([0, 3, 1, 2]);
    let d = support::max_abs_diff(&features, &expected);
    println!("vits16 dense_features {layers:?}: max abs diff {d:.3e}");
    assert!(d <= TOLERANCE);
}

fn tiny_model() -> DinoV3 {
    let config = Config {
        hidden_size: 32,
        intermediate_size: 64,
        num_hidden_layers: 2,
        num_attention_heads: 2,
        num_register_tokens: 4,
        ..Config::default()
    };
    let vs = tch::nn::VarStore::new(Device::Cpu);
    DinoV3::new(vs.root(), &config).expect("valid config")
}

#[test]
fn bad_inputs_are_shape_errors() {
    let model = tiny_model();
    let ok = model
        .forward_with_layers(
            &Tensor::zeros([1, 3, 32, 48], (Kind::Float, Device::Cpu)),
            &[0, 2],
        )
        .expect("forward");
    assert_eq!(ok.last_hidden_state.size(), [1, 1 + 4 + 6, 32]);
    assert_eq!(ok.hidden_states.len(), 2);

    let bad: [(&str, Tensor); 5] = [
        (
            "not a multiple of 16",
            Tensor::zeros([1, 3, 224, 200 + 1], (Kind::Float, Device::Cpu)),
        ),
        (
            "4 channels",
            Tensor::zeros([1, 4, 32, 32], (Kind::Float, Device::Cpu)),
        ),
        (
            "no batch dim",
            Tensor::zeros([3, 32, 32], (Kind::Float, Device::Cpu)),
        ),
        (
            "empty batch",
            Tensor::zeros([0, 3, 32, 32], (Kind::Float, Device::Cpu)),
        ),
        (
            "bytes",
            Tensor::zeros([1, 3, 32, 32], (Kind::Uint8, Device::Cpu)),
        ),
    ];
    for (why, pixels) in bad {
        match model.forward(&pixels) {
            Err(e @ VisionError::Shape { .. }) => println!("{why}: {e}"),
            other => panic!("{why}: expected a Shape error, got {other:?}"),
        }
    }
    let pixels = Tensor::zeros([1, 3, 32, 32], (Kind::Float, Device::Cpu));
    assert!(matches!(
        model.forward_with_layers(&pixels, &[3]),
        Err(VisionError::Shape { .. })
    ));
    assert!(matches!(
        model.dense_features(&pixels, &[]),
        Err(VisionError::Shape { .. })
    ));
    let e = model
        .forward(&Tensor::zeros([1, 3, 224, 201], (Kind::Float, Device::Cpu)))
        .expect_err("shape");
    assert!(e.to_string().contains("[1, 3, 224, 201]"), "{e}");
}

#[test]
fn missing_weights_file_is_weights_missing() {
    let dir = tempfile::tempdir().expect("temp dir");
    let path = dir.path().join("dinov3_vits16.safetensors");
    match DinoV3::load(&path, &Config::vits16(), Device::Cpu) {
        Err(e @ VisionError::WeightsMissing { .. }) => println!("{e}"),
        other => panic!("expected WeightsMissing, got {:?}", other.err()),
    }
}
