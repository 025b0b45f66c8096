# Default simulated episode for gaze2act (crate gaze2act-sim, node sim-scene), ~9 s at 10 Hz.
#
# Script: look at cup A and say "handover" (slot 0 = object to manipulate), look at the white bowl
# and say "place" (slot 1 = placement target), then switch to cup B (a near look-alike of cup A)
# and say "handover" again: the re-trigger replaces slot 0 (dynamic intent steering).
#
# World frame: metres, x from the robot toward the human, y to the robot's left, z up; the table
# top is at z = 0.74 over x in [0.25, 0.95], y in [-0.6, 0.6]. Every key is documented on
# `SceneConfig` in crates/sim/src/config.rs; unknown keys are rejected.

seed: 7
frame_rate_hz: 10
duration_s: 9.0

# Unitree's G1 MJCF (read-only, not in the repo); relative to the repository root.
g1_model: ../shared/models/unitree_g1/g1_29dof.xml
g1: auto            # auto | required | off

ego_camera: { width: 512, height: 512, fovy_deg: 110 }
robot_camera: { width: 640, height: 480, fovy_deg: 58 }
render: { shadows: false, multisample: false, ego_labels: true, robot_labels: true }

head:
  position: [1.07, 0.05, 1.52]
  look_at: [0.62, 0.0, 0.74]
  sway_m: 0.008
  sway_deg: 0.8
  follow_gain: 0.5
  follow_tau_s: 0.35

gaze:
  jitter_deg: 0.5
  drift_deg: 0.3
  drift_tau_s: 1.5
  saccade_min_ms: 30
  saccade_max_ms: 80

objects:
  # two look-alike cups: same blue, different pattern
  - { name: cup_a, kind: cup, pos: [0.56, -0.13], rgba: [0.20, 0.35, 0.80, 1], rgba2: [0.95, 0.95, 0.95, 1], pattern: checker }
  - { name: cup_b, kind: cup, pos: [0.60, 0.03], rgba: [0.22, 0.38, 0.82, 1], rgba2: [0.95, 0.95, 0.95, 1], pattern: dots }
  - { name: glass, kind: glass, pos: [0.74, 0.16], rgba: [0.80, 0.90, 0.95, 0.3] }
  - { name: bun, kind: bun, pos: [0.47, 0.22] }
  - { name: croissant, kind: croissant, pos: [0.64, 0.33], yaw_deg: 20 }
  - { name: fruit_dark, kind: fruit, pos: [0.77, -0.27], rgba: [0.45, 0.05, 0.08, 1] }
  - { name: fruit_light, kind: fruit, pos: [0.83, -0.14], rgba: [0.85, 0.30, 0.30, 1] }
  - { name: hammer, kind: hammer, pos: [0.44, -0.42] }
  - { name: bowl_white, kind: bowl, pos: [0.82, 0.40] }
  - { name: bowl_blue, kind: bowl, pos: [0.86, -0.45], rgba: [0.20, 0.35, 0.75, 1], rgba2: [0.15, 0.25, 0.60, 1] }
  - { name: bin_green, kind: bin, pos: [0.42, 0.47] }
  - { name: paper_ball, kind: paper_ball, pos: [0.70, 0.48], pattern: dots }

gaze_targets:
  - { target: cup_a, start_s: 0.5, duration_s: 2.2 }
  - { target: bowl_white, start_s: 3.0, duration_s: 2.0 }
  - { target: cup_b, start_s: 5.5, duration_s: 3.0 }   # the switch

triggers:
  - { time_s: 1.8, keyword: handover, slot: 0 }
  - { time_s: 4.2, keyword: place, slot: 1 }
  - { time_s: 6.8, keyword: handover, slot: 0 }      # re-trigger: slot 0 now cup_b

output: { encoding: jpeg, jpeg_quality: 85, loop: false }
