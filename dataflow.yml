# The live rig (DESIGN.md §1). Start it with `dora up && dora start dataflow.yml`.
#
# Stages are added here as they land. Until the device nodes (aria-capture, realsense-capture,
# voice-trigger) exist, the MuJoCo scene stands in for all three: it emits the same topics with
# the same contracts (DESIGN.md §2). The recorder keeps every topic of the session under out/.
#
#  sim-scene ──ego_image, gaze, robot_image, trigger──> grounding ──targets──> mask-tracker
#     │                                                                          │ tracked_targets
#     └──robot_image──────────────────────────────────────────────────> prompt-renderer
#                                                                                │ prompted_image
#  recorder (out/session-{timestamp}.mcap) <── all of the above
#
# The policy stage (operators/policy, or nodes/groot-client for a GR00T server) joins when a
# robot_state source exists (the G1 actuator / g1-sim): see operators/policy/README.md for its
# block, with CHECKPOINT from `gaze2act train --out DIR` (DIR/checkpoint).
#
# Perception settings: configs/perception.yml (prompt mode: one line there, or MODE below).
# Live queues keep what a stage needs: the trigger and gaze lossless, camera frames bounded.
nodes:
  - id: sim-scene
    path: bin/sim-scene
    inputs:
      tick: dora/timer/millis/100
    outputs: [ego_image, gaze, robot_image, trigger]
    env:
      SCENE: configs/sim/scene-default.yml
      LOOP: "true"

  - id: grounding
    path: bin/grounding
    inputs:
      ego_image: { source: sim-scene/ego_image, queue_size: 60 }
      gaze: { source: sim-scene/gaze, queue_size: 300, queue_policy: backpressure }
      robot_image: { source: sim-scene/robot_image, queue_size: 4 }
      trigger: { source: sim-scene/trigger, queue_size: 10, queue_policy: backpressure }
    outputs: [targets]
    env:
      CONFIG: configs/perception.yml

  - id: mask-tracker
    path: bin/mask-tracker
    inputs:
      robot_image: { source: sim-scene/robot_image, queue_size: 100, queue_policy: backpressure }
      targets: { source: grounding/targets, queue_size: 10, queue_policy: backpressure }
      # Connected: frames after a trigger wait for its grounding (SYNC_TIMEOUT_S at most).
      trigger: { source: sim-scene/trigger, queue_size: 10, queue_policy: backpressure }
    outputs: [tracked_targets]
    env:
      CONFIG: configs/perception.yml
      SYNC_TIMEOUT_S: "5"

  - id: prompt-renderer
    path: bin/prompt-renderer
    inputs:
      robot_image: { source: sim-scene/robot_image, queue_size: 100, queue_policy: backpressure }
      targets: { source: mask-tracker/tracked_targets, queue_size: 100, queue_policy: backpressure }
    outputs: [prompted_image]
    env:
      CONFIG: configs/perception.yml
      FRAME_BUFFER: "100"

  - id: recorder
    path: bin/recorder
    inputs:
      ego_image: { source: sim-scene/ego_image, queue_size: 100, queue_policy: backpressure }
      gaze: { source: sim-scene/gaze, queue_size: 100, queue_policy: backpressure }
      robot_image: { source: sim-scene/robot_image, queue_size: 100, queue_policy: backpressure }
      trigger: { source: sim-scene/trigger, queue_size: 100, queue_policy: backpressure }
      targets: { source: grounding/targets, queue_size: 100, queue_policy: backpressure }
      tracked_targets: { source: mask-tracker/tracked_targets, queue_size: 100, queue_policy: backpressure }
      prompted_image: { source: prompt-renderer/prompted_image, queue_size: 100, queue_policy: backpressure }
    env:
      OUTPUT: out/session-{timestamp}.mcap
