# Small, fast simulated episode for tests (crate gaze2act-sim, node sim-scene): 1.5 s at 10 Hz,
# small images, two look-alike cups, a bowl; look at cup A and trigger slot 0, then the bowl and
# trigger slot 1. See configs/sim/scene-default.yml for the full demo episode.
seed: 3
frame_rate_hz: 10
duration_s: 1.5
g1_model: ../shared/models/unitree_g1/g1_29dof.xml
g1: auto
ego_camera: { width: 160, height: 160, fovy_deg: 110 }
robot_camera: { width: 160, height: 120, fovy_deg: 58 }
objects:
  - { name: cup_a, kind: cup, pos: [0.56, -0.13], pattern: checker }
  - { name: cup_b, kind: cup, pos: [0.60, 0.03], pattern: dots }
  - { name: bowl_white, kind: bowl, pos: [0.82, 0.40] }
gaze_targets:
  - { target: cup_a, start_s: 0.1, duration_s: 0.7 }
  - { target: bowl_white, start_s: 0.9, duration_s: 0.6 }
triggers:
  - { time_s: 0.5, keyword: handover, slot: 0 }
  - { time_s: 1.2, keyword: place, slot: 1 }
output: { encoding: jpeg, jpeg_quality: 80, loop: false }
