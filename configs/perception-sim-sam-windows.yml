# configs/perception-sim-sam.yml with SimSam's third stage, models/sim-sam-windows
# (configs/train-segmenter-windows.yml: half the training batches decoded in token windows).
# Better masks on every segmentation measure (README, "Learned segmentation"), but no better
# selection, so perception-sim-sam.yml keeps the second stage. Its mask prompt is fitted at
# ±1.5 logits (track_prior_logit; at the second stage's 2 this model's tracked masks shrink).
grounding:
  features: { backend: handcrafted }
  segmenter: { backend: sim_sam, model: models/sim-sam-windows }
  matcher: { backend: xfeat }
fixation:
  max_velocity_px_s: 400   # ego px/s; faster samples are saccades
  min_duration_s: 0.1      # a fixation lasts at least this long
  max_age_s: 0.5           # and ended at most this long before the trigger

tracker:
  search_radius_px: 24     # motion per frame beyond the constant-velocity prediction
  hold_s: 1.0              # an occluded target is `held` this long, then `lost`
  segmenter: { backend: sim_sam, model: models/sim-sam-windows, track_prior_logit: 1.5 }   # reshape the carried mask each frame

prompt:
  # contour          = object-level tasks (pick, handover): the paper's default.
  # contour+heatmap  = part-level tasks (grasp the handle): adds a Gaussian at p_t inside m_t.
  # heatmap | none   = ablations. Env MODE on the prompt-renderer node overrides this line.
  mode: contour
  thickness_px: 3
  sigma_px: 12
