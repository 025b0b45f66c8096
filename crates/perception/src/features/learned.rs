//! Learned dense features φ (crates/vision-models): DINOv3's patch tokens, the paper's backend,
//! wherever the user has its weights; XFeat's 64-d descriptor map, whose weights ship with the
//! project's setup. Both fill the same [`FeatureMap`] as the handcrafted backend.

use std::path::PathBuf;
use std::sync::Mutex;

use gaze2act_vision_models::{DeviceChoice, dinov3, xfeat};
use image::RgbImage;
use serde::{Deserialize, Serialize};
use tch::{Device, Kind, Tensor};

use super::{FeatureExtractor, FeatureMap};
use crate::PerceptionError;

/// Which DINOv3 ViT the weights are (`features: {backend: dinov3, model: …}`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum DinoModel {
    Vits16,
    Vitsplus16,
    Vitb16,
    Vitl16,
}

impl DinoModel {
    fn config(self) -> dinov3::Config {
        match self {
            Self::Vits16 => dinov3::Config::vits16(),
            Self::Vitsplus16 => dinov3::Config::vitsplus16(),
            Self::Vitb16 => dinov3::Config::vitb16(),
            Self::Vitl16 => dinov3::Config::vitl16(),
        }
    }
}

/// `features: {backend: dinov3, weights: …}`. `weights` is required (DINOv3's licence keeps its
/// weights off PyPI: download them from the Hub or Meta and convert to safetensors).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Dinov3FeaturesConfig {
    /// Safetensors checkpoint (Hub, transformers-5 or Meta key names); relative paths are under
    /// the weights folder (`$GAZE2ACT_DEPS/weights`).
    pub weights: PathBuf,
    /// The architecture. Default `vitl16` (the paper's ViT-L/16).
    #[serde(default = "default_dino_model")]
    pub model: DinoModel,
    /// A Hub `config.json` instead of `model` (for other sizes).
    #[serde(default)]
    pub config_json: Option<PathBuf>,
    /// Hidden states averaged into φ after per-token L2 normalisation (0 = the embeddings).
    /// Default: the last five, as in the paper.
    #[serde(default)]
    pub layers: Option<Vec<usize>>,
    /// Images are resized so that the longer side is about this (a multiple of 16). Default 448.
    #[serde(default = "default_dino_side")]
    pub max_side: u32,
    #[serde(default)]
    pub device: DeviceChoice,
}

fn default_dino_model() -> DinoModel {
    DinoModel::Vitl16
}

fn default_dino_side() -> u32 {
    448
}

/// `features: {backend: xfeat}`: XFeat's dense descriptors at 1/8 resolution.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct XfeatFeaturesConfig {
    /// Safetensors file; default the converted wheel weights (`xfeat.safetensors`).
    pub weights: Option<PathBuf>,
    /// Images with a longer side are downscaled to it first. Default 640.
    pub max_side: u32,
    pub device: DeviceChoice,
}

impl Default for XfeatFeaturesConfig {
    fn default() -> Self {
        Self {
            weights: None,
            max_side: 640,
            device: DeviceChoice::Cpu,
        }
    }
}

/// DINOv3 patch features.
pub struct Dinov3Features {
    // tch modules are Send but not Sync; extraction is serialised.
    model: Mutex<dinov3::DinoV3>,
    layers: Vec<usize>,
    max_side: u32,
    patch: u32,
    device: Device,
}

impl Dinov3Features {
    pub fn new(config: &Dinov3FeaturesConfig) -> Result<Self, PerceptionError> {
        let name = "dinov3";
        let device = config
            .device
            .device()
            .map_err(|e| PerceptionError::backend(name, e))?;
        let arch = match &config.config_json {
            Some(path) => {
                dinov3::Config::from_json_file(&gaze2act_vision_models::weights::resolve(path))
                    .map_err(|e| PerceptionError::backend(name, e))?
            }
            None => config.model.config(),
        };
        let depth = arch.num_hidden_layers;
        let layers = config
            .layers
            .clone()
            .unwrap_or_else(|| (depth.saturating_sub(4)..=depth).collect());
        if layers.is_empty() || layers.iter().any(|&l| l > depth) {
            return Err(PerceptionError::Config(format!(
                "features.layers = {layers:?}: need 1 or more hidden-state indices in 0..={depth}"
            )));
        }
        let patch = arch.patch_size as u32;
        if config.max_side < patch {
            return Err(PerceptionError::Config(format!(
                "features.max_side = {} must be at least one patch ({patch} px)",
                config.max_side
            )));
        }
        let path = gaze2act_vision_models::weights::resolve(&config.weights);
        let model = dinov3::DinoV3::load(&path, &arch, device)
            .map_err(|e| PerceptionError::backend(name, e))?;
        Ok(Self {
            model: Mutex::new(model),
            layers,
            max_side: config.max_side,
            patch,
            device,
        })
    }
}

impl FeatureExtractor for Dinov3Features {
    fn name(&self) -> &str {
        "dinov3"
    }

    fn patch_px(&self) -> u32 {
        self.patch
    }

    fn extract(&self, images: &[&RgbImage]) -> Result<Vec<FeatureMap>, PerceptionError> {
        let model = self.model.lock().unwrap_or_else(|p| p.into_inner());
        images
            .iter()
            .map(|image| {
                non_empty(image)?;
                let (w, h) = image.dimensions();
                let side = self.max_side.min(w.max(h).max(self.patch));
                let input = dinov3::resize_to_patch_multiple(image, self.patch, Some(side));
                let pixels = dinov3::preprocess(&input, self.device);
                let dense = model
                    .dense_features(&pixels, &self.layers)
                    .map_err(|e| PerceptionError::backend("dinov3", e))?;
                Ok(to_map(&dense, (w, h)))
            })
            .collect()
    }
}

/// XFeat's dense descriptors.
pub struct XfeatFeatures {
    model: Mutex<xfeat::XFeat>,
    max_side: u32,
    device: Device,
}

impl XfeatFeatures {
    pub fn new(config: &XfeatFeaturesConfig) -> Result<Self, PerceptionError> {
        let name = "xfeat";
        let device = config
            .device
            .device()
            .map_err(|e| PerceptionError::backend(name, e))?;
        if config.max_side < 32 {
            return Err(PerceptionError::Config(format!(
                "features.max_side = {} must be at least 32",
                config.max_side
            )));
        }
        let mut c = xfeat::Config::default();
        if let Some(w) = &config.weights {
            c.weights = w.clone();
        }
        let model =
            xfeat::XFeat::load(&c, device).map_err(|e| PerceptionError::backend(name, e))?;
        Ok(Self {
            model: Mutex::new(model),
            max_side: config.max_side,
            device,
        })
    }
}

impl FeatureExtractor for XfeatFeatures {
    fn name(&self) -> &str {
        "xfeat"
    }

    fn patch_px(&self) -> u32 {
        8
    }

    fn extract(&self, images: &[&RgbImage]) -> Result<Vec<FeatureMap>, PerceptionError> {
        let model = self.model.lock().unwrap_or_else(|p| p.into_inner());
        images
            .iter()
            .map(|image| {
                non_empty(image)?;
                let (w, h) = image.dimensions();
                // Sides rounded to multiples of 32 (the network's stride), after the downscale.
                let scale = (f64::from(self.max_side) / f64::from(w.max(h))).min(1.0);
                let round = |s: u32| (((f64::from(s) * scale / 32.0).round() as u32).max(1)) * 32;
                let (sw, sh) = (round(w), round(h));
                let input = if (sw, sh) == (w, h) {
                    (*image).clone()
                } else {
                    crate::resample::resize_rgb(image, sw, sh)
                };
                let tensor = gaze2act_vision_models::image::rgb_to_tensor(&input, self.device);
                let out = tch::no_grad(|| model.forward(&tensor))
                    .map_err(|e| PerceptionError::backend("xfeat", e))?;
                let feats = out.feats.to_kind(Kind::Float);
                let norm = feats
                    .norm_scalaropt_dim(2.0, [1i64].as_slice(), true)
                    .clamp_min(1e-12);
                Ok(to_map(&(feats / norm), (w, h)))
            })
            .collect()
    }
}

fn non_empty(image: &RgbImage) -> Result<(), PerceptionError> {
    if image.width() < 16 || image.height() < 16 {
        return Err(PerceptionError::EmptyImage {
            what: "feature input (needs at least 16×16)",
            width: image.width(),
            height: image.height(),
        });
    }
    Ok(())
}

/// `[1, C, gh, gw]` → a map over the original `(w, h)` image: each cell covers `w/gw × h/gh`
/// pixels of it.
fn to_map(dense: &Tensor, (w, h): (u32, u32)) -> FeatureMap {
    let size = dense.size();
    let (dim, gh, gw) = (size[1] as usize, size[2] as usize, size[3] as usize);
    let hwc = dense
        .squeeze_dim(0)
        .permute([1, 2, 0])
        .contiguous()
        .to_kind(Kind::Float)
        .to_device(Device::Cpu)
        .flatten(0, -1);
    FeatureMap {
        grid_w: gw,
        grid_h: gh,
        dim,
        cell_px: (w as f32 / gw as f32, h as f32 / gh as f32),
        origin: (0.0, 0.0),
        data: Vec::<f32>::try_from(hwc).unwrap_or_default(),
    }
}
