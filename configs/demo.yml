# The main job on its embedded default (./scripts/demo.sh): replay the shipped recording in place
# of the live sources, run the perception stages and the policy on it, drive the simulated G1
# over Unitree DDS, and record everything to out/demo-output.mcap.
#
#  replayer ──ego_image, gaze, robot_image, trigger──> grounding ──targets──> mask-tracker
#     │                                                                          │ tracked_targets
#     └──robot_image──────────────────────────────────────────────────> prompt-renderer
#                                                                                │ prompted_image
#  policy <── prompted_image, tracked_targets, robot_state ───────────────────────┘
#     │ action_chunk
#  g1-actuator ──rt/arm_sdk (DDS, domain 1, lo)──> g1-sim (the G1 in MuJoCo) ──rt/lowstate──┐
#     └──robot_state <───────────────────────────────────────────────────────────────────┘
#  recorder <── the replayed topics (with the ground truth), targets, tracked_targets,
#               prompted_image, action_chunk, robot_state (actuator), sim_robot_state (g1-sim)
#
# The replayer stands in for aria-capture (ego_image, gaze), realsense-capture (robot_image) and
# voice-trigger (trigger). The mask-tracker listens to `trigger` too, so the frames after a
# trigger wait for its grounding and every frame is tracked at any replay SPEED. Perception
# settings: configs/perception.yml (swap `prompt: { mode: contour }` for `contour+heatmap` there,
# or set MODE below). Paths are relative to this file's folder, which dora makes the nodes'
# working directory. Queues are lossless (backpressure) so that the recording is complete.
#
# One clock (docs/ARCHITECTURE.md): the recording was stamped on the simulator's clock; the
# replayer re-stamps every message onto this host's clock as it sends it (RESTAMP: live), so the
# policy can pair the replayed frames with the actuator's live robot_state. The graph ends by
# itself: when the replay is over, each stage's inputs close in turn, the actuator ramps the
# arms out, and g1-sim (whose `actuator_state` input then closes) stops.
nodes:
  - id: replayer
    path: ../bin/replayer
    outputs: [ego_image, gaze, robot_image, trigger, gt_robot_masks, gt_ego_masks]
    env:
      FILE: ../recordings/demo.mcap
      SPEED: "1.0"
      RESTAMP: live            # the default: stamps on this host's clock, originals kept

  - id: grounding
    path: ../bin/grounding
    inputs:
      ego_image: { source: replayer/ego_image, queue_size: 1000, queue_policy: backpressure }
      gaze: { source: replayer/gaze, queue_size: 1000, queue_policy: backpressure }
      robot_image: { source: replayer/robot_image, queue_size: 1000, queue_policy: backpressure }
      trigger: { source: replayer/trigger, queue_size: 100, queue_policy: backpressure }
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
      robot_image: { source: replayer/robot_image, queue_size: 1000, queue_policy: backpressure }
      targets: { source: grounding/targets, queue_size: 100, queue_policy: backpressure }
      trigger: { source: replayer/trigger, queue_size: 100, queue_policy: backpressure }
    outputs: [tracked_targets]
    env:
      OMP_WAIT_POLICY: PASSIVE
      CONFIG: perception-sim-sam.yml

  - id: prompt-renderer
    path: ../bin/prompt-renderer
    inputs:
      robot_image: { source: replayer/robot_image, queue_size: 1000, queue_policy: backpressure }
      targets: { source: mask-tracker/tracked_targets, queue_size: 1000, queue_policy: backpressure }
    outputs: [prompted_image]
    env:
      OMP_WAIT_POLICY: PASSIVE
      CONFIG: perception-sim-sam.yml
      FRAME_BUFFER: "300"      # the tracker may be this many frames behind the camera

  # The policy (the shipped checkpoint, trained by configs/train-sim-reach.yml) drives the
  # simulated G1 through the actuator's real DDS path: g1-actuator → rt/arm_sdk → g1-sim.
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
    inputs:
      actuator_state: g1-actuator/robot_state   # stop when the actuator is done
    outputs: [robot_state]
    env:
      CONFIG: g1-sim.yml

  - id: recorder
    path: ../bin/recorder
    inputs:
      ego_image: { source: replayer/ego_image, queue_size: 1000, queue_policy: backpressure }
      gaze: { source: replayer/gaze, queue_size: 1000, queue_policy: backpressure }
      robot_image: { source: replayer/robot_image, queue_size: 1000, queue_policy: backpressure }
      trigger: { source: replayer/trigger, queue_size: 100, queue_policy: backpressure }
      gt_robot_masks: { source: replayer/gt_robot_masks, queue_size: 1000, queue_policy: backpressure }
      gt_ego_masks: { source: replayer/gt_ego_masks, queue_size: 1000, queue_policy: backpressure }
      targets: { source: grounding/targets, queue_size: 100, queue_policy: backpressure }
      tracked_targets: { source: mask-tracker/tracked_targets, queue_size: 1000, queue_policy: backpressure }
      prompted_image: { source: prompt-renderer/prompted_image, queue_size: 1000, queue_policy: backpressure }
      action_chunk: { source: policy/action_chunk, queue_size: 1000, queue_policy: backpressure }
      robot_state: { source: g1-actuator/robot_state, queue_size: 1000, queue_policy: backpressure }
      sim_robot_state: { source: g1-sim/robot_state, queue_size: 1000, queue_policy: backpressure }
    env:
      OUTPUT: ../out/demo-output.mcap
