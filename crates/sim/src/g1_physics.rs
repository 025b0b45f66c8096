//! [`G1Physics`]: Unitree's G1 alone in MuJoCo, driven motor by motor as its joint drivers do.
//!
//! The model is Unitree's `g1_29dof.xml`, prepared as for the scene ([`crate::robot`]: absolute
//! `meshdir`, no free joint, so the pelvis is welded in place at the file's 0.793 m). No floor:
//! with the base welded nothing stands on one. Joints are exposed in Unitree's motor order
//! ([`G1_JOINT_NAMES`], the order of the MJCF's `<motor>` actuators), and each step applies
//! Unitree's motor PD law before one `mj_step`.

use std::path::{Path, PathBuf};

use mujoco_rs::prelude::*;

use crate::assemble::{Data, element_id};
use crate::error::SimError;
use crate::robot::{prepare_g1, resolve_model_path};

/// Motors (and joints) of the 29-DoF G1.
pub const G1_MOTORS: usize = 29;

/// The G1's joints in Unitree's motor order: `rt/lowcmd` / `rt/lowstate` index `i` is
/// `G1_JOINT_NAMES[i]` (0–5 left leg, 6–11 right leg, 12–14 waist, 15–21 left arm, 22–28 right
/// arm).
pub const G1_JOINT_NAMES: [&str; G1_MOTORS] = gaze2act_unitree::hg::G1_JOINTS;

/// One motor's command, as a `MotorCmd_` carries it: `tau = tau + kp·(q − q_meas) + kd·(dq −
/// dq_meas)` (radians, rad/s, N·m, N·m/rad, N·m·s/rad).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct JointCommand {
    pub q: f64,
    pub dq: f64,
    pub kp: f64,
    pub kd: f64,
    pub tau: f64,
}

impl JointCommand {
    /// Whether every field is finite.
    pub fn is_finite(&self) -> bool {
        [self.q, self.dq, self.kp, self.kd, self.tau]
            .iter()
            .all(|v| v.is_finite())
    }

    /// `self + (other − self)·w` field by field.
    pub fn lerp(&self, other: &Self, w: f64) -> Self {
        let mix = |a: f64, b: f64| a + (b - a) * w;
        Self {
            q: mix(self.q, other.q),
            dq: mix(self.dq, other.dq),
            kp: mix(self.kp, other.kp),
            kd: mix(self.kd, other.kd),
            tau: mix(self.tau, other.tau),
        }
    }
}

/// The bodies the hands hang from (the Dex3 or rubber hand is fixed to each), left then right.
const WRIST_BODIES: [&str; 2] = ["left_wrist_yaw_link", "right_wrist_yaw_link"];
/// The hand point: this far out along the wrist link's x axis, about the middle of the palm.
pub const HAND_POINT_OFFSET_M: f64 = 0.10;

/// One joint as measured after a step: position (rad), velocity (rad/s) and the torque the
/// motor applied in that step (N·m, after clamping).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct JointMeasurement {
    pub q: f64,
    pub dq: f64,
    pub tau: f64,
}

/// Addresses of one motor in the compiled model.
#[derive(Debug, Clone, Copy)]
struct Motor {
    qpos: usize,
    dof: usize,
    actuator: usize,
    /// The actuator's `ctrlrange` (its torque limits), or unbounded without one.
    ctrl_range: [f64; 2],
    /// The joint's `range`.
    range: [f64; 2],
}

/// The welded-base G1 in MuJoCo with its 29 motors under Unitree's PD law.
pub struct G1Physics {
    data: Data,
    motors: [Motor; G1_MOTORS],
    /// The last finite command of each motor (what a non-finite one is replaced by).
    held: [JointCommand; G1_MOTORS],
    applied: [f64; G1_MOTORS],
    rejected: u64,
    model_path: PathBuf,
    /// Body ids of [`WRIST_BODIES`].
    wrists: [usize; 2],
}

impl std::fmt::Debug for G1Physics {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("G1Physics")
            .field("model_path", &self.model_path)
            .field("time", &self.time())
            .field("rejected", &self.rejected)
            .finish_non_exhaustive()
    }
}

impl G1Physics {
    /// Finds Unitree's G1 MJCF as the scene does (absolute as is; relative against
    /// `GAZE2ACT_ROOT`, `base_dir` and its ancestors, the working directory and its ancestors,
    /// the repository); [`SimError::MissingModel`] names every path tried.
    pub fn locate(model: &Path, base_dir: Option<&Path>) -> Result<PathBuf, SimError> {
        match resolve_model_path(model, base_dir) {
            (Some(found), _) => Ok(found),
            (None, tried) => Err(SimError::MissingModel {
                path: model.to_owned(),
                tried,
            }),
        }
    }

    /// Loads Unitree's `g1_29dof.xml` (an existing file; see [`G1Physics::locate`]) with the
    /// pelvis welded, all joints at 0 and at rest.
    pub fn load(model_path: &Path) -> Result<Self, SimError> {
        let workdir = tempfile::Builder::new()
            .prefix("gaze2act-g1-")
            .tempdir()
            .map_err(|source| SimError::Io {
                what: "cannot create a temporary folder for the G1 MJCF",
                path: std::env::temp_dir(),
                source,
            })?;
        let files = prepare_g1(model_path, workdir.path())?;
        let model = MjModel::from_xml(&files.model_xml).map_err(|e| SimError::Compile {
            variant: "G1",
            message: e.to_string(),
        })?;
        drop(workdir);

        let mut motors = [Motor {
            qpos: 0,
            dof: 0,
            actuator: 0,
            ctrl_range: [f64::NEG_INFINITY, f64::INFINITY],
            range: [f64::NEG_INFINITY, f64::INFINITY],
        }; G1_MOTORS];
        for (motor, name) in motors.iter_mut().zip(G1_JOINT_NAMES) {
            let joint = element_id(&model, MjtObjBase::mjOBJ_JOINT, "joint", name)?;
            let actuator = model
                .actuator_trnid()
                .iter()
                .position(|trn| usize::try_from(trn[0]).ok() == Some(joint))
                .ok_or_else(|| SimError::MissingElement {
                    kind: "motor actuator of joint",
                    name: name.to_owned(),
                })?;
            let address = |a: i32, kind: &'static str| {
                usize::try_from(a).map_err(|_| SimError::MissingElement {
                    kind,
                    name: name.to_owned(),
                })
            };
            motor.qpos = address(model.jnt_qposadr()[joint], "joint qpos")?;
            motor.dof = address(model.jnt_dofadr()[joint], "joint dof")?;
            motor.actuator = actuator;
            if model.actuator_ctrllimited()[actuator] {
                motor.ctrl_range = model.actuator_ctrlrange()[actuator];
            }
            if model.jnt_limited()[joint] {
                motor.range = model.jnt_range()[joint];
            }
        }
        let wrists = [
            element_id(&model, MjtObjBase::mjOBJ_BODY, "body", WRIST_BODIES[0])?,
            element_id(&model, MjtObjBase::mjOBJ_BODY, "body", WRIST_BODIES[1])?,
        ];
        let mut data = MjData::new(Box::new(model));
        data.forward();
        tracing::debug!(model = %model_path.display(), "G1 physics loaded");
        Ok(Self {
            data,
            motors,
            held: [JointCommand::default(); G1_MOTORS],
            applied: [0.0; G1_MOTORS],
            rejected: 0,
            model_path: model_path.to_owned(),
            wrists,
        })
    }

    /// The model file this was loaded from.
    pub fn model_path(&self) -> &Path {
        &self.model_path
    }

    /// The physics step (the model's `timestep`; 2 ms in Unitree's file).
    pub fn timestep(&self) -> f64 {
        self.data.model().opt().timestep
    }

    /// Simulated time since load, seconds.
    pub fn time(&self) -> f64 {
        self.data.time()
    }

    /// Non-finite motor commands replaced by that motor's previous command so far.
    pub fn rejected_commands(&self) -> u64 {
        self.rejected
    }

    /// Each motor's torque limits (`ctrlrange`), N·m.
    pub fn torque_limits(&self) -> [[f64; 2]; G1_MOTORS] {
        self.motors.map(|m| m.ctrl_range)
    }

    /// Each joint's position limits (`range`), radians.
    pub fn joint_limits(&self) -> [[f64; 2]; G1_MOTORS] {
        self.motors.map(|m| m.range)
    }

    /// Puts the joints at `q` (Unitree motor order) at rest, e.g. the start posture.
    pub fn set_positions(&mut self, q: &[f64; G1_MOTORS]) {
        for (motor, &angle) in self.motors.iter().zip(q) {
            if angle.is_finite() {
                self.data.qpos_mut()[motor.qpos] = angle;
                self.data.qvel_mut()[motor.dof] = 0.0;
            }
        }
        self.data.forward();
    }

    /// Applies `tau = tau_ff + kp·(q_des − q) + kd·(dq_des − dq)` per motor, clamped to its
    /// torque limits, then advances one [`G1Physics::timestep`]. A command with a non-finite
    /// field is not applied: that motor keeps its previous command, and it is counted.
    pub fn step(&mut self, commands: &[JointCommand; G1_MOTORS]) {
        for (i, command) in commands.iter().enumerate() {
            if command.is_finite() {
                self.held[i] = *command;
            } else {
                self.rejected += 1;
            }
            let c = self.held[i];
            let motor = self.motors[i];
            let q = self.data.qpos()[motor.qpos];
            let dq = self.data.qvel()[motor.dof];
            let tau = c.tau + c.kp * (c.q - q) + c.kd * (c.dq - dq);
            let tau = tau.clamp(motor.ctrl_range[0], motor.ctrl_range[1]);
            self.applied[i] = tau;
            self.data.ctrl_mut()[motor.actuator] = tau;
        }
        self.data.step();
    }

    /// Where the hands are after the last step, left then right: world metres, in the frame of
    /// Unitree's file (pelvis welded at (0, 0, 0.793), facing +x). Each is the point
    /// [`HAND_POINT_OFFSET_M`] out along the wrist link's x axis.
    pub fn hand_points(&self) -> [[f64; 3]; 2] {
        self.wrists.map(|body| {
            let p = self.data.xpos()[body];
            let r = self.data.xmat()[body];
            // Row-major rotation: the link's x axis is its first column.
            std::array::from_fn(|i| p[i] + r[3 * i] * HAND_POINT_OFFSET_M)
        })
    }

    /// Every joint after the last step, in Unitree motor order.
    pub fn joints(&self) -> [JointMeasurement; G1_MOTORS] {
        let qpos = self.data.qpos();
        let qvel = self.data.qvel();
        std::array::from_fn(|i| {
            let motor = self.motors[i];
            JointMeasurement {
                q: qpos[motor.qpos],
                dq: qvel[motor.dof],
                tau: self.applied[i],
            }
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lerp_and_finiteness() {
        let a = JointCommand {
            q: 0.0,
            kp: 40.0,
            ..JointCommand::default()
        };
        let b = JointCommand {
            q: 1.0,
            kp: 80.0,
            tau: 2.0,
            ..JointCommand::default()
        };
        let m = a.lerp(&b, 0.5);
        assert_eq!((m.q, m.kp, m.tau), (0.5, 60.0, 1.0));
        assert_eq!(a.lerp(&b, 0.0), a);
        assert!(m.is_finite());
        assert!(!JointCommand { kd: f64::NAN, ..m }.is_finite());
    }
}
