# Perception settings shared by the grounding, mask-tracker and prompt-renderer nodes (env CONFIG)
# and the CLI (`gaze2act ground --config`). Every section and key is optional; unknown keys are
# errors. The keys and their defaults are documented where they are defined:
#   grounding: crates/perception/src/grounding/config.rs   (features, segmenter, matching margins)
#   fixation:  crates/perception/src/fixation.rs            (I-VT fixation at the trigger)
#   tracker:   crates/perception/src/tracker/config.rs      (search radius, occlusion hold)
#   prompt:    crates/perception/src/prompt/config.rs       (what the policy sees)
# and in crates/perception/README.md.

grounding:
  # The built-in, weight-free CPU backends (docs/ARCHITECTURE.md, "Grounding").
  features: { backend: handcrafted }
  segmenter: { backend: graph }
  # The graph's candidates place objects too loosely for the table-plane context (frames with
  # camera geometry): object-level selection 37/56 and 19/27 on the gate with it, 38/56 and
  # 20/27 without (configs/eval/README.md). The live rig's devices send no geometry anyway.
  scene: { ground_plane: false }

fixation:
  max_velocity_px_s: 400   # ego px/s; faster samples are saccades
  min_duration_s: 0.1      # a fixation lasts at least this long
  max_age_s: 0.5           # and ended at most this long before the trigger

tracker:
  search_radius_px: 24     # motion per frame beyond the constant-velocity prediction
  hold_s: 1.0              # an occluded target is `held` this long, then `lost`

prompt:
  # contour          = object-level tasks (pick, handover): the paper's default.
  # contour+heatmap  = part-level tasks (grasp the handle): adds a Gaussian at p_t inside m_t.
  # heatmap | none   = ablations. Env MODE on the prompt-renderer node overrides this line.
  mode: contour
  thickness_px: 3
  sigma_px: 12
