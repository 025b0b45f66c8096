# The main job on its embedded default (./scripts/demo.sh): replay the shipped recording in place
# of the live sources and record everything that comes out to out/demo-output.mcap.
#
# The replayer stands in for aria-capture (ego_image, gaze), realsense-capture (robot_image) and
# voice-trigger (trigger); the processing stages (grounding, mask-tracker, prompt-renderer,
# policy) are inserted between it and the recorder as they land. Paths are relative to this
# file's folder, which dora makes the nodes' working directory.
nodes:
  - id: replayer
    path: ../bin/replayer
    outputs: [ego_image, gaze, robot_image, trigger, gt_robot_masks, gt_ego_masks]
    env:
      FILE: ../recordings/demo.mcap
      SPEED: "1.0"

  - id: recorder
    path: ../bin/recorder
    inputs:
      ego_image: { source: replayer/ego_image, queue_size: 100, queue_policy: backpressure }
      gaze: { source: replayer/gaze, queue_size: 100, queue_policy: backpressure }
      robot_image: { source: replayer/robot_image, queue_size: 100, queue_policy: backpressure }
      trigger: { source: replayer/trigger, queue_size: 100, queue_policy: backpressure }
      gt_robot_masks: { source: replayer/gt_robot_masks, queue_size: 100, queue_policy: backpressure }
      gt_ego_masks: { source: replayer/gt_ego_masks, queue_size: 100, queue_policy: backpressure }
    env:
      OUTPUT: ../out/demo-output.mcap
