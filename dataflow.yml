# The live rig (docs/ARCHITECTURE.md, "The graph"): Aria glasses, the robot's RealSense camera, a microphone, the G1.
# Start it with `dora up && dora start dataflow.yml`. Without the hardware, run
# configs/sim-rig.yml (everything simulated) or the demo (./scripts/demo.sh, a replay).
#
#  aria-capture ──image, raw_gaze, calibration──> aria-view ──ego_image, gaze──┐
#  realsense-capture ──robot_image───────────────────────────────────────────────┼──> grounding
#  voice-trigger ──trigger───────────────────────────────────────────────────────┘      │ targets
#  mask-tracker ──tracked_targets──> prompt-renderer ──prompted_image──> policy <─────────┘
#  policy ──action_chunk──> g1-actuator ──rt/arm_sdk, rt/dex3/*/cmd (DDS, domain 0)──> the G1
#  recorder (out/session-{timestamp}.mcap) <── every topic
#
# Every stage shares one clock, the host's UNIX time: aria-capture rebases the glasses' device
# clock onto it (CLOCK: host), the camera and the microphone stamp on it.
#
# Each device node, started without its device, says so in its log and what to check
# (nodes/*/README.md). Before the first session:
#   - the policy checkpoint: bin/gaze2act train … (see configs/sim-rig.yml), or a GR00T server
#     through nodes/groot-client;
#   - the G1's network interface below (NETWORK_INTERFACE), with the robot in its arm-SDK mode;
#   - Aria Gen1 glasses need a host gaze model (ET_MODEL, nodes/aria-capture/README.md).
nodes:
  - id: aria-capture
    path: bin/aria-capture
    outputs: [image, raw_gaze, calibration]
    env:
      SOURCE: live
      DEVICE: gen2           # gen1 needs ET_MODEL
      INTERFACE: usb
      CLOCK: host

  - id: aria-view
    path: bin/aria-view
    inputs:
      image: { source: aria-capture/image, queue_size: 4 }
      raw_gaze: { source: aria-capture/raw_gaze, queue_size: 300, queue_policy: backpressure }
      calibration: { source: aria-capture/calibration, queue_size: 10 }
    outputs: [ego_image, gaze]
    env:
      ORIENTATION: upright
      DEFAULT_DEPTH_M: "0.8"  # arm's length, for gaze without vergence depth
      ENCODING: jpeg          # the grounding stage buffers 2 s of ego frames

  - id: realsense-capture
    path: bin/realsense-capture
    outputs: [robot_image]
    env:
      WIDTH: "640"
      HEIGHT: "480"
      FPS: "30"

  - id: voice-trigger
    path: bin/voice-trigger
    outputs: [trigger]
    env:
      CONFIG: configs/voice-trigger.yml

  - id: grounding
    path: bin/grounding
    inputs:
      ego_image: { source: aria-view/ego_image, queue_size: 60 }
      gaze: { source: aria-view/gaze, queue_size: 300, queue_policy: backpressure }
      robot_image: { source: realsense-capture/robot_image, queue_size: 4 }
      trigger: { source: voice-trigger/trigger, queue_size: 10, queue_policy: backpressure }
    outputs: [targets]
    env:
      # libtorch's OpenMP threads sleep when idle instead of spinning, so the
      # torch nodes sharing a small CPU leave it to each other (docs/ARCHITECTURE.md).
      OMP_WAIT_POLICY: PASSIVE
      # Weight-free segmentation for real rooms: the learned configs/perception-sim-sam.yml
      # (what the simulated dataflows use) was trained on the simulator and finds 2 of 6
      # hand-labelled objects on real Aria photos, against 6 of 6 (README, "Learned segmentation").
      CONFIG: configs/perception.yml

  - id: mask-tracker
    path: bin/mask-tracker
    inputs:
      robot_image: { source: realsense-capture/robot_image, queue_size: 100, queue_policy: backpressure }
      targets: { source: grounding/targets, queue_size: 10, queue_policy: backpressure }
      trigger: { source: voice-trigger/trigger, queue_size: 10, queue_policy: backpressure }
    outputs: [tracked_targets]
    env:
      OMP_WAIT_POLICY: PASSIVE
      CONFIG: configs/perception.yml
      SYNC_TIMEOUT_S: "5"

  - id: prompt-renderer
    path: bin/prompt-renderer
    inputs:
      robot_image: { source: realsense-capture/robot_image, queue_size: 100, queue_policy: backpressure }
      targets: { source: mask-tracker/tracked_targets, queue_size: 100, queue_policy: backpressure }
    outputs: [prompted_image]
    env:
      OMP_WAIT_POLICY: PASSIVE
      CONFIG: configs/perception.yml
      FRAME_BUFFER: "100"

  - id: policy
    path: bin/policy
    inputs:
      prompted_image: { source: prompt-renderer/prompted_image, queue_size: 2 }
      targets: { source: mask-tracker/tracked_targets, queue_size: 10 }
      robot_state: { source: g1-actuator/robot_state, queue_size: 2 }
      tick: dora/timer/millis/100
    outputs: [action_chunk]
    env:
      OMP_WAIT_POLICY: PASSIVE
      CHECKPOINT: models/sim-reach/checkpoint
      INSTRUCTION: handover the outlined object

  - id: g1-actuator
    path: bin/g1-actuator
    inputs:
      action_chunk: { source: policy/action_chunk, queue_size: 4 }
    outputs: [robot_state]
    env:
      CONFIG: configs/g1-actuator.yml
      DOMAIN: "0"
      NETWORK_INTERFACE: eth0   # the port facing the G1 (192.168.123.x)

  - id: recorder
    path: bin/recorder
    inputs:
      ego_image: { source: aria-view/ego_image, queue_size: 100, queue_policy: backpressure }
      gaze: { source: aria-view/gaze, queue_size: 300, queue_policy: backpressure }
      raw_gaze: { source: aria-capture/raw_gaze, queue_size: 300, queue_policy: backpressure }
      calibration: { source: aria-capture/calibration, queue_size: 10, queue_policy: backpressure }
      robot_image: { source: realsense-capture/robot_image, queue_size: 100, queue_policy: backpressure }
      trigger: { source: voice-trigger/trigger, queue_size: 100, queue_policy: backpressure }
      targets: { source: grounding/targets, queue_size: 100, queue_policy: backpressure }
      tracked_targets: { source: mask-tracker/tracked_targets, queue_size: 100, queue_policy: backpressure }
      prompted_image: { source: prompt-renderer/prompted_image, queue_size: 100, queue_policy: backpressure }
      action_chunk: { source: policy/action_chunk, queue_size: 100, queue_policy: backpressure }
      robot_state: { source: g1-actuator/robot_state, queue_size: 100, queue_policy: backpressure }
    env:
      OUTPUT: out/session-{timestamp}.mcap
