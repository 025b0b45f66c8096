# Regenerates recordings/demo.mcap from the default scene script:
#   source scripts/env.sh && dora run configs/record-demo.yml
# Frames are JPEG so that the committed file stays small.
nodes:
  - id: sim-scene
    path: ../bin/sim-scene
    inputs:
      tick: dora/timer/millis/100
    outputs: [ego_image, gaze, robot_image, trigger, gt_robot_masks, gt_ego_masks]
    env:
      SCENE: sim/scene-default.yml
      ENCODING: jpeg

  - id: recorder
    path: ../bin/recorder
    inputs:
      ego_image: { source: sim-scene/ego_image, queue_size: 100, queue_policy: backpressure }
      gaze: { source: sim-scene/gaze, queue_size: 100, queue_policy: backpressure }
      robot_image: { source: sim-scene/robot_image, queue_size: 100, queue_policy: backpressure }
      trigger: { source: sim-scene/trigger, queue_size: 100, queue_policy: backpressure }
      gt_robot_masks: { source: sim-scene/gt_robot_masks, queue_size: 100, queue_policy: backpressure }
      gt_ego_masks: { source: sim-scene/gt_ego_masks, queue_size: 100, queue_policy: backpressure }
    env:
      OUTPUT: ../recordings/demo.mcap
