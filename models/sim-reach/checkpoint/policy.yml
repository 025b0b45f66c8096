action_head:
  action_dim: 32
  max_state_dim: 64
  action_horizon: 16
  hidden_size: 32
  input_embedding_dim: 48
  backbone_embedding_dim: 40
  max_num_embodiments: 2
  num_target_vision_tokens: 4
  max_seq_len: 64
  category_init_std: 0.15
  dit:
    num_layers: 4
    num_attention_heads: 4
    attention_head_dim: 12
    dropout: 0.0
    norm_eps: 0.00001
  vl_self_attention:
    num_layers: 2
    num_attention_heads: 4
    attention_head_dim: 10
    dropout: 0.0
  flow:
    noise_beta_alpha: 1.5
    noise_beta_beta: 1.0
    noise_s: 0.999
    num_timestep_buckets: 1000
    num_inference_timesteps: 4
  gaze:
    enabled: true
    position_channels: 64
    object_feature_dim: 16
    token_dim: 24
    tokens_per_target: 1
    null_token: false
    output_init: zero
inputs:
  joint_groups:
  - name: left_arm
    dim: 7
  - name: right_arm
    dim: 7
  - name: left_hand
    dim: 7
  - name: right_hand
    dim: 7
  embodiment_id: 0
  slots: 1
  backbone:
    kind: builtin
normalization:
  state:
    min:
    - -0.49891174
    - 0.17073235
    - -0.14790168
    - 0.5013073
    - -0.049045004
    - 0.15404077
    - -0.049788356
    - -0.4995128
    - -0.26989895
    - 0.05152773
    - 0.50326633
    - -0.04932311
    - 0.15087533
    - -0.049888868
    - 0.0
    - 0.0
    - 0.0
    - 0.0
    - 0.0
    - 0.0
    - 0.0
    - 0.0
    - 0.0
    - 0.0
    - 0.0
    - 0.0
    - 0.0
    - 0.0
    max:
    - -0.40180248
    - 0.26850915
    - -0.0503806
    - 0.59990925
    - 0.04979285
    - 0.24996884
    - 0.04899499
    - -0.4016509
    - -0.17131098
    - 0.14986263
    - 0.5984943
    - 0.049334787
    - 0.24935158
    - 0.04953428
    - 0.0
    - 0.0
    - 0.0
    - 0.0
    - 0.0
    - 0.0
    - 0.0
    - 0.0
    - 0.0
    - 0.0
    - 0.0
    - 0.0
    - 0.0
    - 0.0
  action:
    min:
    - -1.2355664
    - -0.14856617
    - -0.1476217
    - 0.46443367
    - -0.049045004
    - -0.12249616
    - -0.049788356
    - -1.2670848
    - -0.37918973
    - -0.12408432
    - 0.43291515
    - -0.04932311
    - -0.12686735
    - -0.049888868
    - 0.0
    - 0.0
    - 0.0
    - -0.8999999
    - -0.99999994
    - -0.8999999
    - -0.99999994
    - 0.0
    - -0.59999996
    - -0.8999999
    - 0.0
    - 0.0
    - 0.0
    - 0.0
    max:
    - -0.40180248
    - 0.32980615
    - 0.10213606
    - 0.8933231
    - 0.04979285
    - 0.24915637
    - 0.04899499
    - -0.4027149
    - 0.1622974
    - 0.14978023
    - 0.9049796
    - 0.049334787
    - 0.24875084
    - 0.04953428
    - 0.0
    - 0.59999996
    - 0.8999999
    - 0.0
    - 0.0
    - 0.0
    - 0.0
    - 0.0
    - 0.0
    - 0.0
    - 0.8999999
    - 0.99999994
    - 0.8999999
    - 0.99999994
train:
  steps: 1500
  lr: 0.001
  warmup_frac: 0.05
  beta1: 0.95
  beta2: 0.999
  weight_decay: 0.00001
  clip_grad_norm: 1.0
  freeze: []
  checkpoint_every: 500
  batch_size: 32
  seed: 0
  precision: f32
