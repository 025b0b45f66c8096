# `gaze2act train --config configs/train-sim-reach.yml --out out/sim-reach`: the simulated
# ambiguous-target task (two identical cups, one instruction, the gaze decides) on a small
# policy that trains on a CPU in minutes. The sections are those of configs/policy.yml plus
# `dataset` (keys documented in crates/cli/src/train/sim_reach.rs and recordings.rs).
action_head:
  preset: tiny
  action_dim: 32               # GR00T's padded action and state widths: the G1's 28 joints fit
  max_state_dim: 64
  action_horizon: 16
  max_seq_len: 64
  gaze:
    enabled: true
    tokens_per_target: 1
    output_init: zero
inputs:
  slots: 1                     # one target: the cup to reach for
train:
  steps: 1500
  lr: 1.0e-3
  warmup_frac: 0.05
  batch_size: 32
  checkpoint_every: 500
dataset:
  source: sim_reach
  episodes: 96
  eval_episodes: 32
  seed: 0
  prompt: contour
