# The live rig (DESIGN.md §1). Start it with `dora up && dora start dataflow.yml`.
#
# Stages are added here as they land. Until the device nodes (aria-capture, realsense-capture,
# voice-trigger) exist, the MuJoCo scene stands in for all three: it emits the same topics with
# the same contracts (DESIGN.md §2). The recorder keeps every topic of the session under out/.
#
#  sim-scene ──ego_image, gaze, robot_image, trigger──> recorder (out/session-{timestamp}.mcap)
nodes:
  - id: sim-scene
    path: bin/sim-scene
    inputs:
      tick: dora/timer/millis/100
    outputs: [ego_image, gaze, robot_image, trigger]
    env:
      SCENE: configs/sim/scene-default.yml
      LOOP: "true"

  - id: recorder
    path: bin/recorder
    inputs:
      ego_image: { source: sim-scene/ego_image, queue_size: 100, queue_policy: backpressure }
      gaze: { source: sim-scene/gaze, queue_size: 100, queue_policy: backpressure }
      robot_image: { source: sim-scene/robot_image, queue_size: 100, queue_policy: backpressure }
      trigger: { source: sim-scene/trigger, queue_size: 100, queue_policy: backpressure }
    env:
      OUTPUT: out/session-{timestamp}.mcap
