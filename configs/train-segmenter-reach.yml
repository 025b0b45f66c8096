# A fourth SimSam stage, shipped beside the default as models/sim-sam-reach: the third stage's
# model (models/sim-sam, made by configs/train-segmenter-windows.yml) trained on longer, on 720
# scenes of which 200 are new (scene k is the same scene for any `count`), with the G1's arms
# reaching into more of them: the hand in contact and in front of objects is where the third
# stage's candidates failed. Held-out scenes are every 20th, as before (36 here).
#   gaze2act train segmenter --config configs/train-segmenter-reach.yml \
#     --init models/sim-sam --out out/segmenter-reach
# 24 min of rendering and 27 min of training on the 2-core VM. What it measured, and why it is
# not the default: configs/perception-sim-sam-reach.yml and the README's "Learned segmentation".
data:
  scenes: train/segmenter-scenes.yml   # relative to this file
  count: 720
  frames_per_scene: 3
  reach_probability: 0.75
  reach_fraction: [0.6, 1.15]
  joint_jitter_rad: 0.15
  held_out_every: 20

model:                                 # must equal the init model's config.json
  image_size: 384
  hidden_size: 96
  decoder_mlp_dim: 384
  iou_head_hidden_dim: 96

augment:
  crop_scale: [0.9, 2.0]

train:
  steps: 2400
  images_per_step: 2
  prompts_per_image: 8
  lr: 2.0e-4
  warmup_frac: 0.03
  correction_probability: 0.35
  ego_crop_scale: [0.3, 0.9]
  window_probability: 0.5
  window_tokens: [12, 32]
  eval_every: 400
  seed: 3
