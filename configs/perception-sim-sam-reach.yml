# configs/perception-sim-sam.yml with SimSam's fourth stage (models/sim-sam-reach, trained by
# configs/train-segmenter-reach.yml on more scenes with the G1's hands among the objects) as the
# grounding segmenter. Its masks are better: on the three draws of the object-level suite a
# robot candidate of IoU ≥ 0.5 exists for 159 of 168 gazed objects (the default's model: 157;
# hand contact 17/18 against 16/18, transparent 18/18 both) and the ego click's median IoU is
# 0.88–0.89 (0.82–0.83). Grounding selects worse with it, though: 137 of 168 correct and 19
# wrong over the three draws, against 145 and 12, the `scene:` settings of perception-sim-sam.yml
# having been fitted to the third stage's masks. Not the default until those are refitted to it.
# The tracker keeps the third stage: fed back frame after frame, the fourth stage's answers slide
# off cup A as the hand closes on it (`eval track` 0.08 at the tracker defaults; 0.905 at
# track_input_size 320 and track_prior_logit 2, the best of ten settings tried, against 0.988).
extends: perception-sim-sam.yml
grounding:
  segmenter: { backend: sim_sam, model: models/sim-sam-reach }
