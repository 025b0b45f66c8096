//! [`SimScene`]: the compiled scene, its renderers and the scripted episode.

use std::time::Instant;

use mujoco_rs::prelude::*;
use nalgebra::Vector3;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::assemble::{
    Data, ResolvedTarget, assign_labels, compile, element_id, hold_joints, locate_g1,
    move_g1_body_to_group, resolve_targets,
};
use crate::camera::{CameraPose, PinholeIntrinsics};
use crate::config::SceneConfig;
use crate::error::SimError;
use crate::frame::{GazeSample, RenderTimings, SimFrame, TriggerEvent};
use crate::gaze::GazeModel;
use crate::head::HeadModel;
use crate::labels::{LabelDecoder, LabelImage, LabelTable, label_colour};
use crate::mjcf::scene_xml;
use crate::render::{CameraKind, CameraRenderer};
use crate::robot::prepare_g1;

/// Name of the ego camera in the MJCF.
const EGO_CAMERA: &str = "ego_camera";
/// Name of the robot camera in the MJCF.
const ROBOT_CAMERA: &str = "robot_camera";
/// Name of the mocap body carrying the ego camera.
const EGO_HEAD: &str = "ego_head";
/// Seed offset of the head-sway RNG stream (independent from the gaze-noise stream).
const HEAD_STREAM: u64 = 0x5eed_4ead;

/// The simulated scene: load once, then [`SimScene::step`] once per frame.
pub struct SimScene {
    config: SceneConfig,
    rgb: Data,
    seg: Data,
    ego_rgb: CameraRenderer,
    ego_seg: Option<CameraRenderer>,
    robot_rgb: CameraRenderer,
    robot_seg: Option<CameraRenderer>,
    labels: LabelTable,
    geom_labels: Vec<u8>,
    decoder: LabelDecoder,
    ego_camera_id: usize,
    robot_camera_id: usize,
    /// Mocap index of the ego head body.
    ego_mocap: usize,
    ego_intrinsics: PinholeIntrinsics,
    robot_intrinsics: PinholeIntrinsics,
    targets: Vec<ResolvedTarget>,
    g1_model: Option<std::path::PathBuf>,
    xml: String,
    dt_ns: u64,
    step_index: u64,
    seq: u64,
    episode: u64,
    episode_offset_ns: u64,
    rng: ChaCha8Rng,
    head: HeadModel,
    gaze: GazeModel,
}

impl std::fmt::Debug for SimScene {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SimScene")
            .field("labels", &self.labels)
            .field("g1_model", &self.g1_model)
            .field("step_index", &self.step_index)
            .field("episode", &self.episode)
            .finish_non_exhaustive()
    }
}

impl SimScene {
    /// Compiles the scene of `config` (with the G1 when configured and found) and creates the
    /// offscreen renderers.
    pub fn load(config: &SceneConfig) -> Result<Self, SimError> {
        config.validate()?;
        let g1_model = locate_g1(config)?;
        let workdir = tempfile::Builder::new()
            .prefix("gaze2act-sim-")
            .tempdir()
            .map_err(|source| SimError::Io {
                what: "cannot create a temporary folder for the scene MJCF",
                path: std::env::temp_dir(),
                source,
            })?;
        let g1_files = g1_model
            .as_deref()
            .map(|path| prepare_g1(path, workdir.path()))
            .transpose()?;
        let xml = scene_xml(config, g1_files.as_ref());
        let mut rgb_model = compile(&xml.rgb, workdir.path(), "rgb")?;
        let mut seg_model = compile(&xml.segmentation, workdir.path(), "segmentation")?;
        move_g1_body_to_group(&mut rgb_model);
        move_g1_body_to_group(&mut seg_model);
        drop(workdir);

        let (labels, geom_labels) = assign_labels(&seg_model, config)?;
        for (rgba, &label) in seg_model.geom_rgba_mut().iter_mut().zip(&geom_labels) {
            let c = label_colour(label);
            *rgba = [
                f32::from(c[0]) / 255.0,
                f32::from(c[1]) / 255.0,
                f32::from(c[2]) / 255.0,
                1.0,
            ];
        }
        let mut rgb = MjData::new(Box::new(rgb_model));
        let mut seg = MjData::new(Box::new(seg_model));
        if g1_model.is_some() {
            hold_joints(&mut rgb, &config.robot.joints)?;
            hold_joints(&mut seg, &config.robot.joints)?;
        }
        rgb.forward();
        seg.forward();

        let ego_camera_id =
            element_id(rgb.model(), MjtObjBase::mjOBJ_CAMERA, "camera", EGO_CAMERA)?;
        let robot_camera_id = element_id(
            rgb.model(),
            MjtObjBase::mjOBJ_CAMERA,
            "camera",
            ROBOT_CAMERA,
        )?;
        let targets = resolve_targets(seg.model(), config)?;
        let head_body = element_id(rgb.model(), MjtObjBase::mjOBJ_BODY, "body", EGO_HEAD)?;
        let ego_mocap = usize::try_from(rgb.model().body_mocapid()[head_body]).map_err(|_| {
            SimError::MissingElement {
                kind: "mocap body",
                name: EGO_HEAD.to_owned(),
            }
        })?;

        let ego = &config.ego_camera;
        let rc = &config.robot_camera;
        let ego_rgb = CameraRenderer::new(
            rgb.model(),
            CameraKind::Ego,
            ego_camera_id,
            ego.width,
            ego.height,
        )?;
        let robot_rgb = CameraRenderer::new(
            rgb.model(),
            CameraKind::Robot,
            robot_camera_id,
            rc.width,
            rc.height,
        )?;
        let ego_seg = config
            .render
            .ego_labels
            .then(|| {
                CameraRenderer::new(
                    seg.model(),
                    CameraKind::Ego,
                    ego_camera_id,
                    ego.width,
                    ego.height,
                )
            })
            .transpose()?;
        let robot_seg = config
            .render
            .robot_labels
            .then(|| {
                CameraRenderer::new(
                    seg.model(),
                    CameraKind::Robot,
                    robot_camera_id,
                    rc.width,
                    rc.height,
                )
            })
            .transpose()?;

        let decoder = LabelDecoder::new(&labels);
        let (rng, head, gaze) = fresh_motion(config);
        tracing::info!(
            objects = config.objects.len(),
            labels = labels.names().len(),
            g1 = g1_model.as_ref().map(|p| p.display().to_string()),
            "sim scene loaded"
        );
        Ok(Self {
            config: config.clone(),
            rgb,
            seg,
            ego_rgb,
            ego_seg,
            robot_rgb,
            robot_seg,
            labels,
            geom_labels,
            decoder,
            ego_camera_id,
            robot_camera_id,
            ego_mocap,
            ego_intrinsics: PinholeIntrinsics {
                width: ego.width,
                height: ego.height,
                fovy_deg: ego.fovy_deg,
            },
            robot_intrinsics: PinholeIntrinsics {
                width: rc.width,
                height: rc.height,
                fovy_deg: rc.fovy_deg,
            },
            targets,
            g1_model,
            xml: xml.rgb,
            dt_ns: (config.dt_s() * 1e9).round() as u64,
            step_index: 0,
            seq: 0,
            episode: 0,
            episode_offset_ns: 0,
            rng,
            head,
            gaze,
        })
    }

    /// The config the scene was loaded from.
    pub fn config(&self) -> &SceneConfig {
        &self.config
    }

    /// The label names of the ground-truth images.
    pub fn labels(&self) -> &LabelTable {
        &self.labels
    }

    /// The G1 model file in use, or `None` when the robot camera sits on a fixed mount.
    pub fn g1_model(&self) -> Option<&std::path::Path> {
        self.g1_model.as_deref()
    }

    /// The generated RGB scene MJCF (for inspection).
    pub fn scene_xml(&self) -> &str {
        &self.xml
    }

    /// Ego camera intrinsics.
    pub fn ego_intrinsics(&self) -> PinholeIntrinsics {
        self.ego_intrinsics
    }

    /// Robot camera intrinsics.
    pub fn robot_intrinsics(&self) -> PinholeIntrinsics {
        self.robot_intrinsics
    }

    /// Steps per episode.
    pub fn episode_steps(&self) -> u64 {
        self.config.episode_steps()
    }

    /// Whether the episode's duration has been played.
    pub fn is_finished(&self) -> bool {
        self.step_index >= self.episode_steps()
    }

    /// Starts the episode again (same seed, same script); `seq` and `t_ns` keep increasing.
    pub fn restart(&mut self) {
        self.episode_offset_ns += self.step_index * self.dt_ns;
        self.step_index = 0;
        self.episode += 1;
        (self.rng, self.head, self.gaze) = fresh_motion(&self.config);
    }

    /// Moves a configured object to `pos` (world x, y; its height stays) turned `yaw_deg`
    /// about the vertical, for the next render: one loaded scene serves many layouts (objects
    /// are mocap bodies, so moving them needs no recompilation).
    pub fn place_object(
        &mut self,
        name: &str,
        pos: [f64; 2],
        yaw_deg: f64,
    ) -> Result<(), SimError> {
        if !pos.iter().chain([&yaw_deg]).all(|v| v.is_finite()) {
            return Err(SimError::InvalidConfig {
                field: format!("place_object({name})"),
                reason: format!("position {pos:?} / yaw {yaw_deg} is not finite"),
            });
        }
        let body = element_id(self.rgb.model(), MjtObjBase::mjOBJ_BODY, "object", name)?;
        let mocap = usize::try_from(self.rgb.model().body_mocapid()[body]).map_err(|_| {
            SimError::MissingElement {
                kind: "object mocap body",
                name: name.to_owned(),
            }
        })?;
        let half = yaw_deg.to_radians() / 2.0;
        for data in [&mut self.rgb, &mut self.seg] {
            if let Some(slot) = data.mocap_pos_mut().get_mut(mocap) {
                slot[0] = pos[0];
                slot[1] = pos[1];
            }
            if let Some(slot) = data.mocap_quat_mut().get_mut(mocap) {
                *slot = [half.cos(), 0.0, 0.0, half.sin()];
            }
            data.forward();
        }
        Ok(())
    }

    /// Sets G1 joints (names without the `g1/` prefix, radians) for the next render; the
    /// others keep their angles. Fails without the G1 or for a joint it does not have.
    pub fn set_robot_joints(
        &mut self,
        joints: &std::collections::BTreeMap<String, f64>,
    ) -> Result<(), SimError> {
        if self.g1_model.is_none() {
            return Err(SimError::InvalidConfig {
                field: "g1".into(),
                reason: "the scene has no G1 (fixed camera mount) whose joints could be set".into(),
            });
        }
        for data in [&mut self.rgb, &mut self.seg] {
            hold_joints(data, joints)?;
            data.forward();
        }
        Ok(())
    }

    /// Advances one step of `1 / frame_rate_hz` and renders both cameras.
    pub fn step(&mut self) -> Result<SimFrame, SimError> {
        let local_ns = self.step_index * self.dt_ns;
        let t_s = local_ns as f64 * 1e-9;
        let dt_s = if self.step_index == 0 {
            0.0
        } else {
            self.config.dt_s()
        };
        let (active, switch_s) = self.active_target(t_s);
        let target_point = match active {
            Some(i) => Vector3::from(self.rgb.geom_xpos()[self.targets[i].geom_id]),
            None => Vector3::from(self.config.head.look_at),
        };

        let head = self.head.update(t_s, dt_s, &target_point);
        let position = [head.position.x, head.position.y, head.position.z];
        let q = head.orientation.quaternion();
        let quat = [q.w, q.i, q.j, q.k];
        for data in [&mut self.rgb, &mut self.seg] {
            if let Some(slot) = data.mocap_pos_mut().get_mut(self.ego_mocap) {
                *slot = position;
            }
            if let Some(slot) = data.mocap_quat_mut().get_mut(self.ego_mocap) {
                *slot = quat;
            }
            data.forward();
        }
        let ego_camera = CameraPose::from_mujoco(
            &self.rgb.cam_xpos()[self.ego_camera_id],
            &self.rgb.cam_xmat()[self.ego_camera_id],
        );
        let robot_camera = CameraPose::from_mujoco(
            &self.rgb.cam_xpos()[self.robot_camera_id],
            &self.rgb.cam_xmat()[self.robot_camera_id],
        );

        let state = self.gaze.update(
            t_s,
            dt_s,
            &(target_point - ego_camera.position),
            active,
            switch_s,
            &mut self.rng,
        );
        let visible = match active.map(|i| self.targets[i].object.clone()) {
            Some(object) => self.target_visible(&ego_camera.position, &target_point, &object),
            None => true,
        };
        let gaze = self
            .ego_intrinsics
            .project(&ego_camera.direction_to_camera(&state.direction))
            .filter(|p| visible && self.ego_intrinsics.contains(*p))
            .map(|point| GazeSample {
                point,
                confidence: if state.in_saccade {
                    self.config.gaze.saccade_confidence
                } else {
                    self.config.gaze.fixation_confidence
                },
                in_saccade: state.in_saccade,
            });

        let mut timings = RenderTimings::default();
        let started = Instant::now();
        let ego_rgb = self.ego_rgb.render(&mut self.rgb)?;
        timings.ego_rgb = started.elapsed();
        let started = Instant::now();
        let robot_rgb = self.robot_rgb.render(&mut self.rgb)?;
        timings.robot_rgb = started.elapsed();
        let started = Instant::now();
        let ego_labels = render_labels(self.ego_seg.as_mut(), &mut self.seg, &self.decoder)?;
        timings.ego_labels = started.elapsed();
        let started = Instant::now();
        let robot_labels = render_labels(self.robot_seg.as_mut(), &mut self.seg, &self.decoder)?;
        timings.robot_labels = started.elapsed();

        let triggers = self.triggers_until(local_ns);
        let frame = SimFrame {
            seq: self.seq,
            t_ns: self.episode_offset_ns + local_ns,
            episode: self.episode,
            ego_rgb,
            robot_rgb,
            ego_labels,
            robot_labels,
            gaze,
            gaze_target: active.map(|i| self.targets[i].name.clone()),
            triggers,
            head,
            ego_geometry: ego_camera.geometry(&self.ego_intrinsics),
            robot_geometry: robot_camera.geometry(&self.robot_intrinsics),
            ego_camera,
            robot_camera,
            timings,
        };
        tracing::trace!(seq = frame.seq, t_ns = frame.t_ns, gaze = ?frame.gaze, "sim step");
        self.step_index += 1;
        self.seq += 1;
        Ok(frame)
    }

    /// The scripted target at `t_s` and when the eye switched to it (or to the rest point).
    fn active_target(&self, t_s: f64) -> (Option<usize>, f64) {
        let mut rest_since = 0.0;
        for (i, target) in self.config.gaze_targets.iter().enumerate() {
            let end = target.start_s + target.duration_s;
            if target.start_s <= t_s && t_s < end {
                return (Some(i), target.start_s);
            }
            if end <= t_s {
                rest_since = end;
            }
        }
        (None, rest_since)
    }

    /// Whether the ray from the eye to `point` first hits a geom of `object`.
    fn target_visible(&mut self, eye: &Vector3<f64>, point: &Vector3<f64>, object: &str) -> bool {
        let direction = point - eye;
        let (geom, _distance) = self.seg.ray(
            &[eye.x, eye.y, eye.z],
            &[direction.x, direction.y, direction.z],
            None,
            true,
            None,
            None,
        );
        geom.and_then(|g| self.geom_labels.get(g))
            .and_then(|&label| self.labels.object_of(label))
            .is_some_and(|hit| hit == object)
    }

    /// Triggers with a time in (local_ns - dt, local_ns].
    fn triggers_until(&self, local_ns: u64) -> Vec<TriggerEvent> {
        let after = local_ns as i128 - self.dt_ns as i128;
        self.config
            .triggers
            .iter()
            .filter_map(|trigger| {
                let t_ns = (trigger.time_s * 1e9).round() as i128;
                (after < t_ns && t_ns <= local_ns as i128).then(|| TriggerEvent {
                    keyword: trigger.keyword.clone(),
                    slot: trigger.slot,
                    t_ns: self.episode_offset_ns + t_ns as u64,
                    target: self
                        .active_target(trigger.time_s)
                        .0
                        .map(|i| self.targets[i].name.clone()),
                })
            })
            .collect()
    }
}

fn fresh_motion(config: &SceneConfig) -> (ChaCha8Rng, HeadModel, GazeModel) {
    let rng = ChaCha8Rng::seed_from_u64(config.seed);
    let mut head_rng = ChaCha8Rng::seed_from_u64(config.seed ^ HEAD_STREAM);
    (
        rng,
        HeadModel::new(&config.head, &mut head_rng),
        GazeModel::new(&config.gaze),
    )
}

fn render_labels(
    renderer: Option<&mut CameraRenderer>,
    data: &mut Data,
    decoder: &LabelDecoder,
) -> Result<Option<LabelImage>, SimError> {
    renderer
        .map(|r| {
            r.render(data)
                .map(|img| decoder.decode(img.width, img.height, &img.data))
        })
        .transpose()
}
