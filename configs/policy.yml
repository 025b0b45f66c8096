# Policy settings (`gaze2act policy info --config`; `gaze2act train --config` reads the same
# sections plus `dataset`, see configs/train-sim-reach.yml; the policy node reads the checkpoint's copy).
# Every section and key is optional; unknown keys are errors. The keys and their defaults are
# documented where they are defined: crates/policy/src/config.rs.
action_head:
  # GR00T N1.5's action head (its checkpoint's `action_head.*` tensors load), Gaze2Act's horizon.
  action_horizon: 50
  gaze:
    enabled: true            # false: the vanilla head (ablation)
    tokens_per_target: 1     # the paper's form; > 1 lets to_k_gaze learn (see config.rs)
    null_token: false
    output_init: zero        # zero: starts exactly as the vanilla head; random: ablation
inputs:
  # GR00T's G1 layout (left_arm, right_arm, left_hand, right_hand, 7 joints each) is the default.
  slots: 2                   # target slots read: 0 the object, 1 where it goes
  backbone: { kind: builtin } # or { kind: torchscript, path: my_backbone.pt } (frozen)
train:
  # AdamW β (0.95, 0.999), weight decay 1e-5; lr 1e-4 with 5% warm-up then cosine (GR00T's recipe).
  steps: 10000
  lr: 1.0e-4
  warmup_frac: 0.05
  freeze: []                 # name prefixes under action_head., e.g. [vl_self_attention]
  checkpoint_every: 1000
  batch_size: 32
  precision: f32             # or bf16: matrix products in bfloat16, parameters and loss in float32 (use on CUDA)
