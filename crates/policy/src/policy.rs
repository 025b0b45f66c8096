//! [`Policy`]: the action head with its encoders, from observations to action chunks.
//!
//! An [`Observation`] is what the robot has at one moment: the prompted frame, the
//! instruction, the joint positions and the tracked targets. The policy turns a batch of them
//! into the head's [`Conditioning`] (VL tokens from the backbone, the padded state, one gaze
//! token per slot) and samples chunks from it. The built-in backbone and object encoder keep
//! their parameters in the head's store, so one optimiser and one checkpoint cover all three.

use std::path::Path;

use tch::{Device, Kind, Tensor};

use crate::backbone::{BuiltinBackbone, TorchScriptBackbone, VlBackbone};
use crate::config::BackboneConfig;
use crate::object::{ObjectEncoder, SmallCnn, crop, frame_tensor};
use crate::train::Progress;
use crate::{ActionHead, Conditioning, GazeInput, PolicyConfig, PolicyError, checkpoint};

/// File names inside a checkpoint directory.
pub const WEIGHTS_FILE: &str = "weights.safetensors";
pub const CONFIG_FILE: &str = "policy.yml";
pub const PROGRESS_FILE: &str = "progress.json";

/// One target slot as the policy sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TargetView {
    /// 0: the object to manipulate, 1: where to put it, ….
    pub slot: usize,
    /// `p_t` in normalised image coordinates (u / width, v / height); the mask's centre when
    /// `p_t` is not in the mask.
    pub point: [f32; 2],
    /// The mask's box `[x0, y0, x1, y1)` in frame pixels (its crop feeds the object encoder).
    pub bbox: [f32; 4],
}

/// What the policy reads at one moment.
#[derive(Debug)]
pub struct Observation {
    /// The prompted robot frame, 3 × H × W f32 in [0, 1] (kept on the CPU).
    pub frame: Tensor,
    pub instruction: String,
    /// Joint positions in `inputs.joint_groups` order (radians).
    pub state: Vec<f32>,
    pub targets: Vec<TargetView>,
}

impl Observation {
    /// An observation from an RGB frame (row-major HWC bytes).
    pub fn from_rgb(
        rgb: &[u8],
        width: u32,
        height: u32,
        instruction: impl Into<String>,
        state: Vec<f32>,
        targets: Vec<TargetView>,
    ) -> Result<Self, PolicyError> {
        Ok(Self {
            frame: frame_tensor(rgb, width, height, Device::Cpu)?,
            instruction: instruction.into(),
            state,
            targets,
        })
    }
}

/// The gaze-conditioned policy: backbone, object encoder, action head.
pub struct Policy {
    pub config: PolicyConfig,
    pub head: ActionHead,
    backbone: Box<dyn VlBackbone>,
    /// `None` for the vanilla head (no gaze branch to feed).
    objects: Option<SmallCnn>,
}

impl Policy {
    /// A freshly initialised policy on `device`.
    pub fn new(config: PolicyConfig, device: Device) -> Result<Self, PolicyError> {
        config.validate()?;
        let head = ActionHead::new(config.action_head.clone(), device)?;
        let dim = config.action_head.backbone_embedding_dim;
        let backbone: Box<dyn VlBackbone> = match &config.inputs.backbone {
            BackboneConfig::Builtin => Box::new(BuiltinBackbone::new(head.var_store(), dim)),
            BackboneConfig::Torchscript { path } => {
                Box::new(TorchScriptBackbone::load(path, dim, device)?)
            }
        };
        let gaze = &config.action_head.gaze;
        let objects = gaze
            .enabled
            .then(|| SmallCnn::new(head.var_store(), gaze.object_feature_dim));
        Ok(Self {
            config,
            head,
            backbone,
            objects,
        })
    }

    /// Loads a checkpoint directory written by [`Policy::save`]: every parameter must be there.
    pub fn load(dir: &Path, device: Device) -> Result<(Self, Progress), PolicyError> {
        let (config, progress) = read_checkpoint_files(dir)?;
        let mut policy = Self::new(config, device)?;
        let report = checkpoint::load(&mut policy.head, &dir.join(WEIGHTS_FILE))?;
        if !report.others_initialised.is_empty() || !report.gaze_initialised.is_empty() {
            return Err(PolicyError::Checkpoint {
                path: dir.display().to_string(),
                reason: format!(
                    "lacks {} parameters of this policy (e.g. {:?}): a head-only checkpoint? load it with checkpoint::load",
                    report.others_initialised.len() + report.gaze_initialised.len(),
                    report
                        .others_initialised
                        .iter()
                        .chain(&report.gaze_initialised)
                        .next()
                ),
            });
        }
        Ok((policy, progress))
    }

    /// Writes `dir/weights.safetensors`, `dir/policy.yml` and `dir/progress.json`.
    pub fn save(&self, progress: &Progress, dir: &Path) -> Result<(), PolicyError> {
        write_checkpoint(&self.head, &self.config, progress, dir)
    }

    /// Joints the embodiment has: the real channels of state and action.
    pub fn joints(&self) -> usize {
        self.config.inputs.joints()
    }

    pub fn device(&self) -> Device {
        self.head.device()
    }

    /// The head's conditioning for a batch of observations (all frames the same size).
    pub fn conditioning(&self, batch: &[&Observation]) -> Result<Conditioning, PolicyError> {
        let Some(first) = batch.first() else {
            return Err(PolicyError::Shape("an empty batch of observations".into()));
        };
        let size = first.frame.size();
        if let Some(other) = batch.iter().find(|o| o.frame.size() != size) {
            return Err(PolicyError::Shape(format!(
                "frames of one batch differ in size ({size:?} and {:?}): resize them to one camera size",
                other.frame.size()
            )));
        }
        let device = self.device();
        let frames: Vec<&Tensor> = batch.iter().map(|o| &o.frame).collect();
        let images = Tensor::stack(&frames, 0).to_device(device);
        let text: Vec<String> = batch.iter().map(|o| o.instruction.clone()).collect();
        let vl = self.backbone.encode(&images, &text)?;
        Ok(Conditioning {
            vl_tokens: vl.tokens,
            vl_mask: Some(vl.mask),
            state: self.state_tensor(batch)?.to_device(device),
            embodiment: Tensor::full(
                [batch.len() as i64],
                self.config.inputs.embodiment_id,
                (Kind::Int64, device),
            ),
            gaze: match &self.objects {
                Some(encoder) => Some(self.gaze_input(encoder, batch)?),
                None => None,
            },
        })
    }

    /// B × max_state_dim: each state zero-padded past the embodiment's joints.
    fn state_tensor(&self, batch: &[&Observation]) -> Result<Tensor, PolicyError> {
        let (joints, width) = (
            self.joints(),
            self.config.action_head.max_state_dim as usize,
        );
        let mut padded = vec![0f32; batch.len() * width];
        for (b, o) in batch.iter().enumerate() {
            if o.state.len() != joints {
                return Err(PolicyError::Shape(format!(
                    "robot state has {} joints, the policy's inputs.joint_groups {joints}",
                    o.state.len()
                )));
            }
            if let Some(j) = o.state.iter().position(|v| !v.is_finite()) {
                return Err(PolicyError::Shape(format!(
                    "robot state joint {j} is {}",
                    o.state[j]
                )));
            }
            let row = &mut padded[b * width..b * width + joints];
            row.copy_from_slice(&o.state);
            if let Some(n) = &self.config.normalization {
                n.state.normalise(row);
            }
        }
        Ok(Tensor::from_slice(&padded).view([batch.len() as i64, width as i64]))
    }

    /// Points, crop features and valid flags per slot; slots past `inputs.slots` are ignored.
    fn gaze_input(
        &self,
        encoder: &SmallCnn,
        batch: &[&Observation],
    ) -> Result<GazeInput, PolicyError> {
        let slots = self.config.inputs.slots;
        let device = self.device();
        let mut points = vec![0f32; batch.len() * slots * 2];
        let mut valid = vec![false; batch.len() * slots];
        let (mut crops, mut rows) = (Vec::new(), Vec::new());
        for (b, o) in batch.iter().enumerate() {
            for t in &o.targets {
                if t.slot >= slots {
                    tracing::debug!(
                        slot = t.slot,
                        slots,
                        "target slot past inputs.slots ignored"
                    );
                    continue;
                }
                let row = b * slots + t.slot;
                if valid[row] {
                    return Err(PolicyError::Shape(format!(
                        "target slot {} appears twice in one observation",
                        t.slot
                    )));
                }
                if !t.point.iter().all(|v| v.is_finite()) {
                    return Err(PolicyError::Shape(format!(
                        "target slot {} point {:?} is not finite",
                        t.slot, t.point
                    )));
                }
                crops.push(crop(&o.frame, t.bbox).map_err(|e| match e {
                    PolicyError::Shape(why) => {
                        PolicyError::Shape(format!("target slot {}: {why}", t.slot))
                    }
                    other => other,
                })?);
                points[2 * row] = t.point[0].clamp(0.0, 1.0);
                points[2 * row + 1] = t.point[1].clamp(0.0, 1.0);
                valid[row] = true;
                rows.push(row as i64);
            }
        }
        let dim = encoder.feature_dim();
        let n = (batch.len() * slots) as i64;
        let mut features = Tensor::zeros([n, dim], (Kind::Float, device));
        if !crops.is_empty() {
            let encoded = encoder.encode(&Tensor::stack(&crops, 0).to_device(device))?;
            let index = Tensor::from_slice(&rows).to_device(device);
            features = features.index_copy(0, &index, &encoded.to_kind(Kind::Float));
        }
        let (b, s) = (batch.len() as i64, slots as i64);
        Ok(GazeInput {
            points: Tensor::from_slice(&points)
                .view([b, s, 2])
                .to_device(device),
            object_features: features.view([b, s, dim]),
            valid: Tensor::from_slice(&valid).view([b, s]).to_device(device),
        })
    }

    /// One action chunk for `observation`: H × joints, row-major (the padding dropped).
    /// `noise` (1 × H × action_dim) makes it reproducible; `None` draws it.
    pub fn predict(
        &self,
        observation: &Observation,
        noise: Option<&Tensor>,
    ) -> Result<Vec<f32>, PolicyError> {
        let c = tch::no_grad(|| self.conditioning(&[observation]))?;
        let chunk = self.head.sample(&c, noise)?;
        let real = chunk
            .narrow(2, 0, self.joints() as i64)
            .to_kind(Kind::Float)
            .to_device(Device::Cpu)
            .flatten(0, -1);
        let mut values = Vec::<f32>::try_from(&real)?;
        if let Some(n) = &self.config.normalization {
            n.action.denormalise(&mut values);
        }
        if let Some(bad) = values.iter().find(|v| !v.is_finite()) {
            return Err(PolicyError::Shape(format!(
                "the head produced {bad}: the checkpoint or the input is broken"
            )));
        }
        Ok(values)
    }
}

/// Writes a checkpoint directory: every parameter of `head`'s store, the config, the progress.
pub(crate) fn write_checkpoint(
    head: &ActionHead,
    config: &PolicyConfig,
    progress: &Progress,
    dir: &Path,
) -> Result<(), PolicyError> {
    let fail = |reason: String| PolicyError::Checkpoint {
        path: dir.display().to_string(),
        reason,
    };
    std::fs::create_dir_all(dir).map_err(|e| fail(e.to_string()))?;
    checkpoint::save(head, &dir.join(WEIGHTS_FILE))?;
    let yaml = serde_yaml::to_string(config).map_err(|e| fail(e.to_string()))?;
    std::fs::write(dir.join(CONFIG_FILE), yaml).map_err(|e| fail(e.to_string()))?;
    let progress = serde_json::to_string(progress).map_err(|e| fail(e.to_string()))?;
    std::fs::write(dir.join(PROGRESS_FILE), progress).map_err(|e| fail(e.to_string()))
}

/// The config and progress of a checkpoint directory.
pub(crate) fn read_checkpoint_files(dir: &Path) -> Result<(PolicyConfig, Progress), PolicyError> {
    let fail = |reason: String| PolicyError::Checkpoint {
        path: dir.display().to_string(),
        reason,
    };
    if !dir.join(WEIGHTS_FILE).is_file() {
        return Err(fail(format!(
            "no {WEIGHTS_FILE} here: point at a folder `gaze2act train` wrote"
        )));
    }
    let config = PolicyConfig::from_yaml_file(&dir.join(CONFIG_FILE))?;
    let text = std::fs::read_to_string(dir.join(PROGRESS_FILE))
        .map_err(|e| fail(format!("{PROGRESS_FILE}: {e}")))?;
    let progress =
        serde_json::from_str(&text).map_err(|e| fail(format!("{PROGRESS_FILE}: {e}")))?;
    Ok((config, progress))
}
