# Third stage of the committed SimSam (models/sim-sam): the second stage's model
# (configs/train-segmenter-finetune.yml) with ONE two-way decoder layer instead of two, trained
# on from it. The automatic mode decodes every click of a 16 × 16 grid in its own window, so the
# decoder is most of its time; one layer is ~1/3 less. `warm_start` starts every variable that
# the two-layer model has (the encoder, the prompt encoder, the decoder's first layer, final
# attention and heads) from it; the dropped layer's keys are listed in report.json.
#   gaze2act train segmenter --config configs/train-segmenter.yml --out out/segmenter
#   gaze2act train segmenter --config configs/train-segmenter-finetune.yml \
#     --init out/segmenter/model --out out/segmenter-ft
#   gaze2act train segmenter --config configs/train-segmenter-light.yml \
#     --init out/segmenter-ft/model --out out/segmenter-light
data:
  scenes: train/segmenter-scenes.yml   # relative to this file
  count: 520
  frames_per_scene: 3
  reach_probability: 0.6
  reach_fraction: [0.5, 1.15]
  joint_jitter_rad: 0.15
  held_out_every: 20

model:
  image_size: 384
  hidden_size: 96
  decoder_layers: 1
  decoder_mlp_dim: 384
  iou_head_hidden_dim: 96

augment:
  crop_scale: [0.9, 2.0]

train:
  steps: 1000
  images_per_step: 2
  prompts_per_image: 8
  lr: 4.0e-4
  warmup_frac: 0.05
  correction_probability: 0.35
  ego_crop_scale: [0.3, 0.9]
  eval_every: 250
  warm_start: true
  seed: 2
