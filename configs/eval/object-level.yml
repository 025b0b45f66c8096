# Object-level grounding suite (paper App. task categories i–iv): 2–3 look-alikes per scene from
# the same category, the gaze on one of them, plus unrelated clutter. Each group is one reported
# category. Every key is documented on `Suite` in crates/cli/src/eval/suite.rs; unknown keys are
# rejected. Generate with
#   gaze2act eval cases --suite configs/eval/object-level.yml --out /tmp/eval/object-level
name: object-level
seed: 20250601

sim:
  g1_model: ../shared/models/unitree_g1/g1_29dof.xml   # relative to the repository root
  g1: auto
  ego_camera: { width: 512, height: 512, fovy_deg: 110 }   # scene-default's Aria-like camera
  robot_camera: { width: 640, height: 480, fovy_deg: 58 }
  frame_rate_hz: 10
  trigger_s: 0.3          # keyword heard 0.3 s into the fixation
  max_extra_frames: 5

# Object centres (with their footprint) stay inside this part of the table top
# (table: x 0.30–0.92, y ±0.55); the near strip is left out because the G1's arms hang over it.
table: { x: [0.38, 0.90], y: [-0.45, 0.45], min_gap_m: 0.03 }

head:
  position: [1.07, 0.05, 1.52]        # scene-default's rest pose
  position_jitter_m: [0.06, 0.15, 0.05]
  look_at: [0.62, 0.0, 0.74]
  look_at_jitter_m: [0.05, 0.08, 0.0]

acceptance:
  min_target_px: 150      # target must show at least this many robot-view pixels
  min_ego_target_px: 20
  gaze_on_target: true
  max_attempts: 25

clutter:
  count: [1, 3]
  pool:
    - { kind: cup, rgba: [0.80, 0.20, 0.15, 1], pattern: plain }
    - { kind: bun }
    - { kind: croissant }
    - { kind: fruit, rgba: [0.30, 0.65, 0.20, 1] }
    - { kind: paper_ball, pattern: dots }
    - { kind: bowl, rgba: [0.85, 0.70, 0.30, 1], rgba2: [0.75, 0.60, 0.25, 1] }
    - { kind: bin, rgba: [0.80, 0.70, 0.15, 1], rgba2: [0.65, 0.55, 0.10, 1] }
    - { kind: bottle, rgba: [0.30, 0.55, 0.30, 0.9], rgba2: [0.9, 0.9, 0.9, 1] }
    - { kind: hammer }

groups:
  # Cups that differ only by pattern (paper: "blue/pink patterned cup").
  - category: ambiguous_cup_pattern
    cases: 8
    shared_rgba_jitter: 0.08
    lookalikes:
      - { kind: cup, rgba: [0.20, 0.35, 0.80, 1], rgba2: [0.95, 0.95, 0.95, 1], pattern: checker }
      - { kind: cup, rgba: [0.20, 0.35, 0.80, 1], rgba2: [0.95, 0.95, 0.95, 1], pattern: dots }
      - { kind: cup, rgba: [0.20, 0.35, 0.80, 1], rgba2: [0.95, 0.95, 0.95, 1], pattern: plain }

  # Cups that differ only by a slight colour shift.
  - category: ambiguous_cup_colour
    cases: 6
    lookalikes:
      - { kind: cup, rgba: [0.85, 0.45, 0.60, 1], rgba2: [0.95, 0.95, 0.95, 1] }
      - { kind: cup, rgba: [0.95, 0.55, 0.70, 1], rgba2: [0.95, 0.95, 0.95, 1] }

  # Fruits of close colours (paper: "dark red / light red fruit").
  - category: ambiguous_fruit
    cases: 6
    lookalikes:
      - { kind: fruit, rgba: [0.45, 0.05, 0.08, 1] }
      - { kind: fruit, rgba: [0.85, 0.30, 0.30, 1] }
      - { kind: fruit, rgba: [0.70, 0.12, 0.12, 1] }

  # Bread types (paper: "croissant / cream bun"; a pineapple-bun-like second bun).
  - category: ambiguous_bread
    cases: 6
    lookalikes:
      - { kind: bun }
      - { kind: croissant }
      - { kind: bun, rgba: [0.92, 0.72, 0.35, 1], rgba2: [0.85, 0.60, 0.25, 1], pattern: checker }

  # Transparent objects without clear boundaries (paper: "transparent bottle / cup").
  - category: transparent
    cases: 6
    lookalikes:
      - { kind: glass, rgba: [0.80, 0.90, 0.95, 0.30], rgba2: [0.80, 0.90, 0.95, 0.50] }
      - { kind: bottle, rgba: [0.75, 0.90, 0.85, 0.35], rgba2: [0.85, 0.92, 0.95, 0.6] }

  # Placement targets (paper: "place it in the blue or white bowl").
  - category: placement_bowl
    cases: 4
    lookalikes:
      - { kind: bowl }
      - { kind: bowl, rgba: [0.20, 0.35, 0.75, 1], rgba2: [0.15, 0.25, 0.60, 1] }
      - { kind: bowl, rgba: [0.80, 0.82, 0.86, 1], rgba2: [0.70, 0.72, 0.76, 1] }

  # Paper balls (paper: "white / yellow paper ball").
  - category: paper_ball
    cases: 4
    lookalikes:
      - { kind: paper_ball, pattern: dots }
      - { kind: paper_ball, rgba: [0.95, 0.88, 0.50, 1], rgba2: [0.88, 0.80, 0.40, 1], pattern: dots }

  # Identical twins: same kind, colour and pattern; only the layout tells them apart, so a
  # purely appearance-based matcher is at chance here (reported separately).
  - category: identical_twins
    cases: 6
    shared_rgba_jitter: 0.15
    lookalikes:
      - { kind: cup, rgba: [0.20, 0.35, 0.80, 1], rgba2: [0.95, 0.95, 0.95, 1], pattern: checker }
      - { kind: cup, rgba: [0.20, 0.35, 0.80, 1], rgba2: [0.95, 0.95, 0.95, 1], pattern: checker }

  # The pattern cups again with a 1024×1024 ego image (Aria RGB is 1408×1408).
  - category: ambiguous_cup_pattern_ego1024
    cases: 4
    ego_camera: { width: 1024, height: 1024, fovy_deg: 110 }
    lookalikes:
      - { kind: cup, rgba: [0.20, 0.35, 0.80, 1], rgba2: [0.95, 0.95, 0.95, 1], pattern: checker }
      - { kind: cup, rgba: [0.20, 0.35, 0.80, 1], rgba2: [0.95, 0.95, 0.95, 1], pattern: dots }

  # The G1's hand on the target (its arm reaches onto it): where a segmenter must keep the hand
  # out of the object's mask. Cases are kept only when the hand touches the target in the robot
  # view (appended last, so the other groups' cases and the accuracy gate's subset are unchanged).
  - category: hand_contact
    cases: 6
    hand_on_target: [0.95, 1.15]
    lookalikes:
      - { kind: cup, rgba: [0.20, 0.35, 0.80, 1], rgba2: [0.95, 0.95, 0.95, 1], pattern: checker }
      - { kind: fruit, rgba: [0.70, 0.12, 0.12, 1] }
      - { kind: bowl }
