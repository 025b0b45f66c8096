# configs/perception-sim-sam.yml with a coarse second automatic pass (crates/perception/src/segment/sim_sam.rs,
# `coarse_input_size`): the robot frame embedded again at 480 px, 12 clicks along its longer side,
# for objects wider than a decoder window at 576 px (placement bowls), clicking only where the
# first pass found nothing and keeping answers at least half a window across. Over the
# object-level suite's three draws a candidate of IoU ≥ 0.5 exists for 160 of 168 gazed objects
# against 157, but selection is no better (145 correct, 12 wrong, as without it), and the automatic
# call takes ~316 ms against ~207 ms, over its 250 ms. README, "Learned segmentation".
extends: perception-sim-sam.yml
grounding:
  segmenter: { backend: sim_sam, model: models/sim-sam, coarse_input_size: 480 }
