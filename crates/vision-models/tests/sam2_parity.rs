//! SAM 2 (image path) against transformers' Sam2Model / Sam2Processor
//! (tests/reference/sam2_reference.py) with every parameter random: a tiny config (a 4-stage Hiera
//! with pooled stage transitions, padded windows and a global block) through every kind of prompt,
//! single and batched, multimask on and off (with and without `dynamic_multimask_via_stability`),
//! and the full-size Hiera-T at 1024² on a real photograph through this crate's preprocessing,
//! prompts mapped from the photograph's pixels and masks postprocessed back to them.

mod support;
use support::{Diffs, prompt_of};

use std::path::{Path, PathBuf};
use std::time::Instant;

use gaze2act_vision_models::VisionError;
use gaze2act_vision_models::sam::{Prompt, PromptTensors};
use gaze2act_vision_models::sam2::{self, Config, ImageEmbeddings, Sam2};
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
        support::run_reference("sam2_reference.py", &args);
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

    fn out(&self, key: &str) -> &Tensor {
        self.outputs
            .get(key)
            .unwrap_or_else(|| panic!("reference output {key} missing"))
    }

    fn prompts(&self, case: &str) -> PromptTensors {
        support::case_prompts(&self.outputs, case)
    }

    fn image(&self, name: &str) -> ImageEmbeddings {
        ImageEmbeddings {
            embeddings: self
                .out(&format!("{name}.image_embeddings"))
                .shallow_clone(),
            high_res_features: [
                self.out(&format!("{name}.high_res_s0")).shallow_clone(),
                self.out(&format!("{name}.high_res_s1")).shallow_clone(),
            ],
        }
    }
}

/// The three outputs: multimask off (m0, dynamic per the model's config), on (m1).
const MODES: [(&str, bool); 2] = [("m0", false), ("m1", true)];

/// Compares a case's prompt embeddings, batched masks, IoUs and object scores and, for B = 1,
/// the single-prompt API's. `tag_off` is the reference's tag for multimask off ("m0" with
/// dynamic multimask, "m0s" without).
fn check_case(
    model: &Sam2,
    reference: &Reference,
    case: &str,
    image: &ImageEmbeddings,
    tag_off: &str,
) -> f64 {
    let mut diffs = Diffs::default();
    let prompts = reference.prompts(case);
    if let Some(dense) = reference.get(&format!("{case}.dense")) {
        let emb = model
            .prompt_embeddings(&prompts, image.grid())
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
        diffs.check("dense", &emb.dense, dense);
    }
    let single = image.batch_size() == 1;
    for (tag, m) in MODES {
        let tag = if m { tag } else { tag_off };
        let key = |what: &str| format!("{case}.{tag}.{what}");
        let out = model
            .decode_tensors(image, &prompts, m)
            .expect("decode_tensors");
        diffs.check(
            &format!("{tag} masks"),
            &out.masks,
            reference.out(&key("masks")),
        );
        diffs.check(
            &format!("{tag} iou"),
            &out.iou_scores,
            reference.out(&key("iou")),
        );
        diffs.check(
            &format!("{tag} obj"),
            &out.object_score_logits,
            reference.out(&key("obj")),
        );
        if single {
            let decoded = model
                .decode(image, &prompt_of(&prompts), m)
                .expect("decode");
            assert_eq!(decoded.masks_logits.size()[0], if m { 3 } else { 1 });
            diffs.check(
                "decode()",
                &decoded.masks_logits,
                &reference.out(&key("masks")).get(0).get(0),
            );
            diffs.check(
                "iou()",
                &decoded.iou_scores,
                &reference.out(&key("iou")).get(0).get(0),
            );
            diffs.check(
                "obj()",
                &decoded.object_score_logit,
                &reference.out(&key("obj")).get(0).get(0),
            );
        }
    }
    diffs.print(&format!("{case} ({tag_off})"));
    diffs.worst
}

#[test]
fn tiny_config_matches_every_prompt() {
    let start = Instant::now();
    let reference = Reference::run("tiny", None);
    let config = reference.config();
    let b = &config.vision_config.backbone_config;
    assert_eq!(b.blocks_per_stage, [1, 2, 3, 1]);
    assert_eq!(b.global_attention_blocks, [4]);
    assert!(config.mask_decoder_config.dynamic_multimask_via_stability);
    println!("tiny reference: {:.1} s", start.elapsed().as_secs_f64());
    let weights = reference.path("weights.safetensors");
    let model = Sam2::load(&weights, &config, Device::Cpu).expect("loads");
    let mut static_config = config.clone();
    static_config
        .mask_decoder_config
        .dynamic_multimask_via_stability = false;
    let static_model = Sam2::load(&weights, &static_config, Device::Cpu).expect("loads");

    let pixels = reference.out("noise.pixels");
    let ours = model.image_embeddings(pixels).expect("image embeddings");
    let mut diffs = Diffs::default();
    let mut worst = diffs.check(
        "image embeddings",
        &ours.embeddings,
        reference.out("noise.image_embeddings"),
    );
    worst = worst.max(diffs.check(
        "high-res s0",
        &ours.high_res_features[0],
        reference.out("noise.high_res_s0"),
    ));
    worst = worst.max(diffs.check(
        "high-res s1",
        &ours.high_res_features[1],
        reference.out("noise.high_res_s1"),
    ));
    diffs.print(&format!("tiny {:?}", pixels.size()));

    let theirs = reference.image("noise");
    let first = theirs.image(0);
    for case in [
        "points",
        "box",
        "points_box",
        "mask",
        "mask_resized",
        "none",
        "corners",
    ] {
        worst = worst.max(check_case(&model, &reference, case, &first, "m0"));
        worst = worst.max(check_case(&static_model, &reference, case, &first, "m0s"));
    }
    worst = worst.max(check_case(&model, &reference, "batched", &theirs, "m0"));
    worst = worst.max(check_case(
        &static_model,
        &reference,
        "batched",
        &theirs,
        "m0s",
    ));
    // End to end on our own embeddings.
    let out = model
        .decode_tensors(&ours, &reference.prompts("batched"), true)
        .expect("decode");
    let mut diffs = Diffs::default();
    worst = worst.max(diffs.check("masks", &out.masks, reference.out("batched.m1.masks")));
    diffs.print("batched, end to end");
    println!(
        "tiny: max abs diff {worst:.3e}; {:.1} s",
        start.elapsed().as_secs_f64()
    );

    // A checkpoint with a key of the image path the config has no place for is refused; video
    // keys are ignored.
    let mut tensors = support::read_tensors(&weights);
    let extra = Tensor::zeros([3], (Kind::Float, Device::Cpu));
    tensors.insert(
        "memory_attention.layers.0.foo".into(),
        extra.shallow_clone(),
    );
    let video = reference.path("weights_video.safetensors");
    let named: Vec<(&str, &Tensor)> = tensors.iter().map(|(k, v)| (k.as_str(), v)).collect();
    Tensor::write_safetensors(&named, &video).expect("writes");
    Sam2::load(&video, &config, Device::Cpu).expect("video keys are ignored");
    tensors.insert("mask_decoder.extra.weight".into(), extra);
    let bad = reference.path("weights_bad.safetensors");
    let named: Vec<(&str, &Tensor)> = tensors.iter().map(|(k, v)| (k.as_str(), v)).collect();
    Tensor::write_safetensors(&named, &bad).expect("writes");
    match Sam2::load(&bad, &config, Device::Cpu) {
        Err(e @ VisionError::WeightsMismatch { .. }) => println!("{e}"),
        other => panic!(
            "expected WeightsMismatch, got {:?}",
            other.err().map(|e| e.to_string())
        ),
    }
}

#[test]
fn hiera_tiny_matches_on_a_real_photograph() {
    let start = Instant::now();
    // An Aria RGB frame, cropped non-square so that SAM 2's aspect-ignoring resize, the per-axis
    // prompt mapping and the postprocessing to the original size all matter.
    let photo = support::real_images()
        .into_iter()
        .next()
        .expect("a real image");
    let image = image::open(&photo).expect("real image opens").to_rgb8();
    let (fw, fh) = image.dimensions();
    let crop_h = fh * 1000 / 1408;
    let image = image::imageops::crop_imm(&image, 0, (fh - crop_h) / 2, fw, crop_h).to_image();
    let pre = sam2::preprocess(&image, 1024, Device::Cpu);
    let (h, w) = pre.original_size;
    assert_ne!(h, w);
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
    Tensor::write_safetensors(
        &[
            ("real.pixels", &pre.pixels),
            ("real.rgb", &rgb),
            (
                "real.points_orig",
                &Tensor::from_slice(&flat_points).view([2, 2]),
            ),
            ("real.labels", &Tensor::from_slice(&labels)),
            ("real.box_orig", &Tensor::from_slice(&box32)),
        ],
        &extra,
    )
    .expect("writes inputs");

    let reference = Reference::run("hiera_tiny", Some(&extra));
    println!(
        "hiera_tiny reference ({}, {w}×{h}): {:.1} s",
        photo.display(),
        start.elapsed().as_secs_f64()
    );
    let config = reference.config();
    assert_eq!(
        config,
        Config::hiera_tiny(),
        "transformers' Sam2Config() equals Config::hiera_tiny()"
    );

    let t = Instant::now();
    let model =
        Sam2::load(&reference.path("weights.safetensors"), &config, Device::Cpu).expect("loads");
    let ours = model
        .image_embeddings(&pre.pixels)
        .expect("image embeddings");
    println!(
        "hiera_tiny image encoder (ours): {:.1} s",
        t.elapsed().as_secs_f64()
    );
    assert_eq!(ours.embeddings.size(), [1, 256, 64, 64]);
    assert_eq!(ours.high_res_features[0].size(), [1, 32, 256, 256]);
    assert_eq!(ours.high_res_features[1].size(), [1, 64, 128, 128]);
    let mut diffs = Diffs::default();
    let mut worst = diffs.check(
        "image embeddings",
        &ours.embeddings,
        reference.out("real.image_embeddings"),
    );
    worst = worst.max(diffs.check(
        "high-res s0",
        &ours.high_res_features[0],
        reference.out("real.high_res_s0"),
    ));
    worst = worst.max(diffs.check(
        "high-res s1",
        &ours.high_res_features[1],
        reference.out("real.high_res_s1"),
    ));
    let hf_pixels = reference.out("real.hf_pixels");
    let pixel_gap = support::max_abs_diff(&pre.pixels, hf_pixels);
    let mean_gap = (&pre.pixels - hf_pixels)
        .abs()
        .mean(Kind::Float)
        .double_value(&[]);
    diffs.print("hiera_tiny real");
    println!(
        "preprocessing vs Sam2Processor (not asserted: the resize filters differ): max {pixel_gap:.3}, mean {mean_gap:.4} (normalised units)"
    );

    let points: Vec<[f64; 2]> = points_orig.iter().map(|&p| pre.to_input_frame(p)).collect();
    let bbox = pre.box_to_input_frame(box_orig);
    let flat: Vec<f32> = points.iter().flatten().map(|&v| v as f32).collect();
    diffs.check(
        "mapped points",
        &Tensor::from_slice(&flat).view([1, 1, 2, 2]),
        reference.out("real.points"),
    );
    let b32: Vec<f32> = bbox.iter().map(|&v| v as f32).collect();
    diffs.check(
        "mapped box",
        &Tensor::from_slice(&b32).view([1, 1, 4]),
        reference.out("real.boxes"),
    );
    diffs.print("hiera_tiny prompts");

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
        let emb = model
            .prompt_embeddings(&prompt.to_tensors(Device::Cpu).expect("tensors"), (64, 64))
            .expect("prompt embeddings");
        worst = worst.max(diffs.check(
            "sparse",
            &emb.sparse.expect("sparse"),
            reference.out(&format!("{case}.sparse")),
        ));
        worst =
            worst.max(diffs.check("dense", &emb.dense, reference.out(&format!("{case}.dense"))));
        for (tag, m) in MODES {
            let key = |what: &str| format!("{case}.{tag}.{what}");
            let decoded = model.decode(&ours, &prompt, m).expect("decode");
            worst = worst.max(diffs.check(
                &format!("{tag} masks"),
                &decoded.masks_logits,
                &reference.out(&key("masks")).get(0).get(0),
            ));
            worst = worst.max(diffs.check(
                &format!("{tag} iou"),
                &decoded.iou_scores,
                &reference.out(&key("iou")).get(0).get(0),
            ));
            worst = worst.max(diffs.check(
                &format!("{tag} obj"),
                &decoded.object_score_logit,
                &reference.out(&key("obj")).get(0).get(0),
            ));
            let post = sam2::postprocess_masks(&decoded.masks_logits, &pre).expect("postprocess");
            assert_eq!(post.size()[1..], [h as i64, w as i64]);
            worst = worst.max(diffs.check(
                &format!("{tag} post-processed"),
                &post,
                &reference.out(&key("post")).get(0),
            ));
        }
        diffs.print(case);
    }
    println!(
        "hiera_tiny: max abs diff {worst:.3e}; {:.1} s",
        start.elapsed().as_secs_f64()
    );
}

#[test]
fn bad_inputs_are_errors() {
    let config = Config::hiera_tiny();
    let mut global_pool = config.clone();
    global_pool
        .vision_config
        .backbone_config
        .global_attention_blocks = vec![1];
    assert!(matches!(
        Sam2::new(tch::nn::VarStore::new(Device::Cpu).root(), &global_pool),
        Err(VisionError::Config { .. })
    ));
    let mut widths = config.clone();
    widths.mask_decoder_config.hidden_size = 128;
    assert!(matches!(
        Sam2::new(tch::nn::VarStore::new(Device::Cpu).root(), &widths),
        Err(VisionError::Config { .. })
    ));
    let dir = tempfile::tempdir().expect("temp dir");
    match Sam2::load(&dir.path().join("sam2.safetensors"), &config, Device::Cpu) {
        Err(e @ VisionError::WeightsMissing { .. }) => println!("{e}"),
        other => panic!(
            "expected WeightsMissing, got {:?}",
            other.err().map(|e| e.to_string())
        ),
    }
    let model = Sam2::new(tch::nn::VarStore::new(Device::Cpu).root(), &config).expect("valid");
    match model.image_embeddings(&Tensor::zeros([1, 3, 512, 512], (Kind::Float, Device::Cpu))) {
        Err(e @ VisionError::Shape { .. }) => println!("{e}"),
        other => panic!("expected a Shape error, got {:?}", other.map(|e| e.grid())),
    }
    let image = ImageEmbeddings {
        embeddings: Tensor::zeros([1, 256, 64, 64], (Kind::Float, Device::Cpu)),
        high_res_features: [
            Tensor::zeros([1, 32, 256, 256], (Kind::Float, Device::Cpu)),
            Tensor::zeros([1, 64, 128, 128], (Kind::Float, Device::Cpu)),
        ],
    };
    for prompt in [
        Prompt {
            points: vec![[1.0, 2.0]],
            labels: vec![],
            ..Prompt::default()
        },
        Prompt {
            points: vec![[1.0, 2.0]],
            labels: vec![7],
            ..Prompt::default()
        },
    ] {
        match model.decode(&image, &prompt, true) {
            Err(e @ VisionError::Shape { .. }) => println!("{e}"),
            other => panic!(
                "expected a Shape error, got {:?}",
                other.map(|d| d.iou_scores)
            ),
        }
    }
}
