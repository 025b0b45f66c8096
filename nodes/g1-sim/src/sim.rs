//! [`G1Sim`]: the simulated robot without its transport — physics, the onboard controller and the
//! two Dex3 stand-ins, stepped together, with the messages the robot publishes.

use anyhow::Context as _;
use gaze2act_messages::clock::SIM_TIME_KEY;
use gaze2act_messages::{EncodeError, Encoded, JointLayout, Message as _, Parameter, RobotState};
use gaze2act_sim::{G1_JOINT_NAMES, G1_MOTORS, G1Physics, SimError};
use gaze2act_unitree::hg::{HandCmd, HandState, ImuState, LowCmd, LowState, MotorState};

use crate::config::G1SimConfig;
use crate::hands::{Dex3StandIn, HandRejection, HandSide};
use crate::robot::{OnboardController, Rejection};

/// Left arm motors (shoulder pitch … wrist yaw) in `rt/lowstate`.
pub const LEFT_ARM_MOTORS: std::ops::Range<usize> = 15..22;
/// Right arm motors in `rt/lowstate`.
pub const RIGHT_ARM_MOTORS: std::ops::Range<usize> = 22..29;

/// The simulated G1: welded-base MuJoCo physics under its onboard controller, plus the hands.
#[derive(Debug)]
pub struct G1Sim {
    physics: G1Physics,
    controller: OnboardController,
    hands: [Dex3StandIn; 2],
    mode_machine: u8,
}

impl G1Sim {
    /// Loads Unitree's G1 model (`g1_model`) and puts it in the default posture at rest.
    pub fn load(config: &G1SimConfig) -> anyhow::Result<Self> {
        config.validate()?;
        let path = G1Physics::locate(&config.g1_model, config.base_dir.as_deref()).map_err(
            |e| match e {
                SimError::MissingModel { path, tried } => anyhow::anyhow!(
                    "Unitree G1 model not found: {} (tried {}). Set `g1_model` in the g1-sim \
                     config to Unitree's g1_29dof.xml (unitree_mujoco, unitree_robots/g1/, with \
                     its meshes/; this project keeps it at ../shared/models/unitree_g1/)",
                    path.display(),
                    tried
                        .iter()
                        .map(|p| p.display().to_string())
                        .collect::<Vec<_>>()
                        .join(", ")
                ),
                other => other.into(),
            },
        )?;
        let mut physics = G1Physics::load(&path)
            .with_context(|| format!("cannot load the G1 model {}", path.display()))?;
        let posture = config.posture();
        for (i, (q, [lo, hi])) in posture.iter().zip(physics.joint_limits()).enumerate() {
            if !(lo..=hi).contains(q) {
                anyhow::bail!(
                    "invalid g1-sim config: default_posture.{}: {q} is outside the joint's range \
                     [{lo}, {hi}]",
                    G1_JOINT_NAMES[i]
                );
            }
        }
        physics.set_positions(&posture);
        let lowcmd_timeout_s = config.lowcmd_timeout_ms * 1e-3;
        Ok(Self {
            physics,
            controller: OnboardController::new(config.own_commands(), lowcmd_timeout_s),
            hands: [
                Dex3StandIn::new(HandSide::Left, config.hand_time_constant_s),
                Dex3StandIn::new(HandSide::Right, config.hand_time_constant_s),
            ],
            mode_machine: config.mode_machine,
        })
    }

    pub fn physics(&self) -> &G1Physics {
        &self.physics
    }

    pub fn controller(&self) -> &OnboardController {
        &self.controller
    }

    pub fn hand(&self, side: HandSide) -> &Dex3StandIn {
        &self.hands[side as usize]
    }

    /// Simulated time, s.
    pub fn time(&self) -> f64 {
        self.physics.time()
    }

    pub fn timestep(&self) -> f64 {
        self.physics.timestep()
    }

    /// A `rt/arm_sdk` sample arrived.
    pub fn on_arm_sdk(&mut self, cmd: &LowCmd) -> Result<(), Rejection> {
        self.controller.on_arm_sdk(cmd)
    }

    /// A `rt/lowcmd` sample arrived (now, on the simulated clock).
    pub fn on_lowcmd(&mut self, cmd: &LowCmd) -> Result<(), Rejection> {
        let now = self.physics.time();
        self.controller.on_lowcmd(cmd, now)
    }

    /// A `rt/dex3/{left,right}/cmd` sample arrived.
    pub fn on_hand_cmd(&mut self, side: HandSide, cmd: &HandCmd) -> Result<(), HandRejection> {
        self.hands[side as usize].on_cmd(cmd)
    }

    /// One physics step (the model's timestep) under the controller's commands; the hands
    /// follow by the same time.
    pub fn step(&mut self) {
        let commands = self.controller.commands(self.physics.time());
        self.physics.step(&commands);
        let dt = self.physics.timestep();
        self.hands.iter_mut().for_each(|h| h.step(dt));
    }

    /// `rt/lowstate` for `tick` (ms since start): motors 0–28 measured, IMU upright and still
    /// (the base is welded), CRC set last.
    pub fn low_state(&self, tick: u32) -> LowState {
        let mut state = LowState {
            mode_machine: self.mode_machine,
            tick,
            imu_state: ImuState {
                quaternion: [1.0, 0.0, 0.0, 0.0],
                accelerometer: [0.0, 0.0, 9.81],
                ..ImuState::default()
            },
            ..LowState::default()
        };
        for (motor, joint) in state.motor_state.iter_mut().zip(self.physics.joints()) {
            *motor = MotorState {
                mode: 1,
                q: joint.q as f32,
                dq: joint.dq as f32,
                tau_est: joint.tau as f32,
                ..MotorState::default()
            };
        }
        state.crc = state.compute_crc();
        state
    }

    /// `rt/dex3/{left,right}/state` of one hand stand-in.
    pub fn hand_state(&self, side: HandSide) -> HandState {
        self.hand(side).state()
    }

    /// The dora `robot_state`: G1 arms (motors 15–28) and the hand stand-ins, stamped on the
    /// session clock (the host's UNIX time now; the simulated time is in [`SimRobotState`]).
    pub fn robot_state(&self) -> RobotState {
        let joints = self.physics.joints();
        let mut positions = Vec::with_capacity(28);
        let mut velocities = Vec::with_capacity(28);
        for i in LEFT_ARM_MOTORS.chain(RIGHT_ARM_MOTORS) {
            positions.push(joints[i].q as f32);
            velocities.push(joints[i].dq as f32);
        }
        for hand in &self.hands {
            positions.extend(hand.positions().iter().map(|&q| q as f32));
            velocities.extend(hand.velocities().iter().map(|&v| v as f32));
        }
        RobotState {
            layout: JointLayout::g1_arms_and_hands(),
            positions,
            velocities,
            stamp_ns: gaze2act_messages::clock::now_ns(),
        }
    }

    /// [`G1Sim::robot_state`] with what the simulator alone knows: its own time, where the
    /// hands are, and what it has accepted.
    pub fn sim_robot_state(&self) -> SimRobotState {
        let (arm_sdk_ok, lowcmd_ok) = self.controller.accepted();
        let hand_ok = self.hands.iter().map(|h| h.counts().1).sum();
        SimRobotState {
            state: self.robot_state(),
            sim_time_ns: (self.physics.time() * 1e9).round() as u64,
            hand_points: self.physics.hand_points(),
            arm_sdk_ok,
            lowcmd_ok,
            hand_ok,
            arm_sdk_weight: self.controller.arm_sdk_weight(),
        }
    }

    /// The arm joints of a robot state by MJCF joint name (for a renderer of the scene).
    pub fn arm_joint_names() -> impl Iterator<Item = &'static str> {
        G1_JOINT_NAMES[LEFT_ARM_MOTORS.start..G1_MOTORS]
            .iter()
            .copied()
    }
}

/// g1-sim's `robot_state` message: the joints, plus metadata for reports and tests.
#[derive(Debug, Clone, PartialEq)]
pub struct SimRobotState {
    pub state: RobotState,
    /// Simulated time, ns (metadata `sim_time_ns`).
    pub sim_time_ns: u64,
    /// Left and right hand points, world metres in the G1 file's frame (pelvis at
    /// (0, 0, 0.793), facing +x): metadata `left_hand_m`, `right_hand_m`.
    pub hand_points: [[f64; 3]; 2],
    /// `rt/arm_sdk` and `rt/lowcmd` commands taken so far (CRC and values valid): metadata
    /// `arm_sdk_ok`, `lowcmd_ok`.
    pub arm_sdk_ok: u64,
    pub lowcmd_ok: u64,
    /// Dex3 commands taken, both hands: metadata `hand_cmd_ok`.
    pub hand_ok: u64,
    /// The arm_sdk blend weight in force (0 = the robot's own posture): `arm_sdk_weight`.
    pub arm_sdk_weight: f64,
}

/// Metadata keys of [`SimRobotState`].
pub mod keys {
    pub const LEFT_HAND: &str = "left_hand_m";
    pub const RIGHT_HAND: &str = "right_hand_m";
    pub const ARM_SDK_OK: &str = "arm_sdk_ok";
    pub const LOWCMD_OK: &str = "lowcmd_ok";
    pub const HAND_CMD_OK: &str = "hand_cmd_ok";
    pub const ARM_SDK_WEIGHT: &str = "arm_sdk_weight";
}

impl SimRobotState {
    pub fn encode(&self) -> Result<Encoded, EncodeError> {
        let mut message = self.state.encode()?;
        let int = |v: u64| Parameter::Integer(i64::try_from(v).unwrap_or(i64::MAX));
        let p = &mut message.parameters;
        p.insert(SIM_TIME_KEY.into(), int(self.sim_time_ns));
        for (key, point) in [keys::LEFT_HAND, keys::RIGHT_HAND]
            .into_iter()
            .zip(self.hand_points)
        {
            p.insert(key.into(), Parameter::ListFloat(point.to_vec()));
        }
        p.insert(keys::ARM_SDK_OK.into(), int(self.arm_sdk_ok));
        p.insert(keys::LOWCMD_OK.into(), int(self.lowcmd_ok));
        p.insert(keys::HAND_CMD_OK.into(), int(self.hand_ok));
        p.insert(
            keys::ARM_SDK_WEIGHT.into(),
            Parameter::Float(self.arm_sdk_weight),
        );
        Ok(message)
    }
}
