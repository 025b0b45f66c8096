# configs/perception-sim-sam.yml, with the chosen object's mask completed by MobileSAM's click at
# the grounded point (its released weights, which scripts/setup.sh converts): of the answers that
# hold refine_min_cover (0.8) of the chosen mask, the one that looks most like the gazed ego
# object replaces it where it looks more alike. It completes placement bowls SimSam cuts in half
# and a cup behind the fingers. Three draws of the object-level suite: 145 → 148 of 168 correct,
# 12 → 9 wrong, mean IoU 0.696 → 0.742 against SimSam's own click, the base config's refiner
# (README, "Two segmenters in one grounding").
# It costs one MobileSAM click per grounding (about 1.7 s on 2 cores), which the simulated
# dataflows cannot afford there: with it, configs/demo.yml's prompted frames fell 7.5 s behind the
# robot state and the policy sent 14 chunks instead of about 74. For offline grounding
# (`gaze2act ground`, `eval`) and faster machines.
extends: perception-sim-sam.yml
grounding:
  refine_segmenter:
    backend: sim_sam
    model: mobile-sam            # $GAZE2ACT_DEPS/weights/mobile-sam
    point_input_size: 1024       # at 512 (0.26 s) the dev draw gained nothing
