# The live rig with simulation in place of every device (docs/ARCHITECTURE.md, "The graph"):
# `dora up && dora start configs/sim-rig.yml`. The real rig is ../dataflow.yml.
#
# The MuJoCo scene stands in for the Aria glasses, the RealSense camera and the voice trigger:
# it emits the same topics with the same contracts (`crates/messages`). `g1-sim` stands in for the robot: the G1 in MuJoCo on
# Unitree DDS (domain 1, loopback), so the actuator's real DDS path runs; the scene poses its G1
# from g1-sim's joints, so the robot camera sees the arm move. The recorder keeps every topic
# of the session under out/.
#
#  sim-scene ──ego_image, gaze, robot_image, trigger──> grounding ──targets──> mask-tracker
#     │                                                                          │ tracked_targets
#     └──robot_image──────────────────────────────────────────────────> prompt-renderer
#                                                                                │ prompted_image
#  policy <── prompted_image, tracked_targets, robot_state ───────────────────────┘
#     │ action_chunk
#  g1-actuator ──rt/arm_sdk, rt/dex3/*/cmd (DDS)──> g1-sim ──robot_state──> sim-scene
#     └──robot_state (from rt/lowstate)──> policy
#  recorder (out/session-{timestamp}.mcap) <── all of the above
#
# The policy runs the shipped checkpoint of `gaze2act train` (models/sim-reach, made by
#   bin/gaze2act train --config configs/train-sim-reach.yml --out models/sim-reach)
# or set CHECKPOINT to your own; nodes/groot-client swaps in for a GR00T server (its README).
#
# One clock (docs/ARCHITECTURE.md): sim-scene and g1-sim stamp on this host's clock and keep
# the simulated time in `sim_time_ns`, so the policy pairs frames and robot states by stamp.
# On the real robot: drop g1-sim, and give g1-actuator DOMAIN "0" and the NETWORK_INTERFACE
# facing the G1 (see nodes/g1-actuator/README.md).
#
# Perception settings: configs/perception.yml (prompt mode: one line there, or MODE below).
# Live queues keep what a stage needs: the trigger and gaze lossless, camera frames bounded.
nodes:
  - id: sim-scene
    path: ../bin/sim-scene
    inputs:
      tick: dora/timer/millis/100
      # The simulated robot's arms (latest only).
      robot_state: { source: g1-sim/robot_state, queue_size: 1 }
    outputs: [ego_image, gaze, robot_image, trigger]
    env:
      SCENE: sim/scene-default.yml
      LOOP: "true"

  - id: grounding
    path: ../bin/grounding
    inputs:
      ego_image: { source: sim-scene/ego_image, queue_size: 60 }
      gaze: { source: sim-scene/gaze, queue_size: 300, queue_policy: backpressure }
      robot_image: { source: sim-scene/robot_image, queue_size: 4 }
      trigger: { source: sim-scene/trigger, queue_size: 10, queue_policy: backpressure }
    outputs: [targets]
    env:
      # libtorch's OpenMP threads sleep when idle instead of spinning, so the
      # torch nodes sharing a small CPU leave it to each other (docs/ARCHITECTURE.md).
      OMP_WAIT_POLICY: PASSIVE
      # The learned segmenter (models/sim-sam), trained on this simulator: it picks the gazed
      # object where the weight-free configs/perception.yml does not (README, "Learned
      # segmentation"). Real rooms: dataflow.yml keeps perception.yml.
      CONFIG: perception-sim-sam.yml

  - id: mask-tracker
    path: ../bin/mask-tracker
    inputs:
      robot_image: { source: sim-scene/robot_image, queue_size: 100, queue_policy: backpressure }
      targets: { source: grounding/targets, queue_size: 10, queue_policy: backpressure }
      # Connected: frames after a trigger wait for its grounding (SYNC_TIMEOUT_S at most).
      trigger: { source: sim-scene/trigger, queue_size: 10, queue_policy: backpressure }
    outputs: [tracked_targets]
    env:
      OMP_WAIT_POLICY: PASSIVE
      CONFIG: perception-sim-sam.yml
      SYNC_TIMEOUT_S: "5"

  - id: prompt-renderer
    path: ../bin/prompt-renderer
    inputs:
      robot_image: { source: sim-scene/robot_image, queue_size: 100, queue_policy: backpressure }
      targets: { source: mask-tracker/tracked_targets, queue_size: 100, queue_policy: backpressure }
    outputs: [prompted_image]
    env:
      OMP_WAIT_POLICY: PASSIVE
      CONFIG: perception-sim-sam.yml
      FRAME_BUFFER: "100"

  - id: policy
    path: ../bin/policy
    inputs:
      prompted_image: { source: prompt-renderer/prompted_image, queue_size: 2 }
      targets: { source: mask-tracker/tracked_targets, queue_size: 10 }
      robot_state: { source: g1-actuator/robot_state, queue_size: 2 }
      tick: dora/timer/millis/100
    outputs: [action_chunk]
    env:
      OMP_WAIT_POLICY: PASSIVE
      CHECKPOINT: ../models/sim-reach/checkpoint
      INSTRUCTION: reach for the outlined cup

  - id: g1-actuator
    path: ../bin/g1-actuator
    inputs:
      action_chunk: { source: policy/action_chunk, queue_size: 4 }
    outputs: [robot_state]
    env:
      CONFIG: g1-actuator.yml
      DOMAIN: "1"
      NETWORK_INTERFACE: lo

  - id: g1-sim
    path: ../bin/g1-sim
    outputs: [robot_state]
    env:
      CONFIG: g1-sim.yml

  - id: recorder
    path: ../bin/recorder
    inputs:
      ego_image: { source: sim-scene/ego_image, queue_size: 100, queue_policy: backpressure }
      gaze: { source: sim-scene/gaze, queue_size: 100, queue_policy: backpressure }
      robot_image: { source: sim-scene/robot_image, queue_size: 100, queue_policy: backpressure }
      trigger: { source: sim-scene/trigger, queue_size: 100, queue_policy: backpressure }
      targets: { source: grounding/targets, queue_size: 100, queue_policy: backpressure }
      tracked_targets: { source: mask-tracker/tracked_targets, queue_size: 100, queue_policy: backpressure }
      prompted_image: { source: prompt-renderer/prompted_image, queue_size: 100, queue_policy: backpressure }
      action_chunk: { source: policy/action_chunk, queue_size: 100, queue_policy: backpressure }
      robot_state: { source: g1-actuator/robot_state, queue_size: 100, queue_policy: backpressure }
      sim_robot_state: { source: g1-sim/robot_state, queue_size: 100, queue_policy: backpressure }
    env:
      OUTPUT: ../out/session-{timestamp}.mcap
