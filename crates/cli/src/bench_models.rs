//! `gaze2act bench models`: median time per image of each vision model (crates/vision-models)
//! on a real photograph resized to the asked size, at each asked thread count, on the CPU and,
//! where libtorch sees one, on CUDA. One JSON line per (model, device, threads) on stdout.
//!
//! XFeat, ALIKED and the two LightGlues run the wheels' converted weights; DINOv3 runs with
//! random weights of the named architecture (its weights are the user's; the time of a
//! forward pass does not depend on their values).

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Args;
use gaze2act_vision_models::image::rgb_to_tensor;
use gaze2act_vision_models::lightglue::{self, KeypointSet, LightGlue};
use gaze2act_vision_models::{VisionError, aliked, dinov3, xfeat};
use tch::{Device, Tensor};

use crate::bench_timing::{StageTiming, time_stage_warm};

#[derive(Args)]
pub struct ModelsBenchArgs {
    /// Image the models run on (default: the Middlebury left view set up by scripts/setup.sh).
    #[arg(long)]
    image: Option<PathBuf>,
    /// Size it is resized to, WxH (DINOv3 takes it rounded to multiples of 16).
    #[arg(long, default_value = "640x480")]
    size: String,
    /// Comma-separated intra-op thread counts to measure.
    #[arg(long, default_value = "1,2", value_delimiter = ',')]
    threads: Vec<i32>,
    #[arg(long, default_value_t = 10)]
    iters: usize,
    /// Keypoints kept per image for the matchers.
    #[arg(long, default_value_t = 2048)]
    top_k: usize,
    /// Which models: xfeat, lighterglue, aliked, lightglue-aliked, dinov3 (comma-separated).
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "xfeat,lighterglue,aliked,lightglue-aliked,dinov3"
    )]
    models: Vec<String>,
    /// DINOv3 architecture: vits16, vitsplus16, vitb16 or vitl16.
    #[arg(long, default_value = "vits16")]
    dinov3: String,
    /// Also CUDA (when libtorch sees a GPU).
    #[arg(long, default_value_t = true, action = clap::ArgAction::Set)]
    cuda: bool,
}

const MODELS: [&str; 5] = [
    "xfeat",
    "lighterglue",
    "aliked",
    "lightglue-aliked",
    "dinov3",
];

fn default_image() -> PathBuf {
    std::env::var_os("GAZE2ACT_DEPS")
        .map(PathBuf::from)
        .unwrap_or_else(|| gaze2act_vision_models::weights::weights_dir().join(".."))
        .join("fixtures/middlebury/motorcycle_left.png")
}

fn dino_config(name: &str) -> Result<dinov3::Config> {
    Ok(match name {
        "vits16" => dinov3::Config::vits16(),
        "vitsplus16" => dinov3::Config::vitsplus16(),
        "vitb16" => dinov3::Config::vitb16(),
        "vitl16" => dinov3::Config::vitl16(),
        other => anyhow::bail!("--dinov3 {other}: use vits16, vitsplus16, vitb16 or vitl16"),
    })
}

/// The image's keypoints paired with themselves, shifted and scaled a little (a near view).
struct MatchInput {
    keypoints: Tensor,
    shifted: Tensor,
    descriptors: Tensor,
    image_size: (i64, i64),
}

impl MatchInput {
    fn new(keypoints: Tensor, descriptors: Tensor, image_size: (i64, i64)) -> Self {
        let shifted = &keypoints * 0.97 + 4.0;
        Self {
            keypoints,
            shifted,
            descriptors,
            image_size,
        }
    }

    fn sets(&self) -> (KeypointSet<'_>, KeypointSet<'_>) {
        (
            KeypointSet {
                keypoints: &self.keypoints,
                descriptors: &self.descriptors,
                image_size: self.image_size,
            },
            KeypointSet {
                keypoints: &self.shifted,
                descriptors: &self.descriptors,
                image_size: self.image_size,
            },
        )
    }
}

pub fn run(args: ModelsBenchArgs) -> Result<()> {
    let (w, h) = crate::bench_render::parse_size(&args.size).map_err(anyhow::Error::msg)?;
    if let Some(m) = args.models.iter().find(|m| !MODELS.contains(&m.as_str())) {
        anyhow::bail!("--models {m}: use {}", MODELS.join(", "));
    }
    let wants = |m: &str| args.models.iter().any(|x| x == m);
    let dino_arch = dino_config(&args.dinov3)?;
    let path = args.image.clone().unwrap_or_else(default_image);
    let image = image::open(&path)
        .with_context(|| {
            format!(
                "reading {} (run scripts/setup.sh for the default)",
                path.display()
            )
        })?
        .to_rgb8();
    let image = image::imageops::resize(&image, w, h, image::imageops::FilterType::Triangle);
    let dino_image = dinov3::resize_to_patch_multiple(&image, dino_arch.patch_size as u32, None);
    let mut devices = vec![Device::Cpu];
    if args.cuda && tch::Cuda::is_available() {
        devices.push(Device::Cuda(0));
    }
    eprintln!(
        "models on {} ({w}×{h}), {}",
        path.display(),
        crate::bench_cmd::machine()
    );
    for device in devices {
        let thread_counts = if device == Device::Cpu {
            args.threads.clone()
        } else {
            vec![tch::get_num_threads()]
        };
        let input = rgb_to_tensor(&image, device);
        let xfeat_model = xfeat::XFeat::load(
            &xfeat::Config {
                top_k: args.top_k,
                ..Default::default()
            },
            device,
        )?;
        let aliked_model = aliked::Aliked::load(
            &aliked::Config {
                max_num_keypoints: args.top_k as i64,
                ..aliked::Config::aliked_n16rot()
            },
            device,
        )?;
        let lighterglue = LightGlue::load(&lightglue::Config::lighterglue_xfeat(), device)?;
        let aliked_glue = LightGlue::load(&lightglue::Config::aliked(), device)?;
        let x = xfeat_model.detect_and_compute(&input)?;
        let xfeat_pair = MatchInput::new(x.keypoints, x.descriptors, x.image_size);
        let a = aliked_model.extract(&input)?;
        let aliked_pair = MatchInput::new(a.keypoints, a.descriptors, a.image_size);
        eprintln!(
            "keypoints per image: xfeat {}, aliked-n16rot {}",
            xfeat_pair.keypoints.size()[0],
            aliked_pair.keypoints.size()[0]
        );
        let dino_vs = tch::nn::VarStore::new(device);
        let dino = dinov3::DinoV3::new(dino_vs.root(), &dino_arch)?;
        let dino_pixels = dinov3::preprocess(&dino_image, device);
        let last = dino_arch.num_hidden_layers;
        let dino_layers: Vec<usize> = (last.saturating_sub(4)..=last).collect();

        for threads in thread_counts {
            tch::set_num_threads(threads);
            let tag = |model: &str| format!("{model}/{}/{}t", device_name(device), threads);
            let bench =
                |name: &str, f: &mut dyn FnMut() -> Result<(), VisionError>| -> Result<()> {
                    let mut failure = None;
                    let timing = time_stage_warm(&tag(name), (w, h), args.iters, 2, || {
                        if let Err(e) = f() {
                            failure = Some(e);
                        }
                        if device != Device::Cpu {
                            tch::Cuda::synchronize(0);
                        }
                    });
                    report(&timing, failure)
                };
            if wants("xfeat") {
                bench("xfeat", &mut || {
                    xfeat_model.detect_and_compute(&input).map(drop)
                })?;
            }
            if wants("lighterglue") {
                let (s0, s1) = xfeat_pair.sets();
                bench("lighterglue", &mut || {
                    lighterglue.forward(&s0, &s1).map(drop)
                })?;
            }
            if wants("aliked") {
                bench("aliked-n16rot", &mut || {
                    aliked_model.extract(&input).map(drop)
                })?;
            }
            if wants("lightglue-aliked") {
                let (s0, s1) = aliked_pair.sets();
                bench("lightglue-aliked", &mut || {
                    aliked_glue.forward(&s0, &s1).map(drop)
                })?;
            }
            if wants("dinov3") {
                let name = format!("dinov3-{}", args.dinov3);
                bench(&name, &mut || {
                    dino.dense_features(&dino_pixels, &dino_layers).map(drop)
                })?;
            }
        }
    }
    Ok(())
}

fn device_name(device: Device) -> &'static str {
    if device == Device::Cpu { "cpu" } else { "cuda" }
}

fn report(timing: &StageTiming, failure: Option<VisionError>) -> Result<()> {
    if let Some(e) = failure {
        return Err(e.into());
    }
    println!("{}", timing.json_line());
    Ok(())
}
