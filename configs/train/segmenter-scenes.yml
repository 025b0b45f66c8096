# Scenes the project's promptable segmenter is trained on (`gaze2act train segmenter`, see
# configs/train-segmenter.yml). A suite file like configs/eval/*.yml (keys documented on `Suite`
# in crates/cli/src/eval/suite.rs), but wider: every object kind, colours jittered far past the
# eval suites', translucent glasses and bottles, the operator all around the table. Its seed differs
# from every eval suite's, so no training scene is an eval case.
name: segmenter-train
seed: 71733

sim:
  g1_model: ../shared/models/unitree_g1/g1_29dof.xml
  g1: auto
  ego_camera: { width: 512, height: 512, fovy_deg: 110 }
  robot_camera: { width: 640, height: 480, fovy_deg: 58 }
  frame_rate_hz: 10

table: { x: [0.34, 0.90], y: [-0.50, 0.50], min_gap_m: 0.01 }

head:
  position: [1.07, 0.05, 1.52]
  position_jitter_m: [0.10, 0.20, 0.10]
  look_at: [0.62, 0.0, 0.74]
  look_at_jitter_m: [0.10, 0.15, 0.03]
  operator_angles_deg: [180, 135, 225, 90, 270, 30, 330]

clutter:
  count: [1, 4]
  pool:
    - { kind: cup, rgba: [0.5, 0.5, 0.5, 1], rgba_jitter: 0.45, pattern: plain }
    - { kind: cup, rgba: [0.5, 0.5, 0.5, 1], rgba2: [0.5, 0.5, 0.5, 1], rgba_jitter: 0.45, pattern: dots }
    - { kind: bun, rgba_jitter: 0.15 }
    - { kind: croissant, rgba_jitter: 0.15 }
    - { kind: fruit, rgba: [0.5, 0.5, 0.3, 1], rgba_jitter: 0.45 }
    - { kind: paper_ball, rgba: [0.8, 0.8, 0.7, 1], rgba_jitter: 0.2, pattern: dots }
    - { kind: bowl, rgba: [0.5, 0.5, 0.5, 1], rgba2: [0.5, 0.5, 0.5, 1], rgba_jitter: 0.45 }
    - { kind: bin, rgba: [0.5, 0.5, 0.5, 1], rgba2: [0.5, 0.5, 0.5, 1], rgba_jitter: 0.45 }
    - { kind: bottle, rgba: [0.5, 0.6, 0.5, 0.85], rgba2: [0.8, 0.8, 0.8, 1], rgba_jitter: 0.4 }
    - { kind: glass, rgba: [0.8, 0.9, 0.95, 0.35], rgba2: [0.8, 0.9, 0.95, 0.5], rgba_jitter: 0.1 }
    - { kind: hammer, rgba_jitter: 0.2 }

# `cases` weights the groups: scene k of the dataset is case k of the round-robin order.
groups:
  - category: cups
    cases: 400
    lookalikes:
      - { kind: cup, rgba: [0.5, 0.5, 0.5, 1], rgba2: [0.8, 0.8, 0.8, 1], rgba_jitter: 0.45, pattern: checker }
      - { kind: cup, rgba: [0.5, 0.5, 0.5, 1], rgba2: [0.8, 0.8, 0.8, 1], rgba_jitter: 0.45, pattern: plain }
      - { kind: cup, rgba: [0.5, 0.5, 0.5, 1], rgba2: [0.5, 0.5, 0.5, 1], rgba_jitter: 0.45, pattern: dots }
  - category: twins
    cases: 400
    shared_rgba_jitter: 0.4
    lookalikes:
      - { kind: cup, rgba: [0.5, 0.5, 0.5, 1], rgba2: [0.9, 0.9, 0.9, 1], pattern: checker }
      - { kind: cup, rgba: [0.5, 0.5, 0.5, 1], rgba2: [0.9, 0.9, 0.9, 1], pattern: checker }
  - category: transparent
    cases: 400
    lookalikes:
      - { kind: glass, rgba: [0.8, 0.9, 0.95, 0.3], rgba2: [0.8, 0.9, 0.95, 0.5], rgba_jitter: 0.15 }
      - { kind: bottle, rgba: [0.75, 0.9, 0.85, 0.35], rgba2: [0.85, 0.92, 0.95, 0.6], rgba_jitter: 0.15 }
      - { kind: glass, rgba: [0.8, 0.85, 0.9, 0.45], rgba2: [0.8, 0.85, 0.9, 0.6], rgba_jitter: 0.15 }
  - category: food
    cases: 400
    lookalikes:
      - { kind: fruit, rgba: [0.6, 0.2, 0.2, 1], rgba_jitter: 0.35 }
      - { kind: fruit, rgba: [0.6, 0.2, 0.2, 1], rgba_jitter: 0.35 }
      - { kind: bun, rgba_jitter: 0.2, pattern: checker }
      - { kind: croissant, rgba_jitter: 0.15 }
  - category: containers
    cases: 400
    lookalikes:
      - { kind: bowl, rgba: [0.5, 0.5, 0.5, 1], rgba2: [0.5, 0.5, 0.5, 1], rgba_jitter: 0.45 }
      - { kind: bowl, rgba: [0.5, 0.5, 0.5, 1], rgba2: [0.5, 0.5, 0.5, 1], rgba_jitter: 0.45 }
      - { kind: paper_ball, rgba: [0.85, 0.85, 0.8, 1], rgba_jitter: 0.15, pattern: dots }
  - category: tools
    cases: 400
    lookalikes:
      - { kind: hammer, rgba_jitter: 0.3 }
      - { kind: hammer, rgba: [0.5, 0.3, 0.2, 1], rgba2: [0.4, 0.4, 0.4, 1], rgba_jitter: 0.35 }
      - { kind: bottle, rgba: [0.4, 0.5, 0.4, 0.9], rgba2: [0.8, 0.8, 0.8, 1], rgba_jitter: 0.4 }
