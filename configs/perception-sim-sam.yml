# Grounding with the project's learned segmenter, SimSam (models/sim-sam, trained on the simulator
# by `gaze2act train segmenter` in three stages: models/README.md), and sparse learned matches
# (xfeat, as configs/perception-xfeat.yml). SimSam gives the ego click's masks and the robot
# frame's candidates (SAM's automatic mask generator), and reshapes tracked masks each frame.
# Every key: crates/perception/src/grounding/config.rs and crates/perception/src/segment/sim_sam.rs.
grounding:
  features: { backend: handcrafted }
  segmenter: { backend: sim_sam, model: models/sim-sam }
  matcher: { backend: xfeat }
  # SimSam's click is the better outline of a small gazed object than an automatic mask that
  # merged it with a neighbour (a fruit touching its plate): object-level selection 38 → 40 of
  # 56, second draw 37 → 37. Graph's click is not (38 → 37, 34 → 33), so its default stays 0.
  # SimSam cuts the robot's arms into pieces that look like a white cup: own_body_similarity
  # keeps them from being the target. Context objects must be about the size the map gives
  # them (transfer_area_ratio), and what is left of the context is still noisy enough that the
  # gazed object's own appearance weighs twice the default. Together, on the dev suite and the
  # second draw: correct 40 + 37 → 44 + 38 of 112, wrong 12 + 17 → 8 + 16 (configs/eval/README.md).
  # Where the frames carry camera geometry (sim-scene, the eval cases) the context is matched on
  # the table plane (`ground_plane`, its defaults) and weighs more (`ground_appearance_weight`
  # 2): three draws 121 → 137 of 168 correct, 37 → 18 wrong; the gate 20 → 23 of 27. Context
  # pairs whose footprint widths disagree by more than ×1.6 (`ground_width_ratio`, the
  # default) are not explained by a map: 137 → 139 correct, 18 → 15 wrong, gate 23/27, 1 wrong.
  # The ten ego objects nearest the gaze were often the robot's fingers cut into pieces, and
  # the look-alike that tells twins apart was left out: 16 (`max_ego_objects`) gave three
  # draws 139 → 141 correct, wrong 15 → 15. The chosen mask is then completed by SimSam's own
  # click at the grounded point (`refine_segmenter`, ~30 ms: a cup behind the fingers), and a
  # choice that looks less like the gazed object than 0.63 is an abstention (`min_score`: the
  # two wrong answers below it were fruit with no whole-object mask of their own; no right one
  # scored below 0.68): 141 → 142 correct, 15 → 12 wrong, gate 23/27 and none wrong (README,
  # "The table plane"). Each other ego object may pair with any of its 5 likeliest robot
  # objects (`matches_per_object`, default 3; among look-alikes and their pieces three is
  # few): three twins that had stayed tied are told apart, 142 → 145 correct, 12 wrong; 4 and
  # 7 gave the same.
  min_score: 0.63
  refine_segmenter: { backend: sim_sam, model: models/sim-sam }
  scene:
    click_merge_ratio: 2.0
    own_body_similarity: 0.85
    transfer_area_ratio: 4
    appearance_weight: 8
    max_ego_objects: 16
    matches_per_object: 5

fixation:
  max_velocity_px_s: 400   # ego px/s; faster samples are saccades
  min_duration_s: 0.1      # a fixation lasts at least this long
  max_age_s: 0.5           # and ended at most this long before the trigger

tracker:
  search_radius_px: 24     # motion per frame beyond the constant-velocity prediction
  hold_s: 1.0              # an occluded target is `held` this long, then `lost`
  segmenter: { backend: sim_sam, model: models/sim-sam }   # reshape the carried mask each frame

prompt:
  # contour          = object-level tasks (pick, handover): the paper's default.
  # contour+heatmap  = part-level tasks (grasp the handle): adds a Gaussian at p_t inside m_t.
  # heatmap | none   = ablations. Env MODE on the prompt-renderer node overrides this line.
  mode: contour
  thickness_px: 3
  sigma_px: 12
