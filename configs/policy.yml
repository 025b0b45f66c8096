# Policy settings (`gaze2act policy info --config`, later `gaze2act train` and the policy node).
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
