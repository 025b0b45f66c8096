# Part-level grounding suite (paper App. task categories v–vi): the gaze on one part of a hammer
# (handle / neck / head: "Subpart Grasp") or of a cup (handle vs rim: "Part-cond. Act."). The
# part-level ground truth is that part's robot-view mask (`gt_part_mask`); the object mask is
# still scored for intent. Every key is documented on `Suite` in crates/cli/src/eval/suite.rs.
# Generate with
#   gaze2act eval cases --suite configs/eval/part-level.yml --out /tmp/eval/part-level
name: part-level
seed: 20250602

sim:
  g1_model: ../shared/models/unitree_g1/g1_29dof.xml
  g1: auto
  ego_camera: { width: 512, height: 512, fovy_deg: 110 }
  robot_camera: { width: 640, height: 480, fovy_deg: 58 }
  frame_rate_hz: 10
  trigger_s: 0.3
  max_extra_frames: 8       # small parts: allow a few more samples for the fixation to land

table: { x: [0.40, 0.88], y: [-0.42, 0.42], min_gap_m: 0.03 }

head:
  position: [1.07, 0.05, 1.52]
  position_jitter_m: [0.06, 0.15, 0.05]
  look_at: [0.62, 0.0, 0.74]
  look_at_jitter_m: [0.05, 0.08, 0.0]

acceptance:
  min_target_px: 150
  min_part_px: 30           # the hammer neck is ~10 px wide in the robot view
  min_ego_target_px: 20
  gaze_on_target: true      # the gaze sample must hit the named part in the ego view
  max_attempts: 30

clutter:
  count: [1, 2]
  pool:
    - { kind: bun }
    - { kind: fruit, rgba: [0.30, 0.65, 0.20, 1] }
    - { kind: paper_ball, pattern: dots }
    - { kind: bottle }
    - { kind: bowl }

groups:
  # Hammers in varied yaw, position and colours (wood, red or black handles; grey or dark heads).
  - category: hammer_handle
    cases: 8
    part: handle
    lookalikes:
      - { kind: hammer, rgba: [0.60, 0.40, 0.20, 1], rgba2: [0.50, 0.50, 0.55, 1], rgba_jitter: 0.12 }

  - category: hammer_neck
    cases: 8
    part: neck
    lookalikes:
      - { kind: hammer, rgba: [0.75, 0.15, 0.12, 1], rgba2: [0.45, 0.45, 0.50, 1], rgba_jitter: 0.12 }

  - category: hammer_head
    cases: 8
    part: head
    lookalikes:
      - { kind: hammer, rgba: [0.15, 0.15, 0.17, 1], rgba2: [0.62, 0.62, 0.66, 1], rgba_jitter: 0.12 }

  # Two hammers: the part must be found on the right one (object-level ambiguity + part).
  - category: hammer_pair_part
    cases: 6
    part: head
    clutter: false
    lookalikes:
      - { kind: hammer, rgba: [0.60, 0.40, 0.20, 1], rgba2: [0.50, 0.50, 0.55, 1] }
      - { kind: hammer, rgba: [0.70, 0.48, 0.26, 1], rgba2: [0.50, 0.50, 0.55, 1] }

  # Cup handle (handover) vs rim (pouring).
  - category: cup_handle
    cases: 4
    part: handle
    lookalikes:
      - { kind: cup, rgba: [0.20, 0.35, 0.80, 1], rgba2: [0.95, 0.95, 0.95, 1], rgba_jitter: 0.1, yaw_deg: [-50, 50] }   # handle sideways: seen by both cameras

  - category: cup_rim
    cases: 4
    part: rim
    lookalikes:
      - { kind: cup, rgba: [0.85, 0.45, 0.60, 1], rgba2: [0.95, 0.95, 0.95, 1], rgba_jitter: 0.1 }
