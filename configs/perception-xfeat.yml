# Grounding with sparse learned matches (xfeat) on top of the default weight-free backends: the
# matches fit a view-to-view homography (ego turned 0/90/180/270°) that carries the gaze into the
# robot view. Weights: scripts/setup.sh converts the wheels' into $GAZE2ACT_DEPS/weights.
# Everything else as in configs/perception.yml (every key: crates/perception/src/grounding/config.rs).
grounding:
  features: { backend: handcrafted }
  segmenter: { backend: graph }
  matcher: { backend: xfeat }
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
