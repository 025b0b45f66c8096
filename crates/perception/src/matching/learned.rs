//! Learned sparse matchers: a keypoint detector/descriptor and the LightGlue trained on it
//! (crates/vision-models). XFeat + LighterGlue is the light one; ALIKED + LightGlue the full size.

use std::path::PathBuf;
use std::sync::Mutex;

use gaze2act_messages::PixelPoint;
use gaze2act_vision_models::lightglue::{self, KeypointSet, LightGlue};
use gaze2act_vision_models::{DeviceChoice, aliked, xfeat};
use image::RgbImage;
use serde::{Deserialize, Serialize};
use tch::{Device, Kind, Tensor};

use super::{Correspondence, Detail, Matcher, PreparedImage};
use crate::PerceptionError;

/// Settings of a learned matcher (`matcher: {backend: xfeat, …}`). Every key has a default.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LearnedMatcherConfig {
    /// Keypoints kept per image (the strongest). LightGlue's cost grows with the square of the
    /// count (XFeat's LighterGlue: ~0.4 s for 1024 a side on one 2-core-VM thread). Default 512.
    pub max_keypoints: usize,
    /// Images with a longer side are downscaled to it before detection (keypoints are reported
    /// in the full image's pixels). Default 640.
    pub max_side_px: u32,
    /// Matches under this LightGlue probability are dropped. Default 0.2.
    pub min_confidence: f32,
    /// Detector weights (safetensors; relative paths are under the weights folder,
    /// `$GAZE2ACT_DEPS/weights`). Default: the backend's converted wheel weights.
    pub detector_weights: Option<PathBuf>,
    /// LightGlue weights, likewise.
    pub matcher_weights: Option<PathBuf>,
    /// LightGlue's early exit (`depth_confidence`) and point pruning (`width_confidence`);
    /// `-1` disables. Default: the reference's values for the backend.
    pub depth_confidence: Option<f64>,
    pub width_confidence: Option<f64>,
    /// `cpu`, `cuda` or `auto`. Default cpu.
    pub device: DeviceChoice,
}

impl Default for LearnedMatcherConfig {
    fn default() -> Self {
        Self {
            max_keypoints: 512,
            max_side_px: 640,
            min_confidence: 0.2,
            detector_weights: None,
            matcher_weights: None,
            depth_confidence: None,
            width_confidence: None,
            device: DeviceChoice::Cpu,
        }
    }
}

enum Detector {
    XFeat(Box<xfeat::XFeat>),
    Aliked(Box<aliked::Aliked>),
}

/// Keypoints (full-image pixels, pixel centres at integers) and descriptors of one image, on
/// the host: a prepared frame may be shared between threads, which tensors may not.
struct Keypoints {
    /// `[N·2]` (x, y) pairs.
    keypoints: Vec<f32>,
    /// `[N·dim]` rows.
    descriptors: Vec<f32>,
    dim: i64,
    image_size: (i64, i64),
}

impl Keypoints {
    fn count(&self) -> i64 {
        self.keypoints.len() as i64 / 2
    }

    fn tensors(&self, device: Device) -> (Tensor, Tensor) {
        let n = self.count();
        (
            Tensor::from_slice(&self.keypoints)
                .view([n, 2])
                .to_device(device),
            Tensor::from_slice(&self.descriptors)
                .view([n, self.dim])
                .to_device(device),
        )
    }
}

/// Keypoint `i` in the project's pixel convention (centres at half-integers).
fn point(k: &Keypoints, i: i64) -> PixelPoint {
    let i = i as usize;
    PixelPoint {
        u: k.keypoints[2 * i] + 0.5,
        v: k.keypoints[2 * i + 1] + 0.5,
    }
}

fn host_floats(t: &Tensor) -> Vec<f32> {
    Vec::<f32>::try_from(t.to_kind(Kind::Float).to_device(Device::Cpu).flatten(0, -1))
        .unwrap_or_default()
}

/// A detector and its LightGlue.
pub struct LearnedMatcher {
    name: &'static str,
    // tch modules are Send but not Sync; one grounding at a time uses them.
    detector: Mutex<Detector>,
    glue: Mutex<LightGlue>,
    config: LearnedMatcherConfig,
    device: Device,
}

impl LearnedMatcher {
    pub fn xfeat(config: &LearnedMatcherConfig) -> Result<Self, PerceptionError> {
        let name = "xfeat";
        let device = config
            .device
            .device()
            .map_err(|e| PerceptionError::backend(name, e))?;
        let mut detector = xfeat::Config {
            top_k: config.max_keypoints,
            ..Default::default()
        };
        if let Some(w) = &config.detector_weights {
            detector.weights = w.clone();
        }
        let detector =
            xfeat::XFeat::load(&detector, device).map_err(|e| PerceptionError::backend(name, e))?;
        Self::with(
            name,
            Detector::XFeat(Box::new(detector)),
            lightglue::Config::lighterglue_xfeat(),
            config,
            device,
        )
    }

    pub fn aliked(config: &LearnedMatcherConfig) -> Result<Self, PerceptionError> {
        let name = "lightglue-aliked";
        let device = config
            .device
            .device()
            .map_err(|e| PerceptionError::backend(name, e))?;
        // The rotation-robust variant: views across the table are turned by up to 180°.
        let mut detector = aliked::Config::aliked_n16rot();
        detector.max_num_keypoints = config.max_keypoints as i64;
        // `max_side_px` does the resizing, as for every backend.
        detector.resize = None;
        if let Some(w) = &config.detector_weights {
            detector.weights = Some(w.clone());
        }
        let detector = aliked::Aliked::load(&detector, device)
            .map_err(|e| PerceptionError::backend(name, e))?;
        Self::with(
            name,
            Detector::Aliked(Box::new(detector)),
            lightglue::Config::aliked(),
            config,
            device,
        )
    }

    fn with(
        name: &'static str,
        detector: Detector,
        mut glue: lightglue::Config,
        config: &LearnedMatcherConfig,
        device: Device,
    ) -> Result<Self, PerceptionError> {
        if let Some(w) = &config.matcher_weights {
            glue.weights = w.clone();
        }
        if let Some(d) = config.depth_confidence {
            glue.depth_confidence = d;
        }
        if let Some(w) = config.width_confidence {
            glue.width_confidence = w;
        }
        glue.filter_threshold = f64::from(config.min_confidence);
        if config.max_keypoints == 0 || config.max_side_px < 64 {
            return Err(PerceptionError::Config(format!(
                "matcher {name}: max_keypoints must be ≥ 1 and max_side_px ≥ 64"
            )));
        }
        let glue = LightGlue::load(&glue, device).map_err(|e| PerceptionError::backend(name, e))?;
        Ok(Self {
            name,
            detector: Mutex::new(detector),
            glue: Mutex::new(glue),
            config: config.clone(),
            device,
        })
    }

    /// Keypoints of `image` detected at a long side of at most `max_side`, the `keep`
    /// strongest.
    fn detect(
        &self,
        image: &RgbImage,
        max_side: u32,
        keep: usize,
    ) -> Result<Keypoints, PerceptionError> {
        let (w, h) = image.dimensions();
        let long = w.max(h);
        let scale = if long > max_side {
            f64::from(max_side) / f64::from(long)
        } else {
            1.0
        };
        let resized;
        let input = if scale < 1.0 {
            let (sw, sh) = (
                ((f64::from(w) * scale).round() as u32).max(32),
                ((f64::from(h) * scale).round() as u32).max(32),
            );
            resized = crate::resample::resize_rgb(image, sw, sh);
            &resized
        } else {
            image
        };
        let tensor = gaze2act_vision_models::image::rgb_to_tensor(input, self.device);
        let detector = self.detector.lock().unwrap_or_else(|p| p.into_inner());
        let gaze2act_vision_models::keypoints::Features {
            keypoints,
            scores,
            descriptors,
            ..
        } = match &*detector {
            Detector::XFeat(x) => x.detect_and_compute(&tensor),
            Detector::Aliked(a) => a.extract(&tensor),
        }
        .map_err(|e| PerceptionError::backend(self.name, e))?;
        drop(detector);
        // Strongest first, so that any prefix is the strongest of its size.
        let n = scores.size()[0];
        let order = scores.argsort(0, true).narrow(0, 0, n.min(keep as i64));
        let (keypoints, descriptors) = (
            keypoints.index_select(0, &order),
            descriptors.index_select(0, &order),
        );
        // Back to the full image's pixels (pixel-centre convention: (x + ½)/s − ½).
        let (sx, sy) = (
            f64::from(w) / f64::from(input.width()),
            f64::from(h) / f64::from(input.height()),
        );
        let factor = Tensor::from_slice(&[sx as f32, sy as f32]).to_device(self.device);
        let keypoints = ((keypoints + 0.5) * factor - 0.5)
            .clamp(0.0, f64::from(w.max(h)))
            .minimum(&Tensor::from_slice(&[(w - 1) as f32, (h - 1) as f32]).to_device(self.device));
        let dim = descriptors.size().get(1).copied().unwrap_or(0);
        Ok(Keypoints {
            keypoints: host_floats(&keypoints),
            descriptors: host_floats(&descriptors),
            dim,
            image_size: (i64::from(w), i64::from(h)),
        })
    }
}

impl Matcher for LearnedMatcher {
    fn name(&self) -> &str {
        self.name
    }

    fn prepare(&self, image: &RgbImage, detail: Detail) -> Result<PreparedImage, PerceptionError> {
        if image.width() < 32 || image.height() < 32 {
            return Err(PerceptionError::EmptyImage {
                what: "matcher input (needs at least 32×32)",
                width: image.width(),
                height: image.height(),
            });
        }
        let (side, keep) = match detail {
            Detail::Full => (self.config.max_side_px, self.config.max_keypoints),
            Detail::Coarse => (
                (self.config.max_side_px / 2).max(64),
                (self.config.max_keypoints / 4).max(16),
            ),
        };
        let started = std::time::Instant::now();
        let k = tch::no_grad(|| self.detect(image, side, keep))?;
        tracing::debug!(
            "{}: {} keypoints of a {}×{} image ({detail:?}) in {:.1?}",
            self.name,
            k.count(),
            image.width(),
            image.height(),
            started.elapsed()
        );
        Ok(PreparedImage {
            width: image.width(),
            height: image.height(),
            keypoints: k.count() as usize,
            inner: Box::new(k),
        })
    }

    fn correspond(
        &self,
        ego: &PreparedImage,
        robot: &PreparedImage,
    ) -> Result<Vec<Correspondence>, PerceptionError> {
        let (Some(e), Some(r)) = (
            ego.inner.downcast_ref::<Keypoints>(),
            robot.inner.downcast_ref::<Keypoints>(),
        ) else {
            return Err(PerceptionError::Backend {
                backend: self.name.to_owned(),
                reason: "images prepared by another matcher".into(),
            });
        };
        let (ke, de) = e.tensors(self.device);
        let (kr, dr) = r.tensors(self.device);
        let glue = self.glue.lock().unwrap_or_else(|p| p.into_inner());
        let matches = tch::no_grad(|| {
            glue.forward(
                &KeypointSet {
                    keypoints: &ke,
                    descriptors: &de,
                    image_size: e.image_size,
                },
                &KeypointSet {
                    keypoints: &kr,
                    descriptors: &dr,
                    image_size: r.image_size,
                },
            )
        })
        .map_err(|e| PerceptionError::backend(self.name, e))?;
        let pairs = Vec::<i64>::try_from(matches.matches.to_device(Device::Cpu).flatten(0, -1))
            .unwrap_or_default();
        let conf = host_floats(&matches.scores);
        Ok(pairs
            .chunks_exact(2)
            .zip(conf)
            .filter(|(_, c)| c.is_finite())
            .map(|(p, confidence)| Correspondence {
                ego: point(e, p[0]),
                robot: point(r, p[1]),
                confidence,
            })
            .collect())
    }

    fn min_confidence(&self) -> f32 {
        self.config.min_confidence
    }
}
