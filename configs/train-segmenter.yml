# SimSam, the project's promptable segmenter (`segmenter: {backend: sim_sam}` in a perception
# config), trained on simulated scenes. The committed models/sim-sam was made by
#   gaze2act train segmenter --config configs/train-segmenter.yml --out out/segmenter
# (see models/README.md for how long it took). Keys: `data` crates/cli/src/train/segmenter/data.rs,
# `model` crates/vision-models/src/sim_sam.rs, `augment` …/examples.rs, `train` …/fit.rs.
data:
  scenes: train/segmenter-scenes.yml   # relative to this file
  count: 520
  frames_per_scene: 3
  reach_probability: 0.6
  reach_fraction: [0.5, 1.15]
  joint_jitter_rad: 0.15
  held_out_every: 20                   # 26 held-out scenes

model:
  image_size: 384
  hidden_size: 96
  decoder_mlp_dim: 384
  iou_head_hidden_dim: 96

augment:
  crop_scale: [0.9, 2.0]               # robot crops; the whole 640×480 view is 1.67 at 384

train:
  steps: 1600
  images_per_step: 2
  prompts_per_image: 3
  lr: 1.0e-3
  correction_probability: 0.35
  ego_crop_scale: [0.3, 0.9]           # at_point's window: 0.45 of 512 px is 0.6 at 384
  eval_every: 250
  seed: 0
