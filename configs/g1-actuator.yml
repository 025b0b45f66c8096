# The G1 arm + Dex3 hand controller (gaze2act-g1-control, `ControlConfig`). Every key is
# optional and defaults to the value shown; unknown keys are errors. Each key is documented
# where it is defined: crates/g1-control/src/config.rs.

rate_hz: 250              # commands per second on rt/arm_sdk and rt/dex3/*/cmd, in (0, 2000]
ramp_in_s: 2.0            # arm_sdk weight 0→1 at engage (smoothstep), from the measured pose
ramp_out_s: 2.0           # weight 1→0 when releasing, holding the last command
hold_after_ms: 200        # no action chunk this long: freeze at the last command
release_after_ms: 1000    # no action chunk this long: ramp out and release
lowstate_timeout_ms: 100  # rt/lowstate older than this: refuse to engage / ramp out

gains:                    # PD gains: kp N·m/rad, kd N·m·s/rad (Unitree's arm_sdk / Dex3 examples)
  shoulder_elbow: { kp: 80.0, kd: 3.0 }   # shoulder pitch/roll/yaw, elbow
  wrist:          { kp: 40.0, kd: 1.5 }   # wrist roll/pitch/yaw
  waist:          { kp: 60.0, kd: 1.5 }   # held at its pose measured at engage
  hand:           { kp: 1.5,  kd: 0.2 }   # every Dex3 motor

max_velocity:             # rad/s: a far target is approached no faster than this
  arm: 3.0                # arms and waist
  hand: 8.0               # Dex3 motors

limit_margin_rad: 0.02    # commands stay this far inside each limit, off the hard stops
reject_beyond_rad: 0.5    # a chunk with a target further outside a limit is rejected whole

# Joint position limits [lower, upper] in radians. The robot's computer has no model files, so
# they are copied here:
# - waist and arms: the `range` attributes of Unitree's G1 MJCF (unitree_mujoco,
#   unitree_robots/g1/g1_29dof.xml; crates/g1-control/tests/mjcf_limits.rs checks them against
#   ../shared/models/unitree_g1/g1_29dof.xml, or $G1_MJCF);
# - Dex3-1 hands: the joint limits of Unitree's G1 with-hand URDF (g1_29dof_with_hand), in Dex3
#   motor order (thumb 0–2, middle 0–1, index 0–1).
# If given, the table must list every joint below.
limits:
  waist_yaw_joint: [-2.618, 2.618]
  waist_roll_joint: [-0.52, 0.52]
  waist_pitch_joint: [-0.52, 0.52]

  left_shoulder_pitch_joint: [-3.0892, 2.6704]
  left_shoulder_roll_joint: [-1.5882, 2.2515]
  left_shoulder_yaw_joint: [-2.618, 2.618]
  left_elbow_joint: [-1.0472, 2.0944]
  left_wrist_roll_joint: [-1.97222, 1.97222]
  left_wrist_pitch_joint: [-1.61443, 1.61443]
  left_wrist_yaw_joint: [-1.61443, 1.61443]

  right_shoulder_pitch_joint: [-3.0892, 2.6704]
  right_shoulder_roll_joint: [-2.2515, 1.5882]
  right_shoulder_yaw_joint: [-2.618, 2.618]
  right_elbow_joint: [-1.0472, 2.0944]
  right_wrist_roll_joint: [-1.97222, 1.97222]
  right_wrist_pitch_joint: [-1.61443, 1.61443]
  right_wrist_yaw_joint: [-1.61443, 1.61443]

  left_hand_thumb_0_joint: [-1.0472, 1.0472]
  left_hand_thumb_1_joint: [-0.7243, 1.0472]
  left_hand_thumb_2_joint: [0.0, 1.7453]
  left_hand_middle_0_joint: [-1.5708, 0.0]
  left_hand_middle_1_joint: [-1.7453, 0.0]
  left_hand_index_0_joint: [-1.5708, 0.0]
  left_hand_index_1_joint: [-1.7453, 0.0]

  right_hand_thumb_0_joint: [-1.0472, 1.0472]
  right_hand_thumb_1_joint: [-1.0472, 0.7243]
  right_hand_thumb_2_joint: [-1.7453, 0.0]
  right_hand_middle_0_joint: [0.0, 1.5708]
  right_hand_middle_1_joint: [0.0, 1.7453]
  right_hand_index_0_joint: [0.0, 1.5708]
  right_hand_index_1_joint: [0.0, 1.7453]
