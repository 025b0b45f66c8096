//! SAM v1 against transformers' SamModel / SamProcessor (tests/reference/sam_reference.py) with
//! every parameter random: a tiny config (windowed attention with padded windows, one global
//! layer) through every kind of prompt, single and batched, and the full-size ViT-B at 1024² on
//! a real photograph through this crate's preprocessing, prompts mapped from the photograph's
//! pixels and masks postprocessed back to them.

mod support;
use support::{Diffs, prompt_of};

use std::path::{Path, PathBuf};
use std::time::Instant;

use gaze2act_vision_models::VisionError;
use gaze2act_vision_models::sam::{
    self, Config, MaskDecoder, MaskDecoderConfig, PositionalEmbedding, Prompt, PromptEncoder,
    PromptEncoderConfig, PromptTensors, Sam,
};
use tch::{Device, Kind, Tensor};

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
        support::run_reference("sam_reference.py", &args);
        let outputs = support::read_tensors(&dir.path().join("outputs.safetensors"));
        Reference { dir, outputs }
    }

    fn path(&self, file: &str) -> PathBuf {
        self.dir.path().join(file)
    }

    fn config(&self) -> Config {
        Config::from_json_file(&self.path("config.json")).expect("reference config.json parses")
    }

    fn get(&self, key: &str) -> Option<&Tensor> {
        self.outputs.get(key)
    }

    fn prompts(&self, case: &str) -> PromptTensors {
        support::case_prompts(&self.outputs, case)
    }
}

/// Compares a case's prompt embeddings, batched masks and IoUs (m0, m1) and, for B = 1, the
/// single-prompt API's; `embeddings` are the image embeddings the decoder runs on.
fn check_case(model: &Sam, reference: &Reference, case: &str, embeddings: &Tensor) -> f64 {
    let mut diffs = Diffs::default();
    let prompts = reference.prompts(case);
    let grid = (embeddings.size()[2], embeddings.size()[3]);
    let emb = model
        .prompt_embeddings(&prompts, grid)
        .expect("prompt embeddings");
    match (&emb.sparse, reference.get(&format!("{case}.sparse"))) {
        (Some(ours), Some(theirs)) => {
            diffs.check("sparse", ours, theirs);
        }
        (None, None) => {}
        (ours, theirs) => panic!(
            "{case}: sparse embeddings {:?} vs reference {:?}",
            ours.as_ref().map(Tensor::size),
            theirs.map(Tensor::size)
        ),
    }
    diffs.check(
        "dense",
        &emb.dense,
        &reference.outputs[&format!("{case}.dense")],
    );
    let single = embeddings.size()[0] == 1;
    for m in [false, true] {
        let key = |what: &str| format!("{case}.m{}.{what}", u8::from(m));
        let out = model
            .decode_tensors(embeddings, &prompts, m)
            .expect("decode_tensors");
        diffs.check(
            &format!("m{} masks", u8::from(m)),
            &out.masks,
            &reference.outputs[&key("masks")],
        );
        diffs.check(
            &format!("m{} iou", u8::from(m)),
            &out.iou_scores,
            &reference.outputs[&key("iou")],
        );
        if single {
            let decoded = model
                .decode(embeddings, &prompt_of(&prompts), m)
                .expect("decode");
            assert_eq!(decoded.masks_logits.size()[0], if m { 3 } else { 1 });
            diffs.check(
                "decode()",
                &decoded.masks_logits,
                &reference.outputs[&key("masks")].get(0).get(0),
            );
            diffs.check(
                "iou()",
                &decoded.iou_scores,
                &reference.outputs[&key("iou")].get(0).get(0),
            );
        }
    }
    diffs.print(case);
    diffs.worst
}

#[test]
fn tiny_config_matches_every_prompt() {
    let start = Instant::now();
    let reference = Reference::run("tiny", None);
    let config = reference.config();
    assert_eq!(config.vision_config.global_attn_indexes, [1]);
    assert_eq!(config.vision_config.window_size, 6);
    println!("tiny reference: {:.1} s", start.elapsed().as_secs_f64());
    let mut worst = 0.0f64;
    for weights in ["weights.safetensors", "weights_untied.safetensors"] {
        let model = Sam::load(&reference.path(weights), &config, Device::Cpu)
            .unwrap_or_else(|e| panic!("loading {weights}: {e}"));
        let pixels = &reference.outputs["noise.pixels"];
        let embeddings = model.image_embeddings(pixels).expect("image embeddings");
        let mut diffs = Diffs::default();
        worst = worst.max(diffs.check(
            "image embeddings",
            &embeddings,
            &reference.outputs["noise.image_embeddings"],
        ));
        diffs.print(&format!("tiny {weights} {:?}", pixels.size()));
        let theirs = &reference.outputs["noise.image_embeddings"];
        for case in ["points", "box", "points_box", "mask", "none"] {
            worst = worst.max(check_case(
                &model,
                &reference,
                case,
                &theirs.narrow(0, 0, 1),
            ));
        }
        worst = worst.max(check_case(&model, &reference, "batched", theirs));
    }
    println!(
        "tiny: max abs diff {worst:.3e}; {:.1} s",
        start.elapsed().as_secs_f64()
    );

    // A checkpoint whose tied copy of the positional embedding differs is refused.
    let mut tensors = support::read_tensors(&reference.path("weights.safetensors"));
    let tied = "prompt_encoder.shared_embedding.positional_embedding";
    let changed = &tensors[tied] + 1.0;
    tensors.insert(tied.to_string(), changed);
    let bad = reference.path("weights_bad_tie.safetensors");
    let named: Vec<(&str, &Tensor)> = tensors.iter().map(|(k, v)| (k.as_str(), v)).collect();
    Tensor::write_safetensors(&named, &bad).expect("writes");
    match Sam::load(&bad, &config, Device::Cpu) {
        Err(e @ VisionError::WeightsMismatch { .. }) => println!("{e}"),
        other => panic!(
            "expected WeightsMismatch, got {:?}",
            other.err().map(|e| e.to_string())
        ),
    }
}

#[test]
fn vit_b_matches_on_a_real_photograph() {
    let start = Instant::now();
    // An Aria RGB frame through this crate's preprocessing; the reference runs on that tensor.
    let photo = support::real_images()
        .into_iter()
        .next()
        .expect("a real image");
    let image = image::open(&photo).expect("real image opens").to_rgb8();
    // A non-square crop (the frames are square), so that the padding, its cropping in
    // postprocessing and the per-axis prompt mapping all matter: 1408×1000 → 1024×727.
    let (fw, fh) = image.dimensions();
    let crop_h = fh * 1000 / 1408; // 1000 rows of the 1408² frames
    let image = image::imageops::crop_imm(&image, 0, (fh - crop_h) / 2, fw, crop_h).to_image();
    let pre = sam::preprocess(&image, 1024, Device::Cpu);
    assert!(pre.resized_size.0 < 1024, "{:?}", pre.resized_size);
    let (h, w) = pre.original_size;
    // Prompts in the photograph's pixels (whole pixels, exact in f32 too).
    let at = |fx: f64, fy: f64| [(fx * w as f64).round(), (fy * h as f64).round()];
    let points_orig = [at(0.4, 0.55), at(0.8, 0.2)];
    let labels = [1i64, 0];
    let ([x1, y1], [x2, y2]) = (at(0.25, 0.3), at(0.7, 0.9));
    let box_orig = [x1, y1, x2, y2];
    let rgb = Tensor::from_slice(image.as_raw()).view([h as i64, w as i64, 3]);
    let flat_points: Vec<f32> = points_orig.iter().flatten().map(|&v| v as f32).collect();
    let box32: Vec<f32> = box_orig.iter().map(|&v| v as f32).collect();
    let inputs_dir = tempfile::tempdir().expect("temp dir");
    let extra = inputs_dir.path().join("real.safetensors");
    let points_t = Tensor::from_slice(&flat_points).view([2, 2]);
    let labels_t = Tensor::from_slice(&labels);
    let box_t = Tensor::from_slice(&box32);
    Tensor::write_safetensors(
        &[
            ("real.pixels", &pre.pixels),
            ("real.rgb", &rgb),
            ("real.points_orig", &points_t),
            ("real.labels", &labels_t),
            ("real.box_orig", &box_t),
        ],
        &extra,
    )
    .expect("writes inputs");

    let reference = Reference::run("vit_b", Some(&extra));
    println!(
        "vit_b reference ({}, {w}×{h}): {:.1} s",
        photo.display(),
        start.elapsed().as_secs_f64()
    );
    let mut config = reference.config();
    assert_eq!(config.vision_config.mlp_dim, Some(3072));
    config.vision_config.mlp_dim = None;
    assert_eq!(
        config,
        Config::vit_b(),
        "transformers' ViT-B config equals Config::vit_b()"
    );

    let t = Instant::now();
    let model =
        Sam::load(&reference.path("weights.safetensors"), &config, Device::Cpu).expect("loads");
    let embeddings = model
        .image_embeddings(&pre.pixels)
        .expect("image embeddings");
    println!(
        "vit_b image encoder (ours): {:.1} s",
        t.elapsed().as_secs_f64()
    );
    let mut diffs = Diffs::default();
    let mut worst = diffs.check(
        "image embeddings",
        &embeddings,
        &reference.outputs["real.image_embeddings"],
    );
    assert_eq!(embeddings.size(), [1, 256, 64, 64]);
    // SamProcessor's own preprocessing of the photograph, for information (its resize is
    // torchvision's, ours the image crate's).
    let hf_pixels = &reference.outputs["real.hf_pixels"];
    let pixel_gap = support::max_abs_diff(&pre.pixels, hf_pixels);
    let mean_gap = (&pre.pixels - hf_pixels)
        .abs()
        .mean(Kind::Float)
        .double_value(&[]);
    diffs.print("vit_b real");
    println!(
        "preprocessing vs SamProcessor (not asserted: the resize filters differ): max {pixel_gap:.3}, mean {mean_gap:.4} (normalised units)"
    );

    // The prompts mapped as SamProcessor maps them.
    let points: Vec<[f64; 2]> = points_orig.iter().map(|&p| pre.to_input_frame(p)).collect();
    let bbox = pre.box_to_input_frame(box_orig);
    let flat: Vec<f32> = points.iter().flatten().map(|&v| v as f32).collect();
    diffs.check(
        "mapped points",
        &Tensor::from_slice(&flat).view([1, 1, 2, 2]),
        &reference.outputs["real.points"],
    );
    let b32: Vec<f32> = bbox.iter().map(|&v| v as f32).collect();
    diffs.check(
        "mapped box",
        &Tensor::from_slice(&b32).view([1, 1, 4]),
        &reference.outputs["real.boxes"],
    );
    let reshaped =
        Vec::<i64>::try_from(&reference.outputs["real.reshaped_input_size"]).expect("sizes");
    assert_eq!(
        reshaped,
        [pre.resized_size.0 as i64, pre.resized_size.1 as i64]
    );
    diffs.print("vit_b prompts");

    for (case, prompt) in [
        (
            "real_points",
            Prompt {
                points: points.clone(),
                labels: labels.to_vec(),
                ..Prompt::default()
            },
        ),
        (
            "real_box",
            Prompt {
                bbox: Some(bbox),
                ..Prompt::default()
            },
        ),
    ] {
        // End to end: our embeddings of our preprocessing.
        let emb = model
            .prompt_embeddings(&prompt.to_tensors(Device::Cpu).expect("tensors"), (64, 64))
            .expect("prompt embeddings");
        let sparse = emb.sparse.expect("sparse");
        worst = worst.max(diffs.check(
            "sparse",
            &sparse,
            &reference.outputs[&format!("{case}.sparse")],
        ));
        worst = worst.max(diffs.check(
            "dense",
            &emb.dense,
            &reference.outputs[&format!("{case}.dense")],
        ));
        for m in [false, true] {
            let key = |what: &str| format!("{case}.m{}.{what}", u8::from(m));
            let decoded = model.decode(&embeddings, &prompt, m).expect("decode");
            let tag = u8::from(m);
            worst = worst.max(diffs.check(
                &format!("m{tag} masks"),
                &decoded.masks_logits,
                &reference.outputs[&key("masks")].get(0).get(0),
            ));
            worst = worst.max(diffs.check(
                &format!("m{tag} iou"),
                &decoded.iou_scores,
                &reference.outputs[&key("iou")].get(0).get(0),
            ));
            let post = sam::postprocess_masks(&decoded.masks_logits, &pre).expect("postprocess");
            assert_eq!(post.size()[1..], [h as i64, w as i64]);
            worst = worst.max(diffs.check(
                &format!("m{tag} post-processed"),
                &post,
                &reference.outputs[&key("post")].get(0),
            ));
        }
        diffs.print(case);
    }
    println!(
        "vit_b: max abs diff {worst:.3e}; {:.1} s",
        start.elapsed().as_secs_f64()
    );
}

/// The prompt encoder and decoder alone, at another width and a non-square grid, learn: the
/// loss's gradient reaches the image embeddings and every decoder parameter.
#[test]
fn standalone_prompt_encoder_and_decoder_are_differentiable() {
    let vs = tch::nn::VarStore::new(Device::Cpu);
    let root = vs.root();
    let pe_config = PromptEncoderConfig {
        hidden_size: 48,
        image_size: 320,
        mask_input_channels: 8,
        ..PromptEncoderConfig::default()
    };
    let dec_config = MaskDecoderConfig {
        hidden_size: 48,
        mlp_dim: 96,
        num_attention_heads: 4,
        iou_head_hidden_dim: 32,
        ..MaskDecoderConfig::default()
    };
    let pos = PositionalEmbedding::new(&root / "pe", 24, 1.0);
    let prompt_encoder = PromptEncoder::new(&root / "prompt_encoder", &pe_config)
        .expect("valid")
        .with_input_size(192, 320);
    let decoder = MaskDecoder::new(&root / "mask_decoder", &dec_config).expect("valid");
    let (gh, gw) = (12, 20);
    let image = Tensor::randn([2, 48, gh, gw], (Kind::Float, Device::Cpu)).set_requires_grad(true);
    let prompts = PromptTensors {
        points: Some(
            Tensor::from_slice(&[10.0f32, 20.0, 300.0, 100.0, 5.0, 5.0, 160.0, 96.0])
                .view([2, 1, 2, 2]),
        ),
        labels: Some(Tensor::from_slice(&[1i64, 0, 1, -1]).view([2, 1, 2])),
        boxes: None,
        masks: Some(Tensor::randn(
            [2, 1, 4 * gh, 4 * gw],
            (Kind::Float, Device::Cpu),
        )),
    };
    let emb = prompt_encoder
        .forward(&pos, &prompts, (gh, gw))
        .expect("prompt embeddings");
    assert_eq!(emb.dense.size(), [2, 48, gh, gw]);
    let out = decoder
        .forward(
            &image,
            &pos.image_wide(gh, gw),
            emb.sparse.as_ref(),
            &emb.dense,
            true,
        )
        .expect("decode");
    assert_eq!(out.masks.size(), [2, 1, 3, 4 * gh, 4 * gw]);
    assert_eq!(out.iou_scores.size(), [2, 1, 3]);
    let loss = out.masks.square().mean(Kind::Float) + out.iou_scores.square().mean(Kind::Float);
    loss.backward();
    let g = image.grad();
    assert!(
        g.defined() && g.abs().max().double_value(&[]) > 0.0,
        "no gradient to the image"
    );
    let dead: Vec<String> = vs
        .variables()
        .into_iter()
        .filter(|(_, v)| {
            let g = v.grad();
            !g.defined() || g.abs().max().double_value(&[]) == 0.0
        })
        .map(|(k, _)| k)
        .collect();
    // The multimask output drops mask token 0's hypernetwork, and no box means no corner
    // embeddings (2, 3).
    let expected_dead = |k: &str| {
        k.contains("output_hypernetworks_mlps.0.")
            || k.ends_with("point_embed.2.weight")
            || k.ends_with("point_embed.3.weight")
            || k.ends_with("no_mask_embed.weight")
    };
    let unexpected: Vec<&String> = dead.iter().filter(|k| !expected_dead(k)).collect();
    assert!(unexpected.is_empty(), "no gradient for {unexpected:?}");
    println!(
        "standalone: gradients reach the image and {} variables",
        vs.variables().len() - dead.len()
    );
}

#[test]
fn bad_inputs_are_errors() {
    let vs = tch::nn::VarStore::new(Device::Cpu);
    let config = Config {
        vision_config: sam::VisionConfig {
            hidden_size: 32,
            num_hidden_layers: 1,
            num_attention_heads: 2,
            image_size: 64,
            window_size: 2,
            global_attn_indexes: vec![],
            output_channels: 32,
            num_pos_feats: 16,
            ..sam::VisionConfig::default()
        },
        prompt_encoder_config: PromptEncoderConfig {
            hidden_size: 32,
            image_size: 64,
            ..PromptEncoderConfig::default()
        },
        mask_decoder_config: MaskDecoderConfig {
            hidden_size: 32,
            num_attention_heads: 2,
            ..MaskDecoderConfig::default()
        },
        ..Config::default()
    };
    let model = Sam::new(vs.root(), &config).expect("valid");
    let emb = model
        .image_embeddings(&Tensor::zeros([1, 3, 64, 64], (Kind::Float, Device::Cpu)))
        .expect("forward");
    assert_eq!(emb.size(), [1, 32, 4, 4]);
    for (why, pixels) in [
        (
            "not the input size",
            Tensor::zeros([1, 3, 64, 48], (Kind::Float, Device::Cpu)),
        ),
        (
            "bytes",
            Tensor::zeros([1, 3, 64, 64], (Kind::Uint8, Device::Cpu)),
        ),
    ] {
        match model.image_embeddings(&pixels) {
            Err(e @ VisionError::Shape { .. }) => println!("{why}: {e}"),
            other => panic!("{why}: expected a Shape error, got {other:?}"),
        }
    }
    let bad_prompts = [
        Prompt {
            points: vec![[1.0, 2.0]],
            labels: vec![],
            ..Prompt::default()
        },
        Prompt {
            mask_logits: Some(Tensor::zeros([32, 32], (Kind::Float, Device::Cpu))),
            ..Prompt::default()
        },
    ];
    for prompt in &bad_prompts {
        match model.decode(&emb, prompt, true) {
            Err(e @ VisionError::Shape { .. }) => println!("{e}"),
            other => panic!(
                "expected a Shape error, got {:?}",
                other.map(|d| d.iou_scores)
            ),
        }
    }
    let mismatched = Config {
        mask_decoder_config: MaskDecoderConfig::default(),
        ..config.clone()
    };
    assert!(matches!(
        Sam::new(tch::nn::VarStore::new(Device::Cpu).root(), &mismatched),
        Err(VisionError::Config { .. })
    ));
    let dir = tempfile::tempdir().expect("temp dir");
    match Sam::load(
        &dir.path().join("sam_vit_b.safetensors"),
        &Config::vit_b(),
        Device::Cpu,
    ) {
        Err(e @ VisionError::WeightsMissing { .. }) => println!("{e}"),
        other => panic!(
            "expected WeightsMissing, got {:?}",
            other.err().map(|e| e.to_string())
        ),
    }
}
