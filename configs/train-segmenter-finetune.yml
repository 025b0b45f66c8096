# Second stage of the committed SimSam (models/sim-sam): fine-tunes the first stage's model
# (configs/train-segmenter.yml) on the same rendered scenes with more prompts per crop, which
# costs little (the decoder is small next to the encoder) and gives each step more supervision.
#   gaze2act train segmenter --config configs/train-segmenter.yml --out out/segmenter
#   gaze2act train segmenter --config configs/train-segmenter-finetune.yml \
#     --init out/segmenter/model --out out/segmenter-ft
# Also the way to fine-tune SimSam on scenes of your own: point `data.scenes` at your suite.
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
  steps: 1500
  images_per_step: 2
  prompts_per_image: 8
  lr: 6.0e-4
  warmup_frac: 0.05
  correction_probability: 0.35
  ego_crop_scale: [0.3, 0.9]
  eval_every: 250
  seed: 1
