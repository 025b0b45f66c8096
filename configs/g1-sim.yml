# The simulated G1 (`g1-sim` node, `G1SimConfig`). Every key is optional and defaults to the
# value shown; unknown keys are errors. Each key is documented where it is defined:
# nodes/g1-sim/src/config.rs.

domain: 1                    # DDS domain: 1 as Unitree's simulator (the real robot is on 0)
network_interface: lo        # interface DDS binds to
lowstate_hz: 500             # rt/lowstate rate = physics loop rate, in (0, 1000]
hand_state_hz: 100           # rt/dex3/{left,right}/state, in (0, lowstate_hz]
robot_state_hz: 50           # dora output robot_state, in (0, lowstate_hz]
# Unitree's MJCF (unitree_mujoco, unitree_robots/g1/g1_29dof.xml, with its meshes/); relative
# paths are tried against GAZE2ACT_ROOT, this file's folder and the working directory (and their
# ancestors).
g1_model: ../shared/models/unitree_g1/g1_29dof.xml
mode_machine: 5              # sent in every rt/lowstate (the actuator copies it into commands)
lowcmd_timeout_ms: 100       # a valid rt/lowcmd drives all 29 motors this long after it arrived
hand_time_constant_s: 0.05   # Dex3 stand-in: first-order servo time constant

# The robot's own controller (standing in for its balance controller; the pelvis is welded):
# held posture in radians by MJCF joint name, joints not listed held at 0 ...
default_posture:
  left_hip_pitch_joint: -0.1
  left_knee_joint: 0.3
  left_ankle_pitch_joint: -0.2
  right_hip_pitch_joint: -0.1
  right_knee_joint: 0.3
  right_ankle_pitch_joint: -0.2
  left_shoulder_pitch_joint: 0.3
  left_shoulder_roll_joint: 0.25
  left_elbow_joint: 0.9
  right_shoulder_pitch_joint: 0.3
  right_shoulder_roll_joint: -0.25
  right_elbow_joint: 0.9
# ... and its PD gains (kp N·m/rad, kd N·m·s/rad). rt/arm_sdk blends its own into these for
# motors 12–28 by its weight.
gains:
  legs: { kp: 150.0, kd: 2.0 }    # motors 0–11
  waist: { kp: 150.0, kd: 2.0 }   # motors 12–14
  arms: { kp: 40.0, kd: 1.0 }     # motors 15–28
