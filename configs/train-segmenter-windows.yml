# Third stage of the committed SimSam (models/sim-sam): the second stage's model
# (configs/train-segmenter-finetune.yml) trained on with half of its batches decoded in token
# windows, as the automatic mode and the tracker decode (`train.window_probability`): each
# prompt sees a square of 12–32 tokens around its click or box placed in the trained frame,
# and its masks, targets and correction clicks cover that window.
#   gaze2act train segmenter --config configs/train-segmenter.yml --out out/segmenter
#   gaze2act train segmenter --config configs/train-segmenter-finetune.yml \
#     --init out/segmenter/model --out out/segmenter-ft
#   gaze2act train segmenter --config configs/train-segmenter-windows.yml \
#     --init out/segmenter-ft/model --out out/segmenter-windows
data:
  scenes: train/segmenter-scenes.yml   # relative to this file
  count: 520
  frames_per_scene: 3
  reach_probability: 0.6
  reach_fraction: [0.5, 1.15]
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
  steps: 1000
  images_per_step: 2
  prompts_per_image: 8
  lr: 3.0e-4
  warmup_frac: 0.05
  correction_probability: 0.35
  ego_crop_scale: [0.3, 0.9]
  window_probability: 0.5
  window_tokens: [12, 32]
  eval_every: 250
  seed: 2
