# The MuJoCo scene live into the recorder: `dora run configs/sim.yml` writes out/sim-{timestamp}.mcap.
# The scene script is configs/sim/scene-default.yml (swap SCENE for another episode).
nodes:
  - id: sim-scene
    path: ../bin/sim-scene
    inputs:
      tick: dora/timer/millis/100        # = 1 / frame_rate_hz of the scene script
    outputs: [ego_image, gaze, robot_image, trigger, gt_robot_masks, gt_ego_masks]
    env:
      SCENE: sim/scene-default.yml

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
      OUTPUT: ../out/sim-{timestamp}.mcap
